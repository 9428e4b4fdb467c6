"""TCP state estimation from the actuated joints (forward kinematics and the Jacobian).

The estimator believes in the *identified* geometry; the difference between its output and
the true TCP state is the estimation error ``v = x - x_hat`` that the robust controller
must absorb. An optional encoder resolution quantises the measured angles the way an
incremental encoder does (``q_meas = delta * round(q / delta)``, ``delta = 2 pi / counts``);
the joint rates are taken as the drive's velocity signal and are not quantised. The fault
injection is :mod:`.sensor_faults`, the plausibility monitor :mod:`.monitor`.
"""

from __future__ import annotations

import math

from .robot import TCP_UP, RobotParameters, forward_kinematics, tcp_velocity

#: The encoder resolution's check's message, ``str.format`` template shared by every kind of FMU
#: (the native ``ESTIMATOR_MESSAGE_<NAME>`` are generated from it and from the slave's
#: :data:`fmus.runtime.slaves.fmu_tcp_estimator.MESSAGES`: :mod:`fmus.builder.native_data`).
MESSAGES = {
    "counts": "counts_per_revolution must be >= 0, got {counts}",
}


class TcpStateEstimator:
    """Estimate ``(x, y, vx, vy)`` of the TCP from ``(q1, q2, dq1, dq2)``.

    Parameters
    ----------
    geometry : RobotParameters
        Parameter set whose geometry is used (inertias are ignored).
    counts_per_revolution : int
        Encoder resolution; 0 means ideal (no quantisation).
    assembly_mode : int
        Assembly mode of the forward kinematics (+1: TCP above the elbows).
    """

    def __init__(self, geometry: RobotParameters, counts_per_revolution: int = 0,
                 assembly_mode: int = TCP_UP) -> None:
        if int(counts_per_revolution) < 0:
            raise ValueError(MESSAGES["counts"].format(counts=counts_per_revolution))
        self.geometry = geometry
        self.counts_per_revolution = int(counts_per_revolution)
        self.assembly_mode = assembly_mode

    @property
    def resolution(self) -> float:
        """The encoder's resolution δ = 2π / counts [rad] (0 if ideal)."""
        return 0.0 if self.counts_per_revolution == 0 else 2.0 * math.pi / self.counts_per_revolution

    def quantise(self, angle: float) -> float:
        """The encoder's reading of an angle.

        Parameters
        ----------
        angle : float
            True angle [rad].

        Returns
        -------
        float
            ``angle`` rounded to the encoder's resolution (unchanged if ideal).
        """
        if self.counts_per_revolution == 0 or not math.isfinite(angle):
            return angle  # ideal, or a non-finite reading left to the monitor
        delta = 2.0 * math.pi / self.counts_per_revolution
        return delta * round(angle / delta)

    def estimate(self, q1: float, q2: float, dq1: float, dq2: float) -> tuple[float, float, float, float]:
        """TCP position [m] and velocity [m/s] estimated from the joint measurements.

        Parameters
        ----------
        q1, q2 : float
            Measured angles [rad] (quantised here).
        dq1, dq2 : float
            Measured joint rates [rad/s].

        Returns
        -------
        (float, float, float, float)
            ``(x, y, vx, vy)``.

        Raises
        ------
        KinematicsError
            If the measured angles do not close the loop or sit on a parallel singularity.
        """
        return self.state_from_joints(self.quantise(q1), self.quantise(q2), dq1, dq2)

    def state_from_joints(self, q1: float, q2: float, dq1: float, dq2: float) -> tuple[float, float, float, float]:
        """TCP position [m] and velocity [m/s] of joint values taken as they are (no quantisation).

        Parameters
        ----------
        q1, q2 : float
            Angles [rad].
        dq1, dq2 : float
            Joint rates [rad/s].

        Returns
        -------
        (float, float, float, float)
            ``(x, y, vx, vy)``.

        Raises
        ------
        KinematicsError
            If the angles do not close the loop or sit on a parallel singularity.
        """
        x, y = forward_kinematics(self.geometry, q1, q2, self.assembly_mode)
        vx, vy = tcp_velocity(self.geometry, x, y, q1, q2, dq1, dq2)
        return x, y, vx, vy
