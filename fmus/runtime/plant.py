"""The real 5R robot as a simulated plant: task-space state integrated with the torque held.

The state is the TCP position and velocity ``(x, y, vx, vy)``; the actuated joint angles
follow from the inverse kinematics in the plant's fixed working mode. Over one
communication step the torque is held (zero-order hold) and the state is integrated with
the classical fourth-order Runge-Kutta method on ``substeps`` equal sub-intervals. Measured
against an adaptive reference solution (scipy ``solve_ivp``, DOP853, rtol 1e-10) over 1.5 s
with a torque profile that moves the TCP by 0.2 m, the largest position error is 5e-11 m
with 1 sub-step per 10 ms, 3e-12 m with 2 and 2e-13 m with 4, at about 35, 66 and 110 µs
per step. The FMU uses 1 by default (its ``substeps`` parameter; the co-simulation's
real-time factor depends on it); ``tests/fmus/test_plant_fmu.py`` checks the bound of
1e-6 m and the energy balance through the FMI interface.
"""

from __future__ import annotations

import math

from .robot import (
    ELBOWS_OUT,
    KinematicsError,
    RobotParameters,
    forward_dynamics,
    inverse_kinematics,
    joint_rates,
    singularity_margins,
)

#: Smallest |sin| singularity margin accepted for an initial pose.
MIN_SINGULARITY_MARGIN = 1e-3
#: Most RK4 sub-steps per step: the work of a step grows with them, and 16 already reach the
#: limit of double precision on the 10 ms step (tests/native/test_native_fmi.py).
MAX_SUBSTEPS = 1000
#: The plant's ``substeps`` check's and :func:`check_pose`'s singularity messages, ``str.format``
#: templates shared by every kind of FMU (the native ``PLANT_MESSAGE_<NAME>`` are generated from
#: them, as are the two constants above: :mod:`fmus.builder.native_data`).
MESSAGES = {
    "substeps_low": "substeps must be at least 1, got {substeps}",
    "substeps_high": "substeps = {substeps} is more than {max_substeps} (the RK4 sub-steps one communication step "
                     "may take)",
    "singularity": "TCP ({x:.6g}, {y:.6g}) m is at a {kind} singularity (margin {margin:.3g} < {min_margin})",
}


class RobotPlant:
    """Numerical model of the real robot.

    Parameters
    ----------
    params : RobotParameters
        The real robot's parameters.
    x0, y0 : float
        Initial TCP position [m]; the robot starts at rest.
    substeps : int
        RK4 sub-steps per call of :meth:`step` (1 to :data:`MAX_SUBSTEPS`).
    working_mode : (int, int)
        Working mode of the inverse kinematics.

    Raises
    ------
    ValueError
        If ``substeps`` is out of range.
    KinematicsError
        If the initial pose is out of reach or at a singularity.
    """

    def __init__(self, params: RobotParameters, x0: float, y0: float, substeps: int = 1,
                 working_mode: tuple[int, int] = ELBOWS_OUT) -> None:
        if int(substeps) < 1:
            raise ValueError(MESSAGES["substeps_low"].format(substeps=substeps))
        if int(substeps) > MAX_SUBSTEPS:
            raise ValueError(MESSAGES["substeps_high"].format(substeps=substeps, max_substeps=MAX_SUBSTEPS))
        self.params = params
        self.substeps = int(substeps)
        self.working_mode = working_mode
        check_pose(params, x0, y0, working_mode)
        self.state = (float(x0), float(y0), 0.0, 0.0)

    def derivative(self, state: tuple[float, float, float, float],
                   tau1: float, tau2: float) -> tuple[float, float, float, float]:
        """Time derivative of a state under held torques.

        Parameters
        ----------
        state : (float, float, float, float)
            ``(x, y, vx, vy)``.
        tau1, tau2 : float
            Torques [N.m].

        Returns
        -------
        (float, float, float, float)
            ``(vx, vy, ax, ay)``.
        """
        x, y, vx, vy = state
        q1, q2 = inverse_kinematics(self.params, x, y, self.working_mode)
        ax, ay = forward_dynamics(self.params, x, y, vx, vy, tau1, tau2, q1, q2)
        return vx, vy, ax, ay

    def step(self, tau1: float, tau2: float, dt: float) -> tuple[float, float, float, float]:
        """Advance the state by ``dt`` seconds with the torques held.

        Parameters
        ----------
        tau1, tau2 : float
            Torques [N.m].
        dt : float
            Step [s], split into ``substeps`` RK4 steps.

        Returns
        -------
        (float, float, float, float)
            The new state ``(x, y, vx, vy)``.

        Raises
        ------
        KinematicsError
            If an intermediate state is out of reach.
        FloatingPointError
            If the state became non-finite.
        """
        h = dt / self.substeps
        x, y, vx, vy = self.state
        f = self.derivative
        for _ in range(self.substeps):  # classical RK4, written out (it runs every 10 ms)
            _, _, ax1, ay1 = f((x, y, vx, vy), tau1, tau2)
            vx2, vy2 = vx + 0.5 * h * ax1, vy + 0.5 * h * ay1
            _, _, ax2, ay2 = f((x + 0.5 * h * vx, y + 0.5 * h * vy, vx2, vy2), tau1, tau2)
            vx3, vy3 = vx + 0.5 * h * ax2, vy + 0.5 * h * ay2
            _, _, ax3, ay3 = f((x + 0.5 * h * vx2, y + 0.5 * h * vy2, vx3, vy3), tau1, tau2)
            vx4, vy4 = vx + h * ax3, vy + h * ay3
            _, _, ax4, ay4 = f((x + h * vx3, y + h * vy3, vx4, vy4), tau1, tau2)
            x += h / 6.0 * (vx + 2.0 * vx2 + 2.0 * vx3 + vx4)
            y += h / 6.0 * (vy + 2.0 * vy2 + 2.0 * vy3 + vy4)
            vx += h / 6.0 * (ax1 + 2.0 * ax2 + 2.0 * ax3 + ax4)
            vy += h / 6.0 * (ay1 + 2.0 * ay2 + 2.0 * ay3 + ay4)
        s = (x, y, vx, vy)
        if not all(math.isfinite(v) for v in s):
            raise FloatingPointError("the plant state became non-finite")
        self.state = s
        return s

    def joint_measurements(self) -> tuple[float, float, float, float]:
        """What the encoders see.

        Returns
        -------
        (float, float, float, float)
            ``(q1, q2, dq1, dq2)`` [rad, rad/s].
        """
        x, y, vx, vy = self.state
        q1, q2 = inverse_kinematics(self.params, x, y, self.working_mode)
        dq1, dq2 = joint_rates(self.params, x, y, vx, vy, q1, q2)
        return q1, q2, dq1, dq2


def check_pose(params: RobotParameters, x: float, y: float,
               working_mode: tuple[int, int] = ELBOWS_OUT,
               min_margin: float = MIN_SINGULARITY_MARGIN) -> tuple[float, float]:
    """Check that ``(x, y)`` is reachable and clear of singularities.

    Parameters
    ----------
    params : RobotParameters
        Geometry checked.
    x, y : float
        TCP position [m].
    working_mode : (int, int)
        Working mode of the inverse kinematics.
    min_margin : float
        Smallest accepted ``|sin|`` margin of either kind.

    Returns
    -------
    (float, float)
        The serial and parallel margins (:func:`~.robot.singularity_margins`).

    Raises
    ------
    KinematicsError
        Naming the pose and the violated condition.
    """
    if not (math.isfinite(x) and math.isfinite(y)):
        raise KinematicsError(f"TCP position ({x}, {y}) is not finite")
    q1, q2 = inverse_kinematics(params, x, y, working_mode)
    serial, parallel = singularity_margins(params, x, y, q1, q2)
    for kind, margin in (("serial", serial), ("parallel", parallel)):
        if margin < min_margin:
            raise KinematicsError(MESSAGES["singularity"].format(x=x, y=y, kind=kind, margin=margin,
                                                                 min_margin=min_margin))
    return serial, parallel
