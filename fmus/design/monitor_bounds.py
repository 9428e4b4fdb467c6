"""The bounds behind the sensor-fault monitor and the controlled stop.

:func:`joint_jerk_bound` samples the joint jerk of the real robot under a held torque, the
quantity whose bound J fixes the monitor's allowance h³ J / 12 on the trapezoid rule
(:mod:`fmus.runtime.monitor`). The jerk is the second time derivative of the joint rates
along the plant's own flow (``RobotPlant.step``), taken by central differences of two
RK4 steps of ±``h`` (exact to O(h²); h = 1e-4 s keeps the rounding at 1e-7 of the value).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..runtime.plant import RobotPlant
from ..runtime.robot import KinematicsError, inverse_kinematics, joint_rates
from .config import DesignConfig, DesignError
from .planar import polygon_polytope


@dataclass(frozen=True)
class MonitorBounds:
    """The monitor's jerk bound and the stop's deceleration, with where they come from.

    Attributes
    ----------
    joint_jerk_bound : float
        J [rad/s³]: the sampled maximum times the margin.
    sampled_max : float
        The largest sampled joint jerk [rad/s³].
    samples : int
        Samples evaluated (states where the kinematics fail are skipped and not counted).
    stop_deceleration : float
        Deceleration [m/s²] of the controlled stop.
    hold_kp : float
        Position gain [1/s²] of the standstill hold.
    hold_after : float
        Seconds from the braking reference's rest to the hold.
    """

    joint_jerk_bound: float
    sampled_max: float
    samples: int
    stop_deceleration: float
    hold_kp: float
    hold_after: float

    def to_dict(self) -> dict[str, float | int]:
        """The ``design.json`` entry ``monitor``."""
        return {"joint_jerk_bound": self.joint_jerk_bound, "jerk_sampled_max": self.sampled_max,
                "jerk_samples": self.samples, "stop_deceleration": self.stop_deceleration,
                "hold_kp": self.hold_kp, "hold_after": self.hold_after}


def joint_jerk(plant: RobotPlant, state: tuple[float, float, float, float],
               tau: tuple[float, float], h: float = 1e-4) -> np.ndarray:
    """The joint jerk (d³q/dt³ of both actuated joints) at ``state`` under the held ``tau``.

    Parameters
    ----------
    plant : RobotPlant
        The robot with one RK4 sub-step (its parameters, working mode and ``step``); its state
        is overwritten.
    state : (float, float, float, float)
        TCP state ``(x, y, vx, vy)``.
    tau : (float, float)
        Held torques [N.m].
    h : float
        Difference step [s].

    Returns
    -------
    np.ndarray
        ``(jerk_1, jerk_2)`` [rad/s³].

    Raises
    ------
    KinematicsError
        If a state of the difference stencil is out of reach.
    """
    params, working_mode = plant.params, plant.working_mode

    def rates(s):
        q = inverse_kinematics(params, s[0], s[1], working_mode)
        return np.array(joint_rates(params, *s, *q))

    plant.state = state
    ahead = plant.step(*tau, h)
    plant.state = state
    behind = plant.step(*tau, -h)
    return (rates(ahead) - 2.0 * rates(state) + rates(behind)) / h ** 2


def monitor_bounds(config: DesignConfig, ubar_inner_box: np.ndarray) -> MonitorBounds:
    """Sample the joint jerk bound and set the stop's deceleration.

    Positions uniform in the workspace polygon, each velocity component uniform in
    [−speed_max, speed_max] and each torque uniform in [−τ_max, τ_max], with a third of
    the velocity and torque components pushed to the box's faces (where the velocity and
    torque terms are largest).

    Parameters
    ----------
    config : DesignConfig
        The design configuration (``[monitor]``, the real robot, polygon, limits).
    ubar_inner_box : np.ndarray
        Half-widths [m/s²] of the largest box inside Ū.

    Returns
    -------
    MonitorBounds

    Raises
    ------
    DesignError
        If fewer than half the samples could be evaluated, or Ū's box is empty.
    """
    m = config.monitor
    rng = np.random.default_rng(m.seed)
    polygon = np.asarray(config.polygon, dtype=float)
    region = polygon_polytope(polygon)
    low, high = polygon.min(axis=0), polygon.max(axis=0)
    centre = polygon.mean(axis=0)
    try:  # the plant supplies the flow; its own state (at rest at the centre) is not used
        plant = RobotPlant(config.real, float(centre[0]), float(centre[1]), working_mode=config.working_mode_signs)
    except KinematicsError as exc:
        raise DesignError(f"monitor: the workspace centre is not a valid pose: {exc}") from None
    largest, evaluated, tries = 0.0, 0, 0
    while evaluated < m.jerk_samples and tries < 4 * m.jerk_samples:
        tries += 1
        position = rng.uniform(low, high)
        if not region.contains(position, tol=0.0):
            continue
        velocity = rng.uniform(-config.speed_max, config.speed_max, 2)
        tau = rng.uniform(-config.tau_max, config.tau_max, 2)
        faces = rng.random(4) < 1.0 / 3.0
        velocity = np.where(faces[:2], np.sign(velocity) * config.speed_max, velocity)
        tau = np.where(faces[2:], np.sign(tau) * config.tau_max, tau)
        state = (*position.tolist(), *velocity.tolist())
        try:
            jerk = joint_jerk(plant, state, tuple(tau.tolist()))
        except (KinematicsError, ArithmeticError):  # a stencil point out of reach or singular
            continue
        largest = max(largest, float(np.max(np.abs(jerk))))
        evaluated += 1
    if evaluated < m.jerk_samples // 2:
        raise DesignError(f"monitor: only {evaluated} of {m.jerk_samples} joint-jerk samples could be "
                          f"evaluated in the polygon; check the workspace")
    box = float(np.min(ubar_inner_box))
    if not box > 0.0:
        raise DesignError(f"monitor: Ubar's inner box {ubar_inner_box} is empty; no deceleration to stop with")
    return MonitorBounds(joint_jerk_bound=largest * m.jerk_margin, sampled_max=largest, samples=evaluated,
                         stop_deceleration=m.stop_fraction * box, hold_kp=m.hold_kp, hold_after=m.hold_after)
