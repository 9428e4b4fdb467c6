"""Delay-aware control: the state at the application instant, predicted from the measured one.

A controller that computes at ``t_s`` from an estimate of the state at ``t_s − d_m`` (the
measurement age) and whose torque reaches the plant at ``t_s + d_a`` (the actuation delay)
acts on the state at ``t_s + d_a``, ``d = d_m + d_a`` after the measurement. Over that
interval the plant holds torques the controller has already sent: torque ``j`` (computed at
sample ``j``) acts over ``[j T + d, (j + 1) T + d)`` for the sample period ``T``. The
prediction integrates the identified model (the same RK4 as the plant,
:class:`fmus.runtime.plant.RobotPlant`) over those segments; the controller then
linearises and optimises at the predicted state. With ``d = 0`` the prediction is the
estimate itself and nothing is integrated.

The torques sent within ``d`` are the block's dynamic state (part of the FMU state).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from ..plant import RobotPlant
from ..robot import RobotParameters
from ..sampling import beyond_time_bound

#: The delays' check's message, ``str.format`` template shared by every kind of FMU
#: (the native ``CONTROLLER_MESSAGE_<NAME>``, with the other controller modules' ``MESSAGES``:
#: :mod:`fmus.builder.native_data`).
MESSAGES = {
    "negative_delay": "{name} = {value} must be a non-negative time [s]",
}
#: A delay within this fraction of a period above a whole number of periods spans that number
#: (:func:`delay_samples`; the native ``DELAY_SAMPLES_TOLERANCE``: :mod:`fmus.builder.native_data`).
DELAY_SAMPLES_TOLERANCE = 1e-9


def delay_samples(delay: float, period: float) -> int:
    """How many past torques act within a delay: ``ceil(delay / period)`` (0 without delay)."""
    if delay <= 0.0:
        return 0
    return max(1, math.ceil(delay / period - DELAY_SAMPLES_TOLERANCE))


class DelayPrediction:
    """The estimate carried over the loop delay with the torques already sent.

    Parameters
    ----------
    model : RobotParameters
        The identified model the controller believes.
    period : float
        The controller's sample period T [s].
    measurement_delay, actuation_delay : float
        ``d_m`` and ``d_a`` [s] (>= 0).
    plant : RobotPlant, optional
        The plant of the model the prediction steps (its state is overwritten by each
        prediction); default a :class:`~fmus.runtime.plant.RobotPlant` of ``model``, made at the
        first prediction. The offline design gives its compiled one.

    Raises
    ------
    ValueError
        Naming a delay that is negative, not finite or beyond the FMUs' time bound.
    """

    def __init__(self, model: RobotParameters, period: float, measurement_delay: float,
                 actuation_delay: float, plant: RobotPlant | None = None) -> None:
        for name, value in (("measurement_delay", measurement_delay), ("actuation_delay", actuation_delay)):
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(MESSAGES["negative_delay"].format(name=name, value=value))
            if beyond_time_bound(name, value):
                raise ValueError(beyond_time_bound(name, value))
        self.model = model
        self.period = float(period)
        self.delay = float(measurement_delay) + float(actuation_delay)
        n = delay_samples(self.delay, self.period)
        # (duration, index into the history) of each segment, oldest torque first
        self.segments = [(self.delay - (i - 1) * self.period - max(0.0, self.delay - i * self.period), n - i)
                         for i in range(n, 0, -1)]
        self.history: list[tuple[float, float]] = [(0.0, 0.0)] * n
        self._plant: RobotPlant | None = plant

    def predict(self, x_hat: Sequence[float]) -> tuple[float, float, float, float]:
        """The state ``d`` after the measurement.

        Parameters
        ----------
        x_hat : sequence of float
            The estimate ``(x, y, vx, vy)`` at the measurement.

        Returns
        -------
        (float, float, float, float)
            The predicted state (``x_hat`` itself without delay).

        Raises
        ------
        KinematicsError, FloatingPointError
            If the prediction leaves the reachable workspace or is not finite.
        """
        if not self.segments:  # no delay: the estimate itself (the 10 ms Gauss-Seidel path)
            return tuple(x_hat)
        state = tuple(float(v) for v in x_hat)
        if self._plant is None:
            self._plant = RobotPlant(self.model, state[0], state[1])
        plant = self._plant
        plant.state = state
        for duration, index in self.segments:
            tau1, tau2 = self.history[index]
            plant.step(tau1, tau2, duration)
        return plant.state

    def record(self, tau1: float, tau2: float) -> None:
        """The torque just sent (it acts from the application instant for one period)."""
        if self.history:
            self.history.pop(0)
            self.history.append((float(tau1), float(tau2)))

    def get_state(self) -> dict[str, Any]:
        """The torques within the delay, oldest first, as JSON types."""
        return {"torques": [list(t) for t in self.history]}

    def set_state(self, state: dict[str, Any]) -> None:
        """Put :meth:`get_state`'s output back.

        Raises
        ------
        ValueError
            If the state holds another number of torques than this delay needs.
        """
        torques = [(float(a), float(b)) for a, b in state["torques"]]
        if len(torques) != len(self.history):
            raise ValueError(f"the FMU state holds {len(torques)} past torques; a loop delay of "
                             f"{self.delay:g} s needs {len(self.history)}")
        self.history = torques
