"""The pythonfmu slaves refuse what the native glue refuses, with the same log lines (issue 28).

Both kinds of FMU through fmpy's ``FMU2Slave`` (the ``fmus_of_each_kind`` fixture): a step of
zero, negative or non-finite size or beyond the time bound, a fixed parameter or an output set,
a value reference of no variable, calls out of the FMI 2.0 calling sequence, parameters beyond
their bounds, a joint state the estimator cannot estimate from, a held output that is not
finite. The native FMU returns ``fmi2Error`` where pythonfmu can return none: the slave logs
the same line with status error, returns ``fmi2OK`` (``fmi2Discard`` from ``fmi2DoStep``), and
refuses every later step with ``fmi2Discard``, as the native FMU does.
"""

from __future__ import annotations

import contextlib
import json
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path

import pytest
from fmpy import calloc, extract, free, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)

from orchestrator.fmu import FMUError
from tests.conftest import fmu_instance

TS = 0.01
OK, DISCARD, ERROR = 0, 2, 3
#: Every slave ever made here, with its callbacks: the libraries stay loaded (pythonfmu's objects
#: can outlive fmi2FreeInstance, orchestrator/fmu.py) and the logger stays callable.
_KEPT: list = []


@dataclass
class Instance:
    """An instance through fmpy's low-level API: the slave, value references by name, the log it sent."""

    slave: FMU2Slave
    vr: dict[str, int]
    kind: str
    md: object
    lines: list[tuple[int, str]] = field(default_factory=list)

    def status(self, function: str, *args) -> int:
        """The FMI status of ``slave.<function>(*args)`` (0 for OK or warning)."""
        try:
            getattr(self.slave, function)(*args)
        except FMICallException as exc:
            return exc.status
        return OK

    def refused(self, status: int) -> int:
        """What this kind returns for a call the native glue refuses with ``fmi2Error`` (``status``: pythonfmu's)."""
        return ERROR if self.kind == "native" else status

    def logged(self, words: str) -> bool:
        """Whether an error line containing ``words`` was logged."""
        return any(status >= ERROR and words in line for status, line in self.lines)

    def step_refused(self, t: float) -> bool:
        """A step from ``t`` is refused with fmi2Discard (the instance has failed)."""
        return self.status("doStep", t, TS) == DISCARD


@contextlib.contextmanager
def logged_instance(fmu: Path, tmp_path: Path, parameters: dict | None = None, initialise: bool = True,
                    name: str = "hard"):
    """An instantiated ``FMU2Slave`` of ``fmu`` with logging on (initialised unless told not; freed on exit)."""
    md = read_model_description(str(fmu))
    kind = "native" if fmu.parent.name == "native" else "python"
    folder = tmp_path / f"{name}_{md.modelName}_{kind}_{len(_KEPT)}"
    s = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(fmu), str(folder)),
                  modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
    inst = Instance(s, {v.name: v.valueReference for v in md.modelVariables}, kind, md)
    types = {v.name: v.type for v in md.modelVariables}

    def log(env, instance, status, category, message):
        inst.lines.append((int(status), (message or b"").decode("utf-8", "replace")))
    callbacks = fmi2CallbackFunctions()
    callbacks.logger = fmi2CallbackLoggerTYPE(log)
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    path_before = list(sys.path)
    s.instantiate(callbacks=callbacks, loggingOn=True)
    _KEPT.append((s, callbacks, log))
    try:
        if initialise:
            s.setupExperiment(startTime=0.0)
            for pname, value in (parameters or {}).items():
                (s.setReal if types[pname] == "Real" else s.setInteger)([inst.vr[pname]], [value])
            s.enterInitializationMode()
            s.exitInitializationMode()
        yield inst
    finally:
        with contextlib.suppress(Exception):
            s.fmi2FreeInstance(s.component)
        sys.path[:] = path_before  # pythonfmu adds the FMU's resources folder


@pytest.mark.parametrize("h", [0.0, -0.01, math.nan, math.inf])
def test_a_step_that_is_not_positive_and_finite_is_refused(fmus_of_each_kind, tmp_path, h):
    with logged_instance(fmus_of_each_kind / "Plant5R.fmu", tmp_path) as inst:
        inst.slave.setReal([inst.vr["tau1"], inst.vr["tau2"]], [1.0, 0.5])
        before = inst.slave.getReal([inst.vr["x"], inst.vr["vx"]])
        assert inst.status("doStep", 0.0, h) == inst.refused(DISCARD)
        assert inst.logged(f"Plant5R 'hard': fmi2DoStep: t = 0 s, step {h:g} s: a step must be positive and finite")
        assert inst.slave.getReal([inst.vr["x"], inst.vr["vx"]]) == before  # nothing integrated (not backwards)
        assert inst.step_refused(0.0)


@pytest.mark.parametrize("t, h, words", [
    (1e20, TS, "fmi2DoStep: t = 1e+20 s is beyond the FMUs' time bound of 1e+09 s"),
    (-2e9, TS, "fmi2DoStep: t = -2e+09 s is beyond the FMUs' time bound of 1e+09 s"),
    (1e9 - 0.005, TS, "fmi2DoStep: t + step = 1e+09 s is beyond the FMUs' time bound of 1e+09 s"),
])
def test_a_step_beyond_the_time_bound_is_refused(fmus_of_each_kind, tmp_path, t, h, words):
    """The estimator's sample clock counted instants in a long long: 1e20 s overflowed it (UBSan)."""
    with logged_instance(fmus_of_each_kind / "TcpEstimator.fmu", tmp_path) as inst:
        assert inst.status("doStep", t, h) == inst.refused(DISCARD)
        assert inst.logged(words), inst.lines
        assert inst.step_refused(0.0)


def test_a_start_time_beyond_the_time_bound_is_refused(fmus_of_each_kind, tmp_path):
    with logged_instance(fmus_of_each_kind / "Reference.fmu", tmp_path, initialise=False) as inst:
        assert inst.status("setupExperiment", None, 1e12) == inst.refused(OK)
        assert inst.logged("fmi2SetupExperiment: startTime = 1e+12 s is beyond the FMUs' time bound of 1e+09 s")


@pytest.mark.parametrize("function, name, value, words", [
    ("setReal", "L1", 0.5, "fmi2SetReal: L1 cannot be set after initialisation (a fixed parameter)"),
    ("setInteger", "substeps", 4, "fmi2SetInteger: substeps cannot be set after initialisation (a fixed parameter)"),
    ("setReal", "x", 1.0, "fmi2SetReal: x cannot be set (not an input or parameter)"),
])
def test_a_fixed_parameter_or_an_output_cannot_be_set_after_initialisation(fmus_of_each_kind, tmp_path, function,
                                                                           name, value, words):
    with logged_instance(fmus_of_each_kind / "Plant5R.fmu", tmp_path) as inst:
        get = inst.slave.getReal if function == "setReal" else inst.slave.getInteger
        before = get([inst.vr[name]])
        assert inst.status(function, [inst.vr[name]], [value]) == inst.refused(OK)
        assert inst.logged(words), inst.lines
        assert get([inst.vr[name]]) == before
        assert inst.step_refused(0.0)


@pytest.mark.parametrize("function, args, words", [
    ("getReal", ([10_000],), "fmi2GetReal: value reference 10000 is not a variable of that type"),
    ("getInteger", (["x"],), "fmi2GetInteger: value reference {x} is not a variable of that type"),
    ("setReal", (["substeps"], [2.0]), "fmi2SetReal: value reference {substeps} is not a variable of that type"),
    ("getBoolean", ([0],), "fmi2GetBoolean: value reference 0 is not a variable of that type"),
    ("setString", ([0], ["a"]), "fmi2SetString: value reference 0 is not a variable of that type"),
])
def test_a_value_reference_of_no_variable_is_refused_without_a_crash(fmus_of_each_kind, tmp_path, function, args,
                                                                     words):
    """pythonfmu turned the slave's KeyError or TypeError into fmi2Fatal, and the process crashed later."""
    with logged_instance(fmus_of_each_kind / "Plant5R.fmu", tmp_path) as inst:
        refs = [inst.vr[r] if isinstance(r, str) else r for r in args[0]]
        assert inst.status(function, refs, *args[1:]) == inst.refused(OK)
        assert inst.logged(words.format(**inst.vr)), inst.lines
        assert inst.step_refused(0.0)


def _terminated(inst):
    inst.slave.terminate()


def _failed_step(inst):
    inst.slave.setReal([inst.vr["tau1"]], [math.nan])
    assert inst.status("doStep", 0.0, TS) == DISCARD


def _error(inst):
    inst.status("setReal", [inst.vr["x"]], [1.0])  # an output: fmi2Error, the error state


#: (before the call, the call, its arguments, the state named, initialised).
SEQUENCES = {
    "terminate before the initialisation": (None, "terminate", (), "instantiated", False),
    "terminate twice": (_terminated, "terminate", (), "terminated", True),
    "enter initialization mode twice": (None, "enterInitializationMode", (), "step complete", True),
    "step before the initialisation": (None, "doStep", (0.0, TS), "instantiated", False),
    "set an input after terminate": (_terminated, "setReal", (["tau1"], [1.0]), "terminated", True),
    "set an input after a failed step": (_failed_step, "setReal", (["tau1"], [1.0]), "step failed", True),
    "setup experiment after an error": (_error, "setupExperiment", (None, 0.0), "error", False),
}


@pytest.mark.parametrize("case", list(SEQUENCES))
def test_a_call_out_of_the_calling_sequence_is_refused_naming_the_function_and_the_state(fmus_of_each_kind,
                                                                                         tmp_path, case):
    before, function, args, state, initialise = SEQUENCES[case]
    with logged_instance(fmus_of_each_kind / "Plant5R.fmu", tmp_path, initialise=initialise) as inst:
        if before is not None:
            before(inst)
        args = tuple([inst.vr[a] for a in arg] if isinstance(arg, list) and isinstance(arg[0], str) else arg
                     for arg in args)
        fmi = "fmi2" + function[0].upper() + function[1:]
        assert inst.status(function, *args) == inst.refused(DISCARD if function == "doStep" else OK)
        assert inst.logged(f"Plant5R 'hard': {fmi} is not allowed in state {state} (the FMI 2.0 calling "
                           "sequence)"), inst.lines


def test_the_calls_the_sequence_allows_still_succeed(fmus_of_each_kind, tmp_path):
    with logged_instance(fmus_of_each_kind / "Plant5R.fmu", tmp_path, initialise=False) as inst:
        s, vr = inst.slave, inst.vr
        s.setupExperiment(startTime=0.0)
        s.setReal([vr["x0"]], [0.05])  # a parameter, before the initialisation
        s.enterInitializationMode()
        s.setInteger([vr["substeps"]], [2])  # and in initialization mode
        s.exitInitializationMode()
        s.setReal([vr["tau1"], vr["tau2"]], [1.0, 0.0])
        s.doStep(0.0, TS)
        s.terminate()
        assert s.getReal([vr["x"]])[0] != 0.05  # outputs are read after terminate
        assert not any(status >= ERROR for status, _ in inst.lines), inst.lines


@pytest.mark.parametrize("model, parameters, words", [
    ("Plant5R", {"substeps": 1_000_000}, "substeps = 1000000 is more than 1000"),
    ("Plant5R", {"substeps": 2**31 - 1}, "substeps = 2147483647 is more than 1000"),
    ("Reference", {"frequency_x": 1e308}, "frequency_x = 1e+308 Hz is out of range: give |frequency_x| <= 1000 Hz"),
    ("Reference", {"frequency_x": math.inf}, "reference parameter frequency_x = inf is not finite"),
    ("Reference", {"amplitude_x": -1e308}, "amplitude_x = -1e+308 m is out of range: give |amplitude_x| <= 1000 m"),
    ("Reference", {"ramp_time": 1e-200}, "ramp_time = 1e-200 s is out of range: give 0 (no ramp) or at least 1e-06"),
    ("Reference", {"preview_step": 1e308}, "preview_step = 1e+308 s is beyond the FMUs' time bound of 1e+09 s"),
    ("Reference", {"preview_step": math.inf}, "preview_step = inf s is beyond the FMUs' time bound of 1e+09 s"),
    ("Reference", {"preview_lead": 1e308}, "preview_lead = 1e+308 s is beyond the FMUs' time bound of 1e+09 s"),
    ("Ctc", {"actuation_delay": 1e308}, "actuation_delay = 1e+308 s is beyond the FMUs' time bound of 1e+09 s"),
    ("RmpcT", {"measurement_delay": 1e10}, "measurement_delay = 1e+10 s is beyond the FMUs' time bound of 1e+09 s"),
    ("TcpEstimator", {"sample_period": 1e-300}, "sample_period = 1e-300 s is out of range: give a period in "
                                                "[1e-06, 1e+09] s"),
])
def test_parameters_beyond_their_bounds_fail_the_initialisation(fmus_of_each_kind, tmp_path, model, parameters,
                                                                words):
    with pytest.raises(FMUError) as info:
        with fmu_instance(fmus_of_each_kind, model, tmp_path, parameters):
            pass
    assert info.value.status >= ERROR and words in str(info.value), str(info.value)


def test_the_reference_at_its_bounds_stays_finite(fmus_of_each_kind, tmp_path):
    """The bounds are enough: the largest sinusoid, the shortest ramp and the longest preview, late."""
    parameters = {"amplitude_x": 1e3, "frequency_x": -1e3, "center_y": -1e3, "ramp_time": 1e-6,
                  "preview_step": 1e8, "preview_lead": 1e9}
    with logged_instance(fmus_of_each_kind / "Reference.fmu", tmp_path, parameters) as inst:
        outputs = [inst.vr[n] for n in inst.vr if n.endswith(("_ref_0", "_ref_1", "_ref_2", "_ref_3"))]
        for t in (0.0, 5e-7, 1.0, 1e9 - 2 * TS):
            assert inst.status("doStep", t, TS) == OK
            assert all(math.isfinite(v) for v in inst.slave.getReal(outputs))


def test_the_estimator_refuses_a_joint_state_it_cannot_estimate_from(fmus_of_each_kind, tmp_path):
    """dq2 = -DBL_MAX held: the carried angle becomes infinite at the second sample (C: NaN x_hat with OK)."""
    with logged_instance(fmus_of_each_kind / "TcpEstimator.fmu", tmp_path) as inst:
        inst.slave.setReal([inst.vr["dq2"]], [-sys.float_info.max])
        assert inst.status("doStep", 0.0, TS) == OK
        assert inst.status("doStep", TS, TS) == DISCARD
        assert inst.logged("TcpEstimator 'hard': t = 0.01 s: the joint state to estimate from ("), inst.lines
        assert inst.logged(") is not finite")
        assert all(math.isfinite(v) for v in inst.slave.getReal([inst.vr[n] for n in ("x_hat", "vx_hat", "vy_hat")]))


def test_a_held_output_that_is_not_finite_fails_the_step(project_fmus, tmp_path):
    """A pythonfmu state restored with a NaN output: between samples the estimator holds it, the step fails.

    (The native FMU refuses such a state when it is restored: tests/native/test_hardening.py.)
    """
    fmu = project_fmus / "TcpEstimator.fmu"
    with logged_instance(fmu, tmp_path, {"sample_offset": 0.005}) as inst:
        s = inst.slave
        state = s.getFMUstate()
        saved = json.loads(bytes(s.serializeFMUstate(state)))
        s.freeFMUstate(state)
        saved["variables"]["x_hat"] = math.nan
        restored = s.deSerializeFMUstate(json.dumps(saved).encode())
        s.setFMUstate(restored)
        s.freeFMUstate(restored)
        assert inst.status("doStep", 0.0, 0.005) == DISCARD  # before the first sample: the outputs are held
        assert inst.logged("t = 0 s: output x_hat = nan is not finite; the TcpEstimator instance 'hard' refuses "
                           "to step"), inst.lines
