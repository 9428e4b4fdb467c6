"""The controlled stop on a sensor fault: a braking reference every controller tracks.

From the estimated state (p₀, v₀) at the step the controller first sees the fault, the
reference brakes along v₀ at the constant deceleration ``a`` (the design's
``monitor.stop_deceleration``, a fraction of Ū's inner box, so it is an admissible input with
the tube's feedback margin to spare) and then holds its end point:

    p(τ) = p₀ + v₀ τ − a û τ²/2,  v(τ) = v₀ − a û τ,  a(τ) = −a û   for τ < t_b = |v₀|/a,
    p(τ) = p₀ + v₀ t_b/2,         v = 0,             a = 0          after,

with û = v₀/|v₀|. The MPCs get it as their preview (for the MPC for tracking a reference
change keeps the QP feasible: the reference enters only the cost, the artificial steady state
θ and the invariant set for tracking Ω keep the plan admissible); the CTC tracks its first
point.

``hold_after`` seconds after the reference came to rest, every controller hands over to the
standstill hold u = k_p (p_h − p̂) − k_d v̂ about the estimated position p_h at the hand-over:
a soft position gain (``hold_kp``, the design's, 100 1/s²) so that an encoder count of
position does not make the robot dither (the stiff tracking gains turn each count of a
2^14-count encoder into millimetres per second of speed), and the paper design's tube gain's
velocity part (``hold_kd``, 65.5 1/s) on the rate signal, which is not quantised. Its inputs are a few mm/s² at rest,
far inside Ū. The stop is latched: the controllers stay stopped until reset.
"""

from __future__ import annotations

import math

import numpy as np

#: The controllers' ``stopping`` output: tracking the reference, braking, holding still.
STOP_NONE, STOP_BRAKING, STOP_HOLDING = 0, 1, 2
#: The stop's parameter checks' messages (a value > 0, a value >= 0), ``str.format`` templates
#: shared by every kind of FMU (the native ``CONTROLLER_MESSAGE_<NAME>``, with the other controller
#: modules' ``MESSAGES``: :mod:`fmus.builder.native_data`).
MESSAGES = {
    "stop_positive": "{name} = {value} must be a finite value > 0",
    "stop_non_negative": "{name} = {value} must be a finite value >= 0",
}
#: The standstill hold applies from ``hold_after`` after the reference's rest less this [s] on
#: (the native ``STOP_HOLD_TOLERANCE``: :mod:`fmus.builder.native_data`).
HOLD_TOLERANCE = 1e-9


class ControlledStop:
    """The braking reference (see the module docstring), inactive until :meth:`start`.

    Parameters
    ----------
    deceleration : float
        ``a`` [m/s²], > 0.
    hold_kp, hold_kd : float
        Gains of the standstill hold [1/s², 1/s], >= 0 and > 0.
    hold_after : float
        Seconds from the reference's rest to the hold, >= 0.

    Raises
    ------
    ValueError
        Naming the first parameter out of range.
    """

    def __init__(self, deceleration: float, hold_kp: float, hold_kd: float, hold_after: float) -> None:
        for name, value, low_open in (("stop_deceleration", deceleration, True), ("hold_kp", hold_kp, False),
                                      ("hold_kd", hold_kd, True), ("hold_after", hold_after, False)):
            if not (math.isfinite(value) and (value > 0.0 if low_open else value >= 0.0)):
                rule = "stop_positive" if low_open else "stop_non_negative"
                raise ValueError(MESSAGES[rule].format(name=name, value=value))
        self.deceleration = float(deceleration)
        self.hold_kp, self.hold_kd, self.hold_after = float(hold_kp), float(hold_kd), float(hold_after)
        self.start_time: float | None = None
        self.start_state: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
        self.hold_point: tuple[float, float] | None = None

    @property
    def active(self) -> bool:
        """Whether the stop was started."""
        return self.start_time is not None

    def start(self, t: float, x_hat: tuple[float, float, float, float]) -> None:
        """Start braking from the estimated state ``x_hat`` at time ``t`` (once; later calls are ignored).

        Parameters
        ----------
        t : float
            Time [s].
        x_hat : (float, float, float, float)
            Estimated state ``(x, y, vx, vy)``.
        """
        if self.start_time is None:
            self.start_time = float(t)
            self.start_state = tuple(float(v) for v in x_hat)

    @property
    def braking_time(self) -> float:
        """t_b [s]: from the start to rest."""
        return math.hypot(self.start_state[2], self.start_state[3]) / self.deceleration

    @property
    def stop_point(self) -> tuple[float, float]:
        """Where the reference comes to rest [m]."""
        x, y, vx, vy = self.start_state
        t_b = self.braking_time
        return x + 0.5 * vx * t_b, y + 0.5 * vy * t_b

    def sample(self, t: float) -> tuple[float, float, float, float, float, float]:
        """The braking reference ``(x, y, vx, vy, ax, ay)`` at time ``t`` (>= the start).

        The same call as ``SinusoidalReference.sample``.

        Parameters
        ----------
        t : float
            Time [s].

        Returns
        -------
        tuple of float
            Position [m], velocity [m/s], acceleration [m/s²].
        """
        x, y, vx, vy = self.start_state
        speed = math.hypot(vx, vy)
        tau = max(0.0, t - self.start_time)
        t_b = speed / self.deceleration
        if tau >= t_b or speed == 0.0:
            px, py = self.stop_point
            return px, py, 0.0, 0.0, 0.0, 0.0
        ax, ay = -self.deceleration * vx / speed, -self.deceleration * vy / speed
        return (x + vx * tau + 0.5 * ax * tau * tau, y + vy * tau + 0.5 * ay * tau * tau,
                vx + ax * tau, vy + ay * tau, ax, ay)

    def preview(self, t: float, step: float, steps: int) -> np.ndarray:
        """The reference at ``t, t + step, ..., t + steps·step``, as the preview inputs are.

        Parameters
        ----------
        t : float
            Time [s].
        step : float
            Preview step [s].
        steps : int
            Preview points after the first.

        Returns
        -------
        np.ndarray
            Shape ``(6, steps + 1)``, rows x, y, vx, vy, ax, ay.
        """
        return np.array([self.sample(t + j * step) for j in range(steps + 1)]).T

    def holding(self, t: float) -> bool:
        """Whether the standstill hold applies at time ``t``: ``hold_after`` after the reference's rest."""
        return self.start_time is not None and \
            t - self.start_time >= self.braking_time + self.hold_after - HOLD_TOLERANCE

    def hold_input(self, x_hat: tuple[float, float, float, float]) -> tuple[float, float]:
        """The standstill hold's virtual input; the first call fixes the hold point at ``x_hat``'s position.

        Parameters
        ----------
        x_hat : (float, float, float, float)
            Estimated state ``(x, y, vx, vy)``.

        Returns
        -------
        (float, float)
            ``(ux, uy)`` [m/s²].
        """
        x, y, vx, vy = x_hat
        if self.hold_point is None:
            self.hold_point = (float(x), float(y))
        px, py = self.hold_point
        return (self.hold_kp * (px - x) - self.hold_kd * vx, self.hold_kp * (py - y) - self.hold_kd * vy)

    def get_state(self) -> dict:
        """The stop's dynamic state.

        Returns
        -------
        dict
            ``start_time`` (None if inactive), ``start_state`` and ``hold_point`` (None until
            the hold), JSON types.
        """
        return {"start_time": self.start_time, "start_state": list(self.start_state),
                "hold_point": None if self.hold_point is None else list(self.hold_point)}

    def set_state(self, state: dict) -> None:
        """Restore :meth:`get_state`'s output.

        Parameters
        ----------
        state : dict
            As returned by :meth:`get_state`.
        """
        start = state["start_time"]
        self.start_time = None if start is None else float(start)
        self.start_state = tuple(float(v) for v in state["start_state"])
        hold = state.get("hold_point")
        self.hold_point = None if hold is None else (float(hold[0]), float(hold[1]))
