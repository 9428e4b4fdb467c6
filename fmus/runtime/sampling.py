"""Sample instants of a sampled-data block: compute at ``t = offset + k T``, hold in between.

The estimator and the controllers compute only at their sample instants and hold their
outputs over the communication steps in between, so a master may step them at any divisor
of their sample period (1, 2, 5, 10 ms for the 10 ms design) and the loop still runs at the
design's period. A communication step that would pass a sample instant without stopping on
it is refused: the block could not sample there.
"""

from __future__ import annotations

import math

#: Times closer than this fraction of the sample period to an instant are on it.
RELATIVE_TOLERANCE = 1e-7
#: The longest time [s] the FMUs accept as a communication point, a delay or a period (about 32
#: years; the native FMUs' ``MODEL_TIME_BOUND``): beyond it a step or a parameter is refused, so no
#: time reaches a conversion to an integer it overflows in the C twins.
TIME_BOUND = 1e9
#: The shortest sample period [s] (the native ``SAMPLE_MIN_PERIOD``): with times within
#: :data:`TIME_BOUND` the count of sample instants stays far within a C ``long long``.
MIN_SAMPLE_PERIOD = 1e-6
#: A controller's sample period within this fraction of its design's Ts is Ts (the native
#: ``SAMPLE_PERIOD_TOLERANCE``).
PERIOD_TOLERANCE = 1e-9

#: The sample clock's and the time bound's error messages, ``str.format`` templates shared by every
#: kind of FMU (the native ``SAMPLE_MESSAGE_<NAME>`` are generated from them, as are the constants
#: above: :mod:`fmus.builder.native_data`).
MESSAGES = {
    "period_positive": "sample_period = {period} must be a positive time",
    "time_bound": "{name} = {value:g} s is beyond the FMUs' time bound of {bound:g} s",
    "offset": "sample_offset = {offset:.9g} s must be in [0, sample_period = {period:.9g} s)",
    "period_range": "sample_period = {period:g} s is out of range: give a period in [{min_period:g}, {bound:g}] s",
    "passed_instant": "the communication step {step:.9g} s from t = {t:.9g} s passes the sample instant "
                      "{instant:.9g} s: use a step that divides sample_period = {period:.9g} s "
                      "(and the offset {offset:.9g} s)",
}

#: What the ``sample_offset`` parameter of the estimator and the controllers is.
SAMPLE_OFFSET_TEXT = ("time of the loop's first sample, 0 <= sample_offset < sample_period (0 under our Gauss-Seidel "
                      "master; one communication step in the Jacobi-ready systems, so that every block samples only "
                      "values that crossed an exchange and a master that starts connected inputs at 0 runs as one "
                      "with an initial exchange)")


def beyond_time_bound(name: str, value: float) -> str | None:
    """The refusal of a time beyond :data:`TIME_BOUND` (the native FMUs' message), or ``None``.

    Parameters
    ----------
    name : str
        What the time is (a parameter's name, ``t``).
    value : float
        The time [s].

    Returns
    -------
    str or None
        ``"<name> = <value> s is beyond the FMUs' time bound of 1e+09 s"`` if ``|value|`` is beyond it.
    """
    if not abs(value) > TIME_BOUND:
        return None
    return MESSAGES["time_bound"].format(name=name, value=value, bound=TIME_BOUND)


def first_sample(offset: float, period: float) -> float:
    """Check a block's ``sample_offset`` against its ``sample_period``.

    Parameters
    ----------
    offset : float
        The time of the loop's first sample [s].
    period : float
        The sample period [s].

    Returns
    -------
    float
        ``offset``.

    Raises
    ------
    ValueError
        If ``offset`` is negative or not below ``period`` (naming both).
    """
    if not 0.0 <= offset < period:
        raise ValueError(MESSAGES["offset"].format(offset=offset, period=period))
    return offset


class SampleClock:
    """The sample instants ``offset + k * period`` (k = 0, 1, ...) of a block.

    Parameters
    ----------
    period : float
        Sample period T [s] (> 0).
    offset : float
        Time of the first instant [s] (>= 0).

    Raises
    ------
    ValueError
        If the period is not positive or out of [:data:`MIN_SAMPLE_PERIOD`, :data:`TIME_BOUND`],
        or the offset negative (naming the value).
    """

    def __init__(self, period: float, offset: float = 0.0) -> None:
        if not (math.isfinite(period) and period > 0.0):
            raise ValueError(MESSAGES["period_positive"].format(period=period))
        if not MIN_SAMPLE_PERIOD <= period <= TIME_BOUND:
            raise ValueError(MESSAGES["period_range"].format(period=period, min_period=MIN_SAMPLE_PERIOD,
                                                             bound=TIME_BOUND))
        if not (math.isfinite(offset) and offset >= 0.0):
            raise ValueError(f"the sample offset {offset} must be a non-negative time")
        self.period = float(period)
        self.offset = float(offset)
        self.tolerance = RELATIVE_TOLERANCE * self.period

    def is_instant(self, t: float, step_size: float) -> bool:
        """Whether the step ``[t, t + step_size]`` starts on a sample instant.

        Parameters
        ----------
        t : float
            Communication point at the start of the step [s].
        step_size : float
            Communication step [s].

        Returns
        -------
        bool
            True on an instant (the block computes), False between two.

        Raises
        ------
        ValueError
            If the step would pass an instant strictly inside it (a step longer than the
            period included), naming the step and the instant.
        """
        on_instant = False
        if t < self.offset - self.tolerance:
            k_next = 0
        else:
            k = round((t - self.offset) / self.period)
            on_instant = abs(t - (self.offset + k * self.period)) <= self.tolerance
            k_next = k + 1 if on_instant else math.floor((t - self.offset) / self.period) + 1
        instant = self.offset + k_next * self.period
        if instant < t + step_size - self.tolerance:
            raise ValueError(MESSAGES["passed_instant"].format(step=step_size, t=t, instant=instant,
                                                               period=self.period, offset=self.offset))
        return on_instant
