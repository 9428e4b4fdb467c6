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
from .compiled_plant import design_plant
from .config import DesignConfig, DesignError
from .planar import polygon_polytope

#: A position this close to an edge of the polygon [m] has its membership tested on its own:
#: far beyond the rounding of a block's evaluation, which may group the products otherwise.
MEMBERSHIP_GUARD = 1e-9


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
    torque terms are largest) (:class:`JerkCandidates`, each evaluated by :func:`sample_joint_jerk`).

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
    candidates = JerkCandidates(config)
    while batch := candidates.draw():
        candidates.evaluated(sample_joint_jerk(config, batch))
    return candidates.bounds(ubar_inner_box)


class JerkCandidates:
    """The states and torques the joint jerk is sampled at, drawn in order until enough were evaluated.

    The draws come from one generator (``monitor.seed``) in a fixed order, and a state is
    drawn whatever became of the earlier ones, so batches of candidates can be evaluated
    anywhere: :meth:`draw` hands out as many as samples are still missing (at most
    4 × ``monitor.jerk_samples`` tries in all), :meth:`evaluated` takes their jerks back in
    order, and :meth:`bounds` makes the result.

    Parameters
    ----------
    config : DesignConfig
        The design configuration (``[monitor]``, the polygon, limits).

    Raises
    ------
    DesignError
        If the workspace centre is not a valid pose of the real robot.
    """

    def __init__(self, config: DesignConfig) -> None:
        self.config = config
        self.rng = np.random.default_rng(config.monitor.seed)
        self.polygon = np.asarray(config.polygon, dtype=float)
        self.region = polygon_polytope(self.polygon)
        self.low, self.high = self.polygon.min(axis=0), self.polygon.max(axis=0)
        centre = self.polygon.mean(axis=0)
        try:  # the plant supplies the flow; its own state (at rest at the centre) is not used
            RobotPlant(config.real, float(centre[0]), float(centre[1]), working_mode=config.working_mode_signs)
        except KinematicsError as exc:
            raise DesignError(f"monitor: the workspace centre is not a valid pose: {exc}") from None
        self.largest, self.samples, self.tries = 0.0, 0, 0
        self._values: list[float] = []  # the generator's numbers drawn so far, from the next one to take
        self._next = 0
        self._x: list[float] = []
        self._y: list[float] = []
        self._inside: list[bool] = []
        self._sure: list[bool] = []

    def draw(self) -> list[tuple[tuple[float, float, float, float], tuple[float, float]]]:
        """The next candidates (state, torque), as many as evaluated samples are still missing (none: done).

        A try draws a position, uniform in the polygon's bounding box, and keeps it if it is
        in the polygon; then the velocity and the torque, uniform in their boxes, and for
        each of their four components whether it is pushed to the box's face (probability
        1/3). The generator's numbers are taken in that order, as ``uniform`` and
        ``random`` calls per try would take them (``low + (high − low) · u``), a block at a time.
        """
        config = self.config
        n, s, tau_max = config.monitor.jerk_samples, config.speed_max, config.tau_max
        batch = []
        while self.samples + len(batch) < n and self.tries < 4 * n:
            self.tries += 1
            position = self._position()
            if position is None:
                continue
            u = self._uniforms(8)
            velocity = [-s + (s - -s) * value for value in u[:2]]
            tau = [-tau_max + (tau_max - -tau_max) * value for value in u[2:4]]
            faces = [value < 1.0 / 3.0 for value in u[4:]]
            velocity = [_face(v, s) if face else v for v, face in zip(velocity, faces[:2])]
            tau = [_face(t, tau_max) if face else t for t, face in zip(tau, faces[2:])]
            batch.append(((*position, *velocity), tuple(tau)))
        return batch

    def _position(self) -> tuple[float, float] | None:
        """A try's position from the next two numbers, or None if it is outside the polygon.

        The membership of the position every offset of the block would give is evaluated for
        the whole block at once; a position within :data:`MEMBERSHIP_GUARD` of an edge is
        tested on its own (``Polytope.contains``, as a try's own test would).
        """
        if self._next + 2 > len(self._values):
            self._refill()
        i = self._next
        self._next += 2
        x, y = self._x[i], self._y[i]
        if self._sure[i]:
            return (x, y) if self._inside[i] else None
        return (x, y) if self.region.contains(np.array([x, y]), tol=0.0) else None

    def _uniforms(self, count: int) -> list[float]:
        """The generator's next ``count`` numbers in [0, 1)."""
        if self._next + count > len(self._values):
            self._refill()
        self._next += count
        return self._values[self._next - count:self._next]

    def _refill(self) -> None:
        """Append a block of the generator's numbers to those not yet taken; the positions they would give."""
        block = np.concatenate([np.asarray(self._values[self._next:]), self.rng.random(4096)])
        (x_low, y_low), (x_high, y_high) = self.low.tolist(), self.high.tolist()
        x = x_low + (x_high - x_low) * block[:-1]  # the position of a try that starts at each offset
        y = y_low + (y_high - y_low) * block[1:]
        margin = np.min(self.region.h - np.column_stack([x, y]) @ self.region.H.T, axis=1)
        self._values, self._next = block.tolist(), 0
        self._x, self._y = x.tolist(), y.tolist()
        self._inside = (margin > 0.0).tolist()
        self._sure = (np.abs(margin) > MEMBERSHIP_GUARD).tolist()

    def evaluated(self, jerks: list[float | None]) -> None:
        """Take back the largest |jerk| of each candidate of the last :meth:`draw`, in order (None: not evaluable)."""
        for jerk in jerks:
            if jerk is not None:
                self.largest = max(self.largest, jerk)
                self.samples += 1

    def bounds(self, ubar_inner_box: np.ndarray) -> MonitorBounds:
        """The monitor's bounds from the samples (see :func:`monitor_bounds`)."""
        m = self.config.monitor
        if self.samples < m.jerk_samples // 2:
            raise DesignError(f"monitor: only {self.samples} of {m.jerk_samples} joint-jerk samples could be "
                              f"evaluated in the polygon; check the workspace")
        box = float(np.min(ubar_inner_box))
        if not box > 0.0:
            raise DesignError(f"monitor: Ubar's inner box {ubar_inner_box} is empty; no deceleration to stop with")
        return MonitorBounds(joint_jerk_bound=self.largest * m.jerk_margin, sampled_max=self.largest,
                             samples=self.samples, stop_deceleration=m.stop_fraction * box, hold_kp=m.hold_kp,
                             hold_after=m.hold_after)


def _face(value: float, bound: float) -> float:
    """``value`` pushed to the face of ``[-bound, bound]`` on its side (``sign(value) · bound``, 0 stays 0)."""
    return bound if value > 0.0 else -bound if value < 0.0 else 0.0 * bound


def sample_joint_jerk(config: DesignConfig,
                      candidates: list[tuple[tuple[float, float, float, float], tuple[float, float]]]
                      ) -> list[float | None]:
    """The largest |joint jerk| (:func:`joint_jerk`) at each candidate (state, torque) of the real robot.

    Parameters
    ----------
    config : DesignConfig
        Supplies the real robot and its working mode.
    candidates : list of (state, torque)
        From :meth:`JerkCandidates.draw`.

    Returns
    -------
    list of float or None
        None where a stencil point is out of reach or singular.
    """
    centre = np.asarray(config.polygon, dtype=float).mean(axis=0)
    plant = design_plant(config.real, float(centre[0]), float(centre[1]), working_mode=config.working_mode_signs)
    jerks = []
    for state, tau in candidates:
        try:
            jerks.append(float(np.max(np.abs(joint_jerk(plant, state, tau)))))
        except (KinematicsError, ArithmeticError):  # a stencil point out of reach or singular
            jerks.append(None)
    return jerks
