"""The interface every controller FMU shares: estimated state and preview in, torques out.

Inputs: ``x_hat, y_hat, vx_hat, vy_hat``, the reference preview (``x_ref_0 ..
ay_ref_3``, see :mod:`fmus.runtime.reference`) and the estimator's ``fault_time``. Outputs:
``tau1, tau2``, the virtual input ``u_x, u_y`` and diagnostics. The design file embedded as
a resource supplies the defaults of the torque limit, the identified model and the stop's
deceleration. On a detected sensor fault (``fault_time >= 0``) every controller tracks the
braking reference of :mod:`fmus.runtime.control.stop` instead of the preview, and stays
stopped.

Every controller is a sampled-data block (:mod:`fmus.runtime.sampling`): it computes at
``t = measurement_delay + k * sample_period`` and holds its outputs in between, and it acts
on the state predicted over the loop delay ``measurement_delay + actuation_delay``
(:mod:`fmus.runtime.control.delay`), with the design made for that delay.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..control.delay import DelayPrediction
from ..control.linearisation import FeedbackLinearisation
from ..control.stop import STOP_BRAKING, STOP_HOLDING, STOP_NONE, ControlledStop
from ..design_data import ControllerDesign, load_design
from ..reference import PREVIEW_STEPS, preview_names
from ..robot import IDENTIFIED, PARAMETER_INFO, RobotParameters
from ..sampling import PERIOD_TOLERANCE, SAMPLE_OFFSET_TEXT, SampleClock, first_sample
from ..start_values import system_start
from .slave_base import SlaveBase

STATE_INPUTS = ("x_hat", "y_hat", "vx_hat", "vy_hat")
_STATE_TEXT = {"x_hat": ("m", "estimated TCP x position"), "y_hat": ("m", "estimated TCP y position"),
               "vx_hat": ("m/s", "estimated TCP x velocity"), "vy_hat": ("m/s", "estimated TCP y velocity")}
_PREVIEW_UNITS = {"x": "m", "y": "m", "vx": "m/s", "vy": "m/s", "ax": "m/s2", "ay": "m/s2"}
PREDICTED_STATE = ("x_pred", "y_pred", "vx_pred", "vy_pred")
#: The sample period's check's message, ``str.format`` template shared by every kind of FMU (the native
#: ``CONTROLLER_MESSAGE_<NAME>``, with the other controller modules' ones: :mod:`fmus.builder.native_data`).
MESSAGES = {
    "sample_period": "sample_period = {period:.9g} s differs from the design's Ts = {ts:.9g} s (the MPC's model "
                     "and sets are made for Ts)",
}


class ControllerSlave(SlaveBase):
    """Common variables and helpers of RmpcT, RmpcTDC, Rmpc and Ctc.

    Parameters
    ----------
    **kwargs
        pythonfmu's slave arguments (``instance_name``, ``resources``, ...); ``design.json``
        is read from the resources folder.

    Raises
    ------
    DesignFileError
        If the embedded ``design.json`` is missing or malformed.
    """

    independent_outputs = ("loop_delay", "sample_count", "application_time")

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self.design = load_design(os.path.join(self.resources or ".", "design.json"))
        # the inputs start at the loop at rest with the default reference (fmus.runtime.start_values)
        start = system_start(self.design.robot_parameters("real"), self.design.robot_parameters("identified"))
        for name, value in zip(STATE_INPUTS, start.estimate):
            unit, text = _STATE_TEXT[name]
            self.add_real(name, "input", unit, text, value)
        self.preview_inputs = preview_names(PREVIEW_STEPS)
        for name, value in zip(self.preview_inputs, start.preview):
            quantity, _, j = name.rsplit("_", 2)
            self.add_real(name, "input", _PREVIEW_UNITS[quantity], f"reference {quantity} at t + {j} steps", value)
        self.add_real("fault_time", "input", "s", "time a sensor fault was detected (negative: none); "
                      "on a fault the controller brings the robot to a controlled stop", -1.0)
        self.add_real("tau1", "output", "N.m", "torque command of joint 1 (saturated at tau_max)")
        self.add_real("tau2", "output", "N.m", "torque command of joint 2 (saturated at tau_max)")
        self.add_real("u_x", "output", "m/s2", "applied virtual input (TCP acceleration) along x")
        self.add_real("u_y", "output", "m/s2", "applied virtual input (TCP acceleration) along y")
        self.add_integer("saturation_count", "output", "1", "steps whose torque had to be clipped at tau_max")
        self.add_real("compute_time", "output", "s", "wall time of this step's control computation")
        self.add_integer("stopping", "output", "1", f"controlled stop after a sensor fault (latched): {STOP_NONE} "
                         f"tracking the reference, {STOP_BRAKING} braking, {STOP_HOLDING} holding still (the MPC's "
                         f"plan not in use)", STOP_NONE)
        self.add_real("stop_time", "output", "s", "time the controlled stop started (-1: none)", -1.0)
        for name, (unit, text) in zip(PREDICTED_STATE, (_STATE_TEXT[n] for n in STATE_INPUTS)):
            self.add_real(name, "output", unit, text.replace("estimated", "predicted") + " at the application "
                          "instant (the estimate carried over the loop delay; the estimate itself without delay)")
        self.add_real("loop_delay", "output", "s", "loop delay the controller compensates and its design was "
                      "made for: measurement_delay + actuation_delay")
        self.add_integer("sample_count", "output", "1", "control samples computed (one per sample_period)")
        self.add_real("application_time", "output", "s", "time the last sample's torque starts to act: its sample "
                      "instant + actuation_delay (-1: no sample yet)", -1.0)
        self.add_real("sample_period", "parameter", "s", "sample period: the controller computes at "
                      "measurement_delay + k sample_period and holds its outputs in between (the design's Ts)",
                      self.design.Ts)
        self.add_real("sample_offset", "parameter", "s", SAMPLE_OFFSET_TEXT + ": the estimator's first reading; "
                      "the controller computes at sample_offset + measurement_delay + k sample_period", 0.0)
        self.add_real("measurement_delay", "parameter", "s", "age of the estimate when the controller computes "
                      "(0 under our Gauss-Seidel master; one communication step under a Jacobi master)", 0.0)
        self.add_real("actuation_delay", "parameter", "s", "time from the computation to the torque acting on "
                      "the plant (0 under our Gauss-Seidel master; one communication step under Jacobi)", 0.0)
        self.add_real("tau_max", "parameter", "N.m", "torque limit of each actuator", self.design.tau_max)
        self.add_real("stop_deceleration", "parameter", "m/s2", "deceleration of the controlled stop on a "
                      "sensor fault (the design's: a fraction of Ubar's inner box)", self.design.stop_deceleration)
        self.add_real("hold_kp", "parameter", "1/s2", "position gain of the standstill hold after the stop "
                      "(the design's)", self.design.hold_kp)
        self.add_real("hold_kd", "parameter", "1/s", "velocity gain of the standstill hold (the design's K)",
                      self.design.axis_gains[1])
        self.add_real("hold_after", "parameter", "s", "time from the braking reference's rest to the standstill "
                      "hold (the design's)", self.design.hold_after)
        names = IDENTIFIED.as_dict()
        identified = IDENTIFIED.with_values(**{k: v for k, v in self.design.identified.items() if k in names})
        for name, value in identified.as_dict().items():
            unit, text = PARAMETER_INFO[name]
            self.add_real(f"model_{name}", "parameter", unit, f"identified model: {text}", value)
        self.linearisation = None
        self.stop = None
        self.controller = None
        self.clock = None
        self.prediction = None
        self.loop_design = None

    def exit_initialization_mode(self) -> None:
        """Build the timing, the feedback linearisation, the stop and the control law from the parameters."""
        self.build_timing()
        self.linearisation = self.build_linearisation()
        self.stop = self.build_stop()
        self.build_controller()

    def build_timing(self) -> None:
        """The sample clock, the delay prediction and the design for the loop delay, from the parameters.

        Raises
        ------
        ValueError
            Naming a sample period other than the design's, a negative delay, or a delay
            the design file has no design for.
        """
        self.require_finite(("sample_period", "sample_offset", "measurement_delay", "actuation_delay"),
                            what="parameter")
        if abs(self.sample_period - self.design.Ts) > PERIOD_TOLERANCE * self.design.Ts:
            raise ValueError(MESSAGES["sample_period"].format(period=self.sample_period, ts=self.design.Ts))
        prediction = DelayPrediction(self.identified_model(), self.sample_period, self.measurement_delay,
                                     self.actuation_delay)
        self.clock = SampleClock(self.sample_period, first_sample(self.sample_offset, self.sample_period)
                                 + self.measurement_delay)
        self.loop_design = self.design.for_delay(prediction.delay)
        self.prediction = prediction
        self.loop_delay = prediction.delay

    def control_design(self) -> ControllerDesign:
        """The design the control law uses: the design file's for the loop delay (after :meth:`build_timing`)."""
        return self.loop_design

    def build_stop(self) -> ControlledStop:
        """The controlled stop from the parameters.

        Returns
        -------
        ControlledStop
            With ``stop_deceleration``, ``hold_kp``, ``hold_kd`` and ``hold_after``.

        Raises
        ------
        ValueError
            Naming a parameter out of range.
        """
        return ControlledStop(self.stop_deceleration, self.hold_kp, self.hold_kd, self.hold_after)

    def build_controller(self) -> None:
        """Build ``self.controller`` from the parameters (the timing and the linearisation are built)."""
        raise NotImplementedError

    def control_step(self, apply_time: float, x: tuple[float, float, float, float], started: float) -> None:
        """The control law's step on the state ``x`` at the application instant (publishes the torques)."""
        raise NotImplementedError

    def step(self, current_time: float, step_size: float) -> None:
        """On a sample instant: predict the state over the loop delay, control it, record the torque.

        Between two sample instants the outputs are held. At an instant the estimate is
        carried over the loop delay (:class:`~fmus.runtime.control.delay.DelayPrediction`),
        the standstill hold or :meth:`control_step` acts on the predicted state at the
        application instant ``current_time + actuation_delay``, and the torque sent joins
        the prediction's history.

        Parameters
        ----------
        current_time : float
            Communication point at the start of the step [s].
        step_size : float
            Communication step [s]; it must not pass a sample instant.

        Raises
        ------
        ValueError
            If the step passes a sample instant, or an input is not finite.
        """
        if not self.clock.is_instant(current_time, step_size):
            return
        started = time.perf_counter()
        x = self.prediction.predict(self.read_state())
        self.x_pred, self.y_pred, self.vx_pred, self.vy_pred = x
        self.sample_count += 1
        self.application_time = apply_time = current_time + self.actuation_delay
        if not self.hold_still(apply_time, x, started):
            self.control_step(apply_time, x, started)
        self.prediction.record(self.tau1, self.tau2)

    def controller_state(self) -> Any:
        """The control law's dynamic state, as JSON types."""
        raise NotImplementedError

    def restore_controller(self, state: Any) -> None:
        """Put :meth:`controller_state`'s output back (the linearisation is rebuilt)."""
        raise NotImplementedError

    def get_internal_state(self) -> dict[str, Any]:
        """The stop's, the control law's and the delay prediction's dynamic state.

        Returns
        -------
        dict
            ``{"stop": state, "controller": state, "prediction": state}``, all ``None``
            before initialisation. Counters and diagnostics are variables and restored as such.
        """
        if self.controller is None:
            return {"stop": None, "controller": None, "prediction": None}
        return {"stop": self.stop.get_state(), "controller": self.controller_state(),
                "prediction": self.prediction.get_state()}

    def set_internal_state(self, internal: dict[str, Any]) -> None:
        """Rebuild from the restored parameters and put the dynamic state back.

        Parameters
        ----------
        internal : dict
            From :meth:`get_internal_state`.
        """
        if internal["controller"] is None:
            self.controller = self.linearisation = self.stop = self.prediction = self.clock = None
            return
        self.build_timing()  # from the restored parameters
        self.prediction.set_state(internal["prediction"])
        self.linearisation = self.build_linearisation()
        self.stop = self.build_stop()
        self.stop.set_state(internal["stop"])
        self.restore_controller(internal["controller"])

    def reference_preview(self, current_time: float, x_hat: Sequence[float]) -> np.ndarray:
        """The preview to track: the reference's, or the braking reference after a sensor fault.

        A ``fault_time`` that is not negative (a time, or NaN: a broken fault signal) starts
        the controlled stop from ``x_hat``; it stays latched.

        Parameters
        ----------
        current_time : float
            Time of the step [s].
        x_hat : sequence of float
            Estimated state ``(x, y, vx, vy)``.

        Returns
        -------
        np.ndarray
            Shape ``(6, N+1)``, rows x, y, vx, vy, ax, ay.
        """
        if not self.stop.active:
            if self.fault_time < 0.0:
                return self.read_preview()
            self.stop.start(current_time, tuple(x_hat))
            self.stopping, self.stop_time = STOP_BRAKING, current_time
            x_stop, y_stop = self.stop.stop_point
            self.log(f"t = {current_time:.6g} s: sensor fault (detected at t = {self.fault_time:.6g} s); "
                     f"controlled stop at ({x_stop:.4f}, {y_stop:.4f}) m in {self.stop.braking_time:.3f} s")
        return self.stop.preview(current_time, self.design.Ts, PREVIEW_STEPS)

    def hold_still(self, current_time: float, x_hat: Sequence[float], started: float) -> bool:
        """Apply the standstill hold if the stop has reached it (then the step is done).

        Checked before :meth:`reference_preview`: a stop holds only well after it started, and
        the hold needs no preview.

        Parameters
        ----------
        current_time : float
            Time of the step [s].
        x_hat : sequence of float
            Estimated state ``(x, y, vx, vy)``.
        started : float
            ``time.perf_counter()`` at the start of the step.

        Returns
        -------
        bool
            Whether the hold's torque was applied.
        """
        if not self.stop.holding(current_time):
            return False
        ux, uy = self.stop.hold_input(tuple(x_hat))
        self.stopping = STOP_HOLDING
        self.apply_torque(x_hat, ux, uy, started)
        return True

    def build_linearisation(self) -> FeedbackLinearisation:
        """Feedback linearisation from the current parameter values.

        Returns
        -------
        FeedbackLinearisation
            With the ``model_*`` parameters as the identified model and ``tau_max``.

        Raises
        ------
        ValueError
            If a parameter is not finite or out of range.
        """
        self.require_finite(["tau_max"], what="parameter")
        return FeedbackLinearisation(self.identified_model(), self.tau_max)

    def identified_model(self) -> RobotParameters:
        """The identified model from the ``model_*`` parameters.

        Raises
        ------
        ValueError
            If a parameter is not finite or out of range.
        """
        names = IDENTIFIED.as_dict()
        self.require_finite([f"model_{n}" for n in names], what="parameter")
        return RobotParameters.from_mapping({n: getattr(self, f"model_{n}") for n in names})

    def read_state(self) -> tuple[float, float, float, float]:
        """The estimated state input.

        Returns
        -------
        (float, float, float, float)
            ``(x_hat, y_hat, vx_hat, vy_hat)``.

        Raises
        ------
        ValueError
            If an entry is NaN or infinite.
        """
        x_hat = (self.x_hat, self.y_hat, self.vx_hat, self.vy_hat)
        total = sum(x_hat)
        if total - total != 0.0:  # NaN or inf somewhere (or an overflowing sum: then checked one by one)
            self.require_finite(STATE_INPUTS)
        return x_hat

    def read_preview(self) -> np.ndarray:
        """The preview input.

        Returns
        -------
        np.ndarray
            Shape ``(6, N+1)``, rows x, y, vx, vy, ax, ay.

        Raises
        ------
        ValueError
            If an entry is NaN or infinite.
        """
        attributes = self.__dict__
        values = [attributes[n] for n in self.preview_inputs]
        total = sum(values)
        if total - total != 0.0:
            self.require_finite(self.preview_inputs)
        return np.array(values).reshape(6, PREVIEW_STEPS + 1)

    def apply_torque(self, x_hat: Sequence[float], ux: float, uy: float, started: float) -> None:
        """Feedback-linearise ``(ux, uy)`` at ``x_hat`` and publish torques and diagnostics.

        Parameters
        ----------
        x_hat : sequence of float
            Estimated state ``(x, y, vx, vy)``.
        ux, uy : float
            Virtual input (TCP acceleration) [m/s^2].
        started : float
            ``time.perf_counter()`` at the start of the step (for ``compute_time``).

        Raises
        ------
        FloatingPointError
            If the torque command is not finite.
        """
        tau1, tau2, clipped = self.linearisation.torque(*x_hat, ux, uy)
        if not (math.isfinite(tau1) and math.isfinite(tau2)):
            raise FloatingPointError(f"torque command ({tau1}, {tau2}) is not finite")
        self.tau1, self.tau2, self.u_x, self.u_y = tau1, tau2, ux, uy
        self.saturation_count += int(clipped)
        self.compute_time = time.perf_counter() - started
