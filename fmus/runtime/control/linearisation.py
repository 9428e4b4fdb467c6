"""Nonlinear feedback linearisation with the identified model, and the torque limit.

``tau = D_hat(x_hat) u + H_hat(x_hat)`` turns the robot into two decoupled double
integrators ``x'' = u`` (exactly, if model and estimate were perfect). The torque is then
clipped to ``|tau_i| <= tau_max``; a clip means the design's input set did not hold and is
counted by the caller.
"""

from __future__ import annotations

from ..robot import ELBOWS_OUT, RobotParameters, inverse_dynamics

#: The torque limit's check's message, ``str.format`` template shared by every kind of FMU
#: (the native ``CONTROLLER_MESSAGE_<NAME>``, with the other controller modules' ``MESSAGES``:
#: :mod:`fmus.builder.native_data`).
MESSAGES = {
    "tau_max": "tau_max must be positive, got {tau_max}",
}


class FeedbackLinearisation:
    """Map a virtual input (TCP acceleration) to actuated torques.

    Parameters
    ----------
    model : RobotParameters
        The identified model.
    tau_max : float
        Torque limit of each actuator [N.m].
    working_mode : (int, int)
        Working mode for the inverse kinematics.
    """

    def __init__(self, model: RobotParameters, tau_max: float,
                 working_mode: tuple[int, int] = ELBOWS_OUT) -> None:
        if not tau_max > 0:
            raise ValueError(MESSAGES["tau_max"].format(tau_max=tau_max))
        self.model = model
        self.tau_max = float(tau_max)
        self.working_mode = working_mode

    def torque(self, x: float, y: float, vx: float, vy: float,
               ux: float, uy: float) -> tuple[float, float, bool]:
        """Torques for the virtual input ``(ux, uy)`` at the estimated state, clipped at ``tau_max``.

        Parameters
        ----------
        x, y, vx, vy : float
            Estimated TCP position [m] and velocity [m/s].
        ux, uy : float
            Virtual input (TCP acceleration) [m/s^2].

        Returns
        -------
        tuple
            ``(tau1, tau2, clipped)``: torques [N.m] and whether either was clipped.

        Raises
        ------
        KinematicsError
            If the estimated pose is out of reach or at a singularity.
        """
        tau1, tau2 = inverse_dynamics(self.model, x, y, vx, vy, ux, uy, self.working_mode)
        limit = self.tau_max
        clipped = abs(tau1) > limit or abs(tau2) > limit
        if clipped:
            tau1 = max(-limit, min(limit, tau1))
            tau2 = max(-limit, min(limit, tau2))
        return tau1, tau2, clipped
