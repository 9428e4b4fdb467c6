"""FMI slave ``Ctc``: computed torque control (thin wrapper of :mod:`fmus.runtime.control.ctc`)."""

import time
from typing import Any

from fmus.runtime.control.ctc import ComputedTorqueController
from fmus.runtime.controller_slave import ControllerSlave


class Ctc(ControllerSlave):
    """Computed torque control with the identified model, saturated at tau_max.

    Parameters
    ----------
    **kwargs
        pythonfmu's slave arguments; the gains' defaults come from the design file's ``ctc``.
    """

    description = ("CTC: tau = D_hat (a_ref + Kd e' + Kp e) + H_hat with the identified 5R model, "
                   "saturated at tau_max")

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        gains = self.design.raw.get("ctc", {})
        self.add_real("kp", "parameter", "1/s2", "proportional gain (omega_n^2)", gains.get("kp", 784.0))
        self.add_real("kd", "parameter", "1/s", "derivative gain (2 zeta omega_n)", gains.get("kd", 56.0))
        self.add_integer("feedforward", "parameter", "1", "1: add the reference acceleration; 0: feedback only",
                         int(gains.get("feedforward", 1)))
        self.controller = None

    def exit_initialization_mode(self) -> None:
        """Build the feedback linearisation and the controller from the parameters."""
        self.require_finite(("kp", "kd"), what="parameter")
        self.linearisation = self.build_linearisation()
        self.controller = ComputedTorqueController(self.linearisation, self.kp, self.kd, bool(self.feedforward))

    def get_internal_state(self) -> dict[str, Any]:
        """Stateless between steps (the saturation count is a variable): only whether it was built.

        Returns
        -------
        dict
            ``{"initialised": bool}``.
        """
        return {"initialised": self.controller is not None}

    def set_internal_state(self, internal: dict[str, Any]) -> None:
        """Rebuild the controller from the restored parameters if it had been built.

        Parameters
        ----------
        internal : dict
            ``{"initialised": bool}``, from :meth:`get_internal_state`.
        """
        self.controller = self.linearisation = None
        if internal["initialised"]:
            self.exit_initialization_mode()  # rebuilt from the restored parameters

    def step(self, current_time: float, step_size: float) -> None:
        """One CTC step on the estimated state and the reference's first preview point.

        Parameters
        ----------
        current_time, step_size : float
            Unused: the control law is static.
        """
        started = time.perf_counter()
        x_hat = self.read_state()
        preview = self.read_preview()
        ux, uy = self.controller.virtual_input(x_hat, tuple(preview[:, 0].tolist()))
        self.apply_torque(x_hat, ux, uy, started)
