"""Reference trajectory with preview: a sinusoid (Lissajous figure) in the XY plane.

``r(t) = c + s(t) * a * sin(2 pi f t + phi)`` per axis, with an optional smooth envelope
``s(t)`` (quintic smoothstep from 0 to 1 over ``ramp_time``; 1 when ``ramp_time = 0``) so a
robot at rest at ``c`` can start without a jump in the reference velocity. Position,
velocity and acceleration are analytic. The preview is ``r(t + j Ts)`` for
``j = 0 .. PREVIEW_STEPS`` (the MPC horizon N = 3 needs four points).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

_TWO_PI = 2.0 * math.pi

#: Number of preview steps after the current point (= the MPC horizon).
PREVIEW_STEPS = 3
#: Names of the preview signals, per quantity: ``{q}_ref_{j}``.
PREVIEW_QUANTITIES = ("x", "y", "vx", "vy", "ax", "ay")
#: The largest |centre| and |amplitude| [m] the Reference FMUs accept. With it,
#: :data:`MAX_FREQUENCY` and a ramp of 0 or at least :data:`MIN_RAMP`, r, r' and r'' stay finite
#: (at most ~4e10 m/s2) at any time within the FMUs' time bound (the native
#: ``REFERENCE_MAX_LENGTH``, ``REFERENCE_MAX_FREQUENCY`` and ``REFERENCE_MIN_RAMP`` are generated
#: from the three: :mod:`fmus.builder.native_data`).
MAX_LENGTH = 1e3
#: The largest |frequency| [Hz] the Reference FMUs accept.
MAX_FREQUENCY = 1e3
#: The shortest start-up ramp [s] but none the Reference FMUs accept (a shorter one's r'' overflows).
MIN_RAMP = 1e-6
#: The sinusoid's parameter checks' messages, ``str.format`` templates shared by every kind of FMU
#: (the native ``REFERENCE_MESSAGE_<NAME>`` are generated from them: :mod:`fmus.builder.native_data`).
MESSAGES = {
    "not_finite": "reference parameter {name} = {value} is not finite",
    "ramp_time": "ramp_time must be >= 0, got {ramp_time}",
}


def preview_names(steps: int = PREVIEW_STEPS) -> list[str]:
    """Signal names of the preview, grouped by quantity.

    Parameters
    ----------
    steps : int
        Preview steps after the current point.

    Returns
    -------
    list of str
        ``x_ref_0 .. x_ref_{steps}, y_ref_0, .., ay_ref_{steps}``.
    """
    return [f"{q}_ref_{j}" for q in PREVIEW_QUANTITIES for j in range(steps + 1)]


def sample_preview(sample: Callable[[float], tuple[float, ...]], t: float, step: float,
                   steps: int = PREVIEW_STEPS) -> list[float]:
    """A preview of any reference: ``sample(t + j*step)``, ``j = 0..steps``, grouped by quantity.

    Parameters
    ----------
    sample : callable
        ``sample(t) -> (x, y, vx, vy, ax, ay)``.
    t : float
        Current time [s].
    step : float
        Time between preview samples [s].
    steps : int
        Preview steps after the current point.

    Returns
    -------
    list of float
        The values in the order of :func:`preview_names`.
    """
    samples = [sample(t + j * step) for j in range(steps + 1)]
    return [value for quantity in zip(*samples) for value in quantity]


def _smoothstep(t: float, duration: float) -> tuple[float, float, float]:
    """Quintic 0→1 envelope and its first two time derivatives."""
    if duration <= 0.0 or t >= duration:
        return 1.0, 0.0, 0.0
    if t <= 0.0:
        return 0.0, 0.0, 0.0
    s = t / duration
    value = s ** 3 * (10 - 15 * s + 6 * s * s)
    d1 = 30 * s * s * (1 - s) ** 2 / duration
    d2 = 60 * s * (1 - s) * (1 - 2 * s) / duration ** 2
    return value, d1, d2


@dataclass(frozen=True)
class SinusoidalReference:
    """Per-axis sinusoid about a centre, with an optional start-up envelope.

    Parameters
    ----------
    center_x, center_y : float
        Centre [m].
    amplitude_x, amplitude_y : float
        Amplitudes [m].
    frequency_x, frequency_y : float
        Frequencies [Hz].
    phase_x, phase_y : float
        Phases [rad].
    ramp_time : float
        Duration of the start-up envelope [s] (0: none).

    Raises
    ------
    ValueError
        If a value is not finite or ``ramp_time`` is negative.
    """

    # the defaults are the paper scenario's Lissajous (robot_cosim/scenarios/paper.toml), so the
    # Reference FMU alone with nothing set runs it and the controllers' preview inputs start at it
    center_x: float = 0.0
    center_y: float = 0.95
    amplitude_x: float = 0.25
    amplitude_y: float = 0.18
    frequency_x: float = 1.0
    frequency_y: float = 2.0
    phase_x: float = 0.0
    phase_y: float = 0.0
    ramp_time: float = 0.5

    def __post_init__(self) -> None:
        for name, value in self.__dict__.items():
            if not math.isfinite(value):
                raise ValueError(MESSAGES["not_finite"].format(name=name, value=value))
        if self.ramp_time < 0:
            raise ValueError(MESSAGES["ramp_time"].format(ramp_time=self.ramp_time))

    def sample(self, t: float) -> tuple[float, float, float, float, float, float]:
        """The reference at time ``t``.

        Parameters
        ----------
        t : float
            Time [s].

        Returns
        -------
        tuple of float
            ``(x, y, vx, vy, ax, ay)``.
        """
        s, ds, dds = _smoothstep(t, self.ramp_time)
        wx, wy = _TWO_PI * self.frequency_x, _TWO_PI * self.frequency_y
        ax_, ay_ = self.amplitude_x, self.amplitude_y
        sx, cx = math.sin(wx * t + self.phase_x), math.cos(wx * t + self.phase_x)
        sy, cy = math.sin(wy * t + self.phase_y), math.cos(wy * t + self.phase_y)
        px, vx, acx = ax_ * sx, ax_ * wx * cx, -ax_ * wx * wx * sx
        py, vy, acy = ay_ * sy, ay_ * wy * cy, -ay_ * wy * wy * sy
        return (self.center_x + s * px, self.center_y + s * py,
                s * vx + ds * px, s * vy + ds * py,
                s * acx + 2 * ds * vx + dds * px, s * acy + 2 * ds * vy + dds * py)

    def preview(self, t: float, step: float, steps: int = PREVIEW_STEPS) -> list[float]:
        """The preview: samples at ``t + j*step``, ``j = 0..steps``.

        Parameters
        ----------
        t : float
            Current time [s].
        step : float
            Time between preview samples [s].
        steps : int
            Preview steps after the current point.

        Returns
        -------
        list of float
            The values in the order of :func:`preview_names`.
        """
        return sample_preview(self.sample, t, step, steps)
