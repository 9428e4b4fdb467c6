"""FMI slave ``TcpEstimator``: TCP state from the encoders (thin wrapper of :mod:`fmus.runtime.estimator`)."""

import math
from typing import Any

from fmus.runtime.estimator import MeasurementFaults, TcpStateEstimator
from fmus.runtime.robot import GEOMETRY_NAMES, IDENTIFIED, PARAMETER_INFO
from fmus.runtime.slave_base import SlaveBase

_INPUTS = (("q1", "rad", "measured angle of joint 1"), ("q2", "rad", "measured angle of joint 2"),
           ("dq1", "rad/s", "measured rate of joint 1"), ("dq2", "rad/s", "measured rate of joint 2"))
_OUTPUTS = (("x_hat", "m", "estimated TCP x position"), ("y_hat", "m", "estimated TCP y position"),
            ("vx_hat", "m/s", "estimated TCP x velocity"), ("vy_hat", "m/s", "estimated TCP y velocity"))


class TcpEstimator(SlaveBase):
    """Forward kinematics and Jacobian with the identified geometry; optional encoder quantisation.

    Parameters
    ----------
    **kwargs
        pythonfmu's slave arguments.
    """

    description = ("TCP position and velocity estimated from the actuated joints by forward "
                   "kinematics and the Jacobian of the identified geometry")

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        for name, unit, text in _INPUTS:
            self.add_real(name, "input", unit, text)
        for name, unit, text in _OUTPUTS:
            self.add_real(name, "output", unit, text)
        for name in GEOMETRY_NAMES:
            unit, text = PARAMETER_INFO[name]
            self.add_real(name, "parameter", unit, f"identified geometry: {text}", getattr(IDENTIFIED, name))
        self.add_integer("counts_per_revolution", "parameter", "1",
                         "encoder resolution in counts per revolution (0: ideal, no quantisation)", 0)
        # fault injection (docs/faults.md); off by default
        self.add_real("fault_stuck_after", "parameter", "s",
                      "fault injection: the encoder of joint 1 is stuck (q1 frozen) from this time on "
                      "(negative: off)", -1.0)
        self.add_integer("fault_drop_every", "parameter", "1",
                         "fault injection: every N-th measurement is lost and the previous estimate "
                         "is held (0: off)", 0)
        self.estimator = None
        self.faults = None

    def exit_initialization_mode(self) -> None:
        """Build the estimator and the fault injection; estimate from the inputs set so far."""
        self._build()
        self._initial_estimate()

    def _initial_estimate(self):
        """Outputs valid from initialisation on (they are InitialUnknowns).

        The estimate from the inputs set in initialization mode, so that a master which
        exchanges the initialisation outputs (Jacobi, libcosim) hands the controller a real
        pose at t_0. Inputs that do not give a pose (not set yet) leave the outputs at 0; the
        step checks.
        """
        try:
            self.require_finite(("q1", "q2", "dq1", "dq2"))
            estimate = self.estimator.estimate(self.q1, self.q2, self.dq1, self.dq2)
        except (ValueError, ArithmeticError):
            return
        if all(math.isfinite(v) for v in estimate):
            self.x_hat, self.y_hat, self.vx_hat, self.vy_hat = estimate

    def _build(self):
        self.require_finite(GEOMETRY_NAMES, what="parameter")
        geometry = IDENTIFIED.with_values(**{n: getattr(self, n) for n in GEOMETRY_NAMES})
        self.estimator = TcpStateEstimator(geometry, self.counts_per_revolution)
        self.faults = MeasurementFaults(self.fault_stuck_after, self.fault_drop_every)

    def get_internal_state(self) -> dict[str, Any]:
        """Whether the estimator was built, and the fault-injection state.

        Returns
        -------
        dict
            ``{"initialised": bool, "faults": state}`` (step count and frozen q1, ``None``
            before initialisation).
        """
        return {"initialised": self.estimator is not None,
                "faults": None if self.faults is None else self.faults.get_state()}

    def set_internal_state(self, internal: dict[str, Any]) -> None:
        """Rebuild the estimator from the restored parameters and put the fault state back.

        Parameters
        ----------
        internal : dict
            ``{"initialised": bool, "faults": state}``, from :meth:`get_internal_state`.
        """
        self.estimator = None
        if internal["initialised"]:
            self._build()  # rebuilt from the restored parameters (outputs were restored)
            if internal.get("faults") is not None:
                self.faults.set_state(internal["faults"])

    def step(self, current_time: float, step_size: float) -> None:
        """Estimate the TCP state from this step's joint measurements (or hold it if lost).

        Parameters
        ----------
        current_time : float
            Time of the measurement [s], the fault injection's clock.
        step_size : float
            Unused: the estimate is static.
        """
        self.require_finite(("q1", "q2", "dq1", "dq2"))
        q1 = self.faults.measure(current_time, self.q1)
        if q1 is None:  # lost measurement: hold the previous estimate
            return
        self.x_hat, self.y_hat, self.vx_hat, self.vy_hat = self.estimator.estimate(
            q1, self.q2, self.dq1, self.dq2)
