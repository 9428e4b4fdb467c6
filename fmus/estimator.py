"""TCP state estimation from the actuated joints (forward kinematics and the Jacobian).

The estimator believes in the *identified* geometry; the difference between its output and
the true TCP state is the estimation error ``v = x - x_hat`` that the robust controller
must absorb. An optional encoder resolution quantises the measured angles the way an
incremental encoder does (``q_meas = delta * round(q / delta)``, ``delta = 2 pi / counts``);
the joint rates are taken as the drive's velocity signal and are not quantised.
"""

from __future__ import annotations

import math

from .robot import TCP_UP, RobotParameters, forward_kinematics, tcp_velocity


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
            raise ValueError(f"counts_per_revolution must be >= 0, got {counts_per_revolution}")
        self.geometry = geometry
        self.counts_per_revolution = int(counts_per_revolution)
        self.assembly_mode = assembly_mode

    def quantise(self, angle: float) -> float:
        """The encoder's reading of ``angle`` [rad]."""
        if self.counts_per_revolution == 0:
            return angle
        delta = 2.0 * math.pi / self.counts_per_revolution
        return delta * round(angle / delta)

    def estimate(self, q1: float, q2: float, dq1: float, dq2: float) -> tuple[float, float, float, float]:
        """TCP position [m] and velocity [m/s] estimated from the joint measurements.

        Raises
        ------
        KinematicsError
            If the measured angles do not close the loop or sit on a parallel singularity.
        """
        q1, q2 = self.quantise(q1), self.quantise(q2)
        x, y = forward_kinematics(self.geometry, q1, q2, self.assembly_mode)
        vx, vy = tcp_velocity(self.geometry, x, y, q1, q2, dq1, dq2)
        return x, y, vx, vy
