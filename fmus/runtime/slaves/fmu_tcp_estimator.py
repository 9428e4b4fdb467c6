"""FMI slave ``TcpEstimator``: TCP state from the encoders, with the plausibility monitor.

A thin wrapper of :mod:`fmus.runtime.estimator` (forward kinematics), :mod:`fmus.runtime.monitor`
(the encoders checked against the drives' rates; the fault status) and
:mod:`fmus.runtime.sensor_faults` (fault injection). The identified geometry, the monitor's
jerk bound and the sample period start at the embedded ``design.json``'s values.
"""

import math
import os
from typing import Any

from fmus.runtime.design_data import DesignFileError, load_design
from fmus.runtime.estimator import TcpStateEstimator
from fmus.runtime.fmi.slave_base import SlaveBase
from fmus.runtime.monitor import PlausibilityMonitor
from fmus.runtime.robot import GEOMETRY_NAMES, IDENTIFIED, PARAMETER_INFO, REAL
from fmus.runtime.sampling import SAMPLE_OFFSET_TEXT, SampleClock, first_sample
from fmus.runtime.sensor_faults import OFF, MeasurementFaults
from fmus.runtime.start_values import system_start

_INPUTS = (("q1", "rad", "measured angle of joint 1"), ("q2", "rad", "measured angle of joint 2"),
           ("dq1", "rad/s", "measured rate of joint 1"), ("dq2", "rad/s", "measured rate of joint 2"))
_OUTPUTS = (("x_hat", "m", "estimated TCP x position"), ("y_hat", "m", "estimated TCP y position"),
            ("vx_hat", "m/s", "estimated TCP x velocity"), ("vy_hat", "m/s", "estimated TCP y velocity"))
#: Fault injection parameters: (name, Real or Integer, unit, text, start).
_FAULT_PARAMETERS = (
    ("fault_joint", int, "1", "fault injection: the joint (1 or 2) whose encoder the stuck, jump and noise "
                              "faults act on", 1),
    ("fault_stuck_after", float, "s", "fault injection: the encoder is stuck from this time on (-1: off)", OFF),
    ("fault_jump_at", float, "s", "fault injection: the reading jumps by fault_jump_size from this time on "
                                  "(-1: off)", OFF),
    ("fault_jump_size", float, "rad", "fault injection: size of the jump", 0.05),
    ("fault_noise_after", float, "s", "fault injection: Gaussian noise on the reading from this time on (-1: off)",
     OFF),
    ("fault_noise_std", float, "rad", "fault injection: standard deviation of the noise", 0.01),
    ("fault_noise_seed", int, "1", "fault injection: seed of the noise", 1),
    ("fault_drop_every", int, "1", "fault injection: every N-th measurement is lost (0: off; N >= 2)", 0),
)
_STATUS_OUTPUTS = (
    ("fault_code", int, "1", "first detected fault: 0 none, 1 reading inconsistent with the rate (stuck, "
                             "jump, noise), 2 non-finite value, 3 lost measurement"),
    ("fault_joint_detected", int, "1", "joint of the detected fault (1, 2; 0: none or both)"),
    ("fault_time", float, "s", "time the fault was detected (-1: none); the controllers stop the robot on it"),
    ("fault_angle_bound", float, "rad", "bound of the error of the joint angle carried on by its rate "
                                        "after a detection (0: none)"),
    ("fault_injected_time", float, "s", "time the injected fault first acted (-1: none; for analysis only)"),
)
#: The ``monitor`` switch's check's message, ``str.format`` template shared by every kind of FMU
#: (the native ``ESTIMATOR_MESSAGE_<NAME>`` are generated from it and from the estimator module's
#: ``MESSAGES`` by the builder's ``native_data``).
MESSAGES = {
    "monitor_switch": "monitor = {monitor} must be 0 (off) or 1 (on)",
}


def _require_finite_estimate(what: str, values) -> None:
    """Refuse a joint state or an estimate that is not finite (the native twin's message)."""
    if not all(math.isfinite(v) for v in values):
        raise ValueError(f"the {what} ({', '.join(f'{v:g}' for v in values)}) is not finite")


class TcpEstimator(SlaveBase):
    """Forward kinematics with the identified geometry, quantisation, monitor and fault injection.

    Parameters
    ----------
    **kwargs
        pythonfmu's slave arguments; the identified geometry, the monitor's jerk bound and
        the sample period default to the embedded ``design.json``'s ``identified`` set,
        ``monitor.joint_jerk_bound`` and ``Ts``. Without a readable ``design.json`` the
        instance is created (Table 1's identified geometry, NaN for the rest) and fails its
        initialisation with the reason (:attr:`design_problem`, one line logged with status
        error).
    """

    description = ("TCP position and velocity estimated from the actuated joints by forward "
                   "kinematics and the Jacobian of the identified geometry; each encoder checked "
                   "against its drive's rate signal")

    independent_outputs = ("fault_injected_time",)

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        try:
            design = load_design(os.path.join(self.resources or ".", "design.json"))
            self.identified, real = design.robot_parameters("identified"), design.robot_parameters("real")
            jerk_bound, sample_period = design.monitor_jerk_bound, design.Ts
            self.design_problem: str | None = None
        except DesignFileError as exc:  # reported by the initialisation (FMI status error), not raised here
            self.identified, real, jerk_bound, sample_period = IDENTIFIED, REAL, math.nan, math.nan
            self.design_problem = f"the embedded design: {exc}"
        # the inputs start at the plant's joints at rest (start_values.system_start)
        for (name, unit, text), start in zip(_INPUTS, system_start(real, self.identified).joints):
            self.add_real(name, "input", unit, text, start)
        for name, unit, text in _OUTPUTS:
            self.add_real(name, "output", unit, text)
        for name in GEOMETRY_NAMES:
            unit, text = PARAMETER_INFO[name]
            self.add_real(name, "parameter", unit, f"identified geometry: {text}",
                          getattr(self.identified, name))
        self.add_integer("counts_per_revolution", "parameter", "1",
                         "encoder resolution in counts per revolution (0: ideal, no quantisation)", 0)
        self.add_integer("monitor", "parameter", "1",
                         "1: check each encoder against its rate signal and report faults; 0: off", 1)
        self.add_real("monitor_jerk_bound", "parameter", "rad/s3",
                      "bound of the joint jerk under held torque (the design's, sampled over X and |tau| <= "
                      "tau_max); fixes the monitor's per-step allowance h^3 J / 12",
                      jerk_bound)
        self.add_real("sample_period", "parameter", "s", "sample period: the estimator reads the encoders at k "
                      "sample_period and holds its outputs in between (the design's Ts)", sample_period)
        self.add_real("sample_offset", "parameter", "s", SAMPLE_OFFSET_TEXT + ": the estimator reads the encoders "
                      "at sample_offset + k sample_period", 0.0)
        for name, kind, unit, text, start in _FAULT_PARAMETERS:
            (self.add_integer if kind is int else self.add_real)(name, "parameter", unit, text, start)
        for name, kind, unit, text in _STATUS_OUTPUTS:
            start = -1.0 if name.endswith("_time") else 0
            (self.add_integer if kind is int else self.add_real)(name, "output", unit, text, start)
        self.estimator = None
        self.faults = None
        self.plausibility = None
        self.clock = None

    def enter_initialization_mode(self) -> None:
        """Refuse the initialisation of an instance without its design (:attr:`design_problem`)."""
        if self.design_problem is not None:
            raise ValueError(self.design_problem)

    def exit_initialization_mode(self) -> None:
        """Build the estimator, monitor and fault injection; estimate from the inputs set so far."""
        self._build()
        self._initial_estimate()

    def _initial_estimate(self) -> None:
        """Outputs valid from initialisation on (they are InitialUnknowns).

        The estimate from the inputs set in initialization mode, so that a master which
        exchanges the initialisation outputs (Jacobi, libcosim) hands the controller a real
        pose at t_0. Inputs that do not give a pose (not set yet) leave the outputs at 0; the
        step checks. The monitor starts at the first step.
        """
        try:
            self.require_finite(("q1", "q2", "dq1", "dq2"))
            estimate = self.estimator.estimate(self.q1, self.q2, self.dq1, self.dq2)
        except (ValueError, ArithmeticError):
            return
        if all(math.isfinite(v) for v in estimate):  # a finite pose, or the outputs stay at 0
            self.x_hat, self.y_hat, self.vx_hat, self.vy_hat = estimate

    def _build(self) -> None:
        if self.design_problem is not None:
            raise ValueError(self.design_problem)
        self.require_finite(GEOMETRY_NAMES + ("sample_period", "sample_offset"), what="parameter")
        offset = first_sample(self.sample_offset, SampleClock(self.sample_period).period)  # the period first
        self.clock = SampleClock(self.sample_period, offset)
        geometry = self.identified.with_values(**{n: getattr(self, n) for n in GEOMETRY_NAMES})
        self.estimator = TcpStateEstimator(geometry, self.counts_per_revolution)
        self.faults = MeasurementFaults(
            self.fault_stuck_after, self.fault_drop_every, self.fault_joint, self.fault_jump_at,
            self.fault_jump_size, self.fault_noise_after, self.fault_noise_std, self.fault_noise_seed)
        if self.monitor not in (0, 1):
            raise ValueError(MESSAGES["monitor_switch"].format(monitor=self.monitor))
        self.plausibility = PlausibilityMonitor(self.estimator.resolution, self.monitor_jerk_bound,
                                                 enabled=bool(self.monitor))

    def get_internal_state(self) -> dict[str, Any]:
        """Whether the estimator was built, the fault-injection and the monitor's state.

        Returns
        -------
        dict
            ``{"initialised": bool, "faults": state, "monitor": state}`` (``None`` before
            initialisation).
        """
        built = self.estimator is not None
        return {"initialised": built, "faults": self.faults.get_state() if built else None,
                "monitor": self.plausibility.get_state() if built else None}

    def set_internal_state(self, internal: dict[str, Any]) -> None:
        """Rebuild the estimator from the restored parameters and put the dynamic state back.

        Parameters
        ----------
        internal : dict
            From :meth:`get_internal_state`.
        """
        self.estimator = None
        if internal["initialised"]:
            self._build()  # rebuilt from the restored parameters (outputs were restored)
            self.faults.set_state(internal["faults"])
            self.plausibility.set_state(internal["monitor"])

    def step(self, current_time: float, step_size: float) -> None:
        """Check and estimate from this step's joint measurements; publish the fault status.

        Parameters
        ----------
        current_time : float
            Time of the measurement [s] (the monitor's and the fault injection's clock).
        step_size : float
            Communication step [s]: the estimator computes only on its sample instants
            (the monitor measures the time between them itself).
        """
        if not self.clock.is_instant(current_time, step_size):
            self.plausibility.rate_sample(current_time, (self.dq1, self.dq2))  # the rates between readings
            return
        readings = self.faults.measure(current_time, (self.q1, self.q2))
        if readings is not None:
            quantise = self.estimator.quantise
            readings = (quantise(readings[0]), quantise(readings[1]))
        joints = self.plausibility.update(current_time, readings, (self.dq1, self.dq2))
        if joints is not None:
            _require_finite_estimate("joint state to estimate from", joints)
            estimate = self.estimator.state_from_joints(*joints)
            _require_finite_estimate("estimate", estimate)
            self.x_hat, self.y_hat, self.vx_hat, self.vy_hat = estimate
        status = self.plausibility.status
        if status.code and not self.fault_code:
            self.log(f"t = {current_time:.6g} s: sensor fault detected (code {status.code}, joint {status.joint})")
        self.fault_code, self.fault_joint_detected, self.fault_time = status.code, status.joint, status.time
        self.fault_angle_bound = self.plausibility.angle_bound
        first = self.faults.first_fault_time
        self.fault_injected_time = -1.0 if first is None else first
