"""Computed torque control: ``tau = D_hat (a_ff + Kd e' + Kp e) + H_hat``, saturated.

``e = r - x_hat`` (position) and ``e' = v_r - v_hat``; ``a_ff`` is the reference
acceleration when ``feedforward`` is on, zero otherwise (the paper's "not able to anticipate
future reference changes" describes the CTC without it). The gains are
``Kp = omega_n^2``, ``Kd = 2 zeta omega_n`` per axis.
"""

from __future__ import annotations

from .linearisation import FeedbackLinearisation

#: The gains' check's message, ``str.format`` template shared by every kind of FMU (the native
#: ``CTC_MESSAGE_<NAME>``, with :data:`fmus.runtime.slaves.fmu_ctc.MESSAGES`:
#: :mod:`fmus.builder.native_data`).
MESSAGES = {
    "gains": "CTC gains must be positive, got kp = {kp}, kd = {kd}",
}


class ComputedTorqueController:
    """CTC in task space on the estimated TCP state.

    Parameters
    ----------
    linearisation : FeedbackLinearisation
        Identified model and torque limit.
    kp, kd : float
        Proportional [1/s^2] and derivative [1/s] gains, equal on both axes.
    feedforward : bool
        Add the reference acceleration.
    """

    def __init__(self, linearisation: FeedbackLinearisation, kp: float, kd: float,
                 feedforward: bool = True) -> None:
        if not (kp > 0 and kd > 0):
            raise ValueError(MESSAGES["gains"].format(kp=kp, kd=kd))
        self.linearisation = linearisation
        self.kp, self.kd = float(kp), float(kd)
        self.feedforward = bool(feedforward)

    def virtual_input(self, x_hat: tuple[float, float, float, float],
                      reference: tuple[float, float, float, float, float, float]) -> tuple[float, float]:
        """Commanded TCP acceleration ``(ux, uy)``.

        Parameters
        ----------
        x_hat : (float, float, float, float)
            Estimated state ``(x, y, vx, vy)``.
        reference : (float, float, float, float, float, float)
            Reference ``(x, y, vx, vy, ax, ay)`` now.

        Returns
        -------
        (float, float)
            ``(ux, uy)`` [m/s^2].
        """
        x, y, vx, vy = x_hat
        rx, ry, rvx, rvy, rax, ray = reference
        ff = 1.0 if self.feedforward else 0.0
        return (ff * rax + self.kd * (rvx - vx) + self.kp * (rx - x),
                ff * ray + self.kd * (rvy - vy) + self.kp * (ry - y))

    def make_step(self, x_hat: tuple[float, float, float, float],
                  reference: tuple[float, float, float, float, float, float],
                  ) -> tuple[float, float, float, float, bool]:
        """The virtual input, feedback-linearised and saturated.

        Parameters
        ----------
        x_hat, reference
            As in :meth:`virtual_input`.

        Returns
        -------
        tuple
            ``(tau1, tau2, ux, uy, clipped)``: torques [N.m], virtual input [m/s^2] and
            whether a torque was clipped at ``tau_max``.
        """
        ux, uy = self.virtual_input(x_hat, reference)
        tau1, tau2, clipped = self.linearisation.torque(*x_hat, ux, uy)
        return tau1, tau2, ux, uy, clipped
