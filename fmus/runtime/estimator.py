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
        if self.counts_per_revolution == 0:
            return angle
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
        q1, q2 = self.quantise(q1), self.quantise(q2)
        x, y = forward_kinematics(self.geometry, q1, q2, self.assembly_mode)
        vx, vy = tcp_velocity(self.geometry, x, y, q1, q2, dq1, dq2)
        return x, y, vx, vy


class MeasurementFaults:
    """Fault injection on the encoder measurements of the estimator (off by default).

    Parameters
    ----------
    stuck_after : float
        Time [s] from which the encoder of joint 1 is stuck: from the first communication
        point ``t_k >= stuck_after`` on, the q1 reading keeps the value read at that point
        (dq1, the drive's rate signal, stays live). Negative: never.
    drop_every : int
        Every ``drop_every``-th measurement is lost: at steps ``k = N, 2N, ...`` (never at
        ``k = 0``, when there is no previous estimate) the estimator holds its previous
        estimate, a stale measurement one step old. 0: never.
    """

    def __init__(self, stuck_after: float = -1.0, drop_every: int = 0) -> None:
        if not math.isfinite(stuck_after):
            raise ValueError(f"fault_stuck_after must be finite (negative: off), got {stuck_after}")
        if int(drop_every) < 0:
            raise ValueError(f"fault_drop_every must be >= 0 (0: off), got {drop_every}")
        self.stuck_after = float(stuck_after)
        self.drop_every = int(drop_every)
        self.steps = 0
        self.stuck_value: float | None = None

    def measure(self, t: float, q1: float) -> float | None:
        """The q1 reading at step time ``t``, or ``None`` if this step's measurement is lost.

        Call once per step, in order.

        Parameters
        ----------
        t : float
            Time of the communication point [s].
        q1 : float
            The encoder's reading of joint 1 [rad].

        Returns
        -------
        float or None
            The reading the estimator gets, or ``None`` (hold the previous estimate).
        """
        k, self.steps = self.steps, self.steps + 1
        if self.drop_every and k > 0 and k % self.drop_every == 0:
            return None
        if self.stuck_after >= 0.0 and t >= self.stuck_after - 1e-9 * max(1.0, abs(self.stuck_after)):
            if self.stuck_value is None:
                self.stuck_value = q1
            return self.stuck_value
        return q1

    def get_state(self) -> dict:
        """The dynamic fault state.

        Returns
        -------
        dict
            ``steps`` and ``stuck_value`` (JSON types).
        """
        return {"steps": self.steps, "stuck_value": self.stuck_value}

    def set_state(self, state: dict) -> None:
        """Restore :meth:`get_state`'s output.

        Parameters
        ----------
        state : dict
            As returned by :meth:`get_state`.
        """
        self.steps = int(state["steps"])
        self.stuck_value = None if state["stuck_value"] is None else float(state["stuck_value"])
