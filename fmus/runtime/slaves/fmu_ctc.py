"""FMI slave ``Ctc``: computed torque control (thin wrapper of :mod:`fmus.runtime.control.ctc`)."""

from typing import Any

from fmus.runtime.control.ctc import ComputedTorqueController
from fmus.runtime.fmi.controller_slave import ControllerSlave

#: The stop's gains' check's message, ``str.format`` template shared by every kind of FMU (the
#: native ``CTC_MESSAGE_<NAME>`` are generated from it and from the CTC module's ``MESSAGES`` by
#: the builder's ``native_data``).
MESSAGES = {
    "stop_gain": "{name} = {value} must be > 0 (the stop's gains)",
}


class Ctc(ControllerSlave):
    """Computed torque control with the identified model, saturated at tau_max.

    Parameters
    ----------
    **kwargs
        pythonfmu's slave arguments; the gains' defaults come from the design file's ``ctc``.
    """

    description = ("CTC: tau = D_hat (a_ref + Kd e' + Kp e) + H_hat with the identified 5R model, "
                   "saturated at tau_max; on a sensor fault a controlled stop with the design's gain K")

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        gains = self.design.raw.get("ctc", {})
        self.add_real("kp", "parameter", "1/s2", "proportional gain (omega_n^2)", gains.get("kp", 784.0))
        self.add_real("kd", "parameter", "1/s", "derivative gain (2 zeta omega_n)", gains.get("kd", 56.0))
        self.add_integer("feedforward", "parameter", "1", "1: add the reference acceleration; 0: feedback only",
                         int(gains.get("feedforward", 1)))
        # the stop's gains: the design's tube gain K (u = K x), a well-damped sampled loop (spectral
        # radius of A + BK 0.67 with the default design); the tracking gains need not be (omega_n =
        # 100 1/s at 10 ms puts a pole of the sampled double integrator at -1)
        kp_stop, kd_stop = self.design.axis_gains
        self.add_real("stop_kp", "parameter", "1/s2", "proportional gain of the controlled stop (the design's K)",
                      kp_stop)
        self.add_real("stop_kd", "parameter", "1/s", "derivative gain of the controlled stop (the design's K)",
                      kd_stop)
        self.stop_law = None

    def build_controller(self) -> None:
        """Build the controller from the gains."""
        self.require_finite(("kp", "kd", "stop_kp", "stop_kd"), what="parameter")
        for name in ("stop_kp", "stop_kd"):
            if not getattr(self, name) > 0.0:
                raise ValueError(MESSAGES["stop_gain"].format(name=name, value=getattr(self, name)))
        self.controller = ComputedTorqueController(self.linearisation, self.kp, self.kd, bool(self.feedforward))
        self.stop_law = ComputedTorqueController(self.linearisation, self.stop_kp, self.stop_kd, True)

    def controller_state(self) -> dict[str, Any]:
        """Stateless between steps (the saturation count is a variable): an empty state."""
        return {}

    def restore_controller(self, state: Any) -> None:
        """Rebuild the controller from the restored parameters (``state`` is empty: nothing else to restore)."""
        self.build_controller()

    def control_step(self, apply_time: float, x: tuple[float, float, float, float], started: float) -> None:
        """One CTC step on the (predicted) state and the first point of the reference (or the stop).

        Parameters
        ----------
        apply_time : float
            The application instant [s].
        x : (float, float, float, float)
            The state at the application instant.
        started : float
            ``time.perf_counter()`` at the start of the step.
        """
        preview = self.reference_preview(apply_time, x)
        law = self.stop_law if self.stop.active else self.controller
        ux, uy = law.virtual_input(x, tuple(preview[:, 0].tolist()))
        self.apply_torque(x, ux, uy, started)
