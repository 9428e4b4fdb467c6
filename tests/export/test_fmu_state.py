"""FMU state through fmpy's FMU2Slave: get/set and (de)serialise reproduce a run bit for bit.

For every FMU: initialise, step, save the state, step N more, restore, step the same N
again: identical outputs, bit for bit. Then serialise the saved state, deserialise it into a
fresh instance (initialised with other parameters) and continue: identical again. Only the
wall-time diagnostics (``compute_time``, ``solve_time``) are left out: they measure the
machine, not the model.
"""

from __future__ import annotations

import contextlib
import json
import math
import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave

from fmus.runtime.reference import SinusoidalReference, preview_names
from fmus.runtime.robot import REAL, inverse_kinematics, joint_rates
from tests.export.conftest import WALL_TIME

TS = 0.01
START, AFTER = 13, 40  # steps before the snapshot (the MPCs' working sets are not empty
                       # there), steps compared after it


@contextlib.contextmanager
def slave(fmu: Path, name: str, parameters: dict | None = None):
    """An initialised ``FMU2Slave`` of ``fmu`` and its variables by name (freed on exit)."""
    md = read_model_description(str(fmu))
    unzipdir = Path(tempfile.mkdtemp(prefix=f"state_{name}_"))
    path_before = list(sys.path)
    s = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(fmu), str(unzipdir)),
                  modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
    try:
        s.instantiate(loggingOn=False)
        s.setupExperiment(startTime=0.0)
        variables = {v.name: v for v in md.modelVariables}
        for pname, value in (parameters or {}).items():
            var = variables[pname]
            (s.setReal if var.type == "Real" else s.setInteger)([var.valueReference], [value])
        s.enterInitializationMode()
        s.exitInitializationMode()
        yield s, md, variables
    finally:
        with contextlib.suppress(Exception):
            s.terminate()
        with contextlib.suppress(Exception):
            s.freeInstance()
        sys.path[:] = path_before  # pythonfmu adds the FMU's resources folder
        shutil.rmtree(unzipdir, ignore_errors=True)


def plant_inputs(k):
    return {"tau1": 1.2 * math.sin(7 * k * TS), "tau2": 1.0 * math.sin(9 * k * TS + 1.0)}


def estimator_inputs(k):
    """Rates that do not match the angles' motion: the monitor detects a fault at once."""
    x, y, vx, vy = 0.1 * math.sin(3 * k * TS), 0.95 + 0.05 * math.cos(2 * k * TS), 0.3, -0.1
    q = inverse_kinematics(REAL, x, y)
    return dict(zip(("q1", "q2", "dq1", "dq2"), (*q, *joint_rates(REAL, x, y, vx, vy, *q))))


def consistent_estimator_inputs(k):
    """A motion whose rates match its angles: the monitor stays healthy until a fault is injected."""
    t = k * TS
    x, y = 0.1 * math.sin(3 * t), 0.95 + 0.05 * math.cos(2 * t)
    vx, vy = 0.3 * math.cos(3 * t), -0.1 * math.sin(2 * t)
    q = inverse_kinematics(REAL, x, y)
    return dict(zip(("q1", "q2", "dq1", "dq2"), (*q, *joint_rates(REAL, x, y, vx, vy, *q))))


REF = SinusoidalReference(amplitude_x=0.25, amplitude_y=0.18, ramp_time=0.5)
_RNG = np.random.default_rng(5)
# estimated states scattered about the reference by about a tube: the MPC's constraints
# become active and its working set changes from step to step
_NOISE = [_RNG.uniform(-1, 1, 4) * np.array([0.01, 0.01, 0.3, 0.3]) for _ in range(START + AFTER)]


def controller_inputs(k):
    preview = np.array([REF.sample((k + j) * TS) for j in range(4)]).T
    x_hat = preview[:4, 0] + _NOISE[k]
    return {**dict(zip(("x_hat", "y_hat", "vx_hat", "vy_hat"), x_hat)),
            **dict(zip(preview_names(), preview.reshape(-1)))}


def stopping_controller_inputs(k):
    """The controller inputs with a sensor fault reported from step START - 3: the stop is in the state."""
    return {**controller_inputs(k), "fault_time": 0.1 if k >= START - 3 else -1.0}


#: FMU[:case] -> (inputs, parameters of the first instance, of the second).
CASES = {
    "Plant5R": (plant_inputs, {"x0": 0.05, "y0": 0.95}, {"x0": -0.1, "y0": 1.0}),
    "TcpEstimator": (estimator_inputs, {"counts_per_revolution": 4096}, {}),
    "TcpEstimator:stuck": (consistent_estimator_inputs,
                           {"counts_per_revolution": 65536, "fault_joint": 2, "fault_stuck_after": (START - 4) * TS},
                           {}),
    "Reference": (lambda k: {}, {"amplitude_x": 0.25, "ramp_time": 0.5}, {}),
    "RmpcT": (controller_inputs, {}, {"feedforward": 0}),
    "Rmpc": (controller_inputs, {}, {}),
    "RmpcTDC": (controller_inputs, {}, {"feedforward": 0}),
    "Ctc": (controller_inputs, {"kp": 400.0, "kd": 40.0, "feedforward": 0}, {"feedforward": 1}),
    "RmpcT:stop": (stopping_controller_inputs, {}, {}),
    "Ctc:stop": (stopping_controller_inputs, {}, {"stop_kp": 100.0}),
    # a loop delay of 2 ms (the designed one): the torque sent last is in the state
    "RmpcT:delayed": (controller_inputs, {"actuation_delay": 0.002}, {}),
    "Ctc:delayed": (controller_inputs, {"actuation_delay": 0.002}, {}),
}


def stepper(s, variables, inputs):
    outputs = [v for v in variables.values() if v.causality == "output" and v.name not in WALL_TIME]
    reals = [v.valueReference for v in outputs if v.type == "Real"]
    integers = [v.valueReference for v in outputs if v.type == "Integer"]

    def step(k):
        values = inputs(k)
        if values:
            s.setReal([variables[n].valueReference for n in values], list(values.values()))
        s.doStep(k * TS, TS)
        return tuple(s.getReal(reals)) + tuple(s.getInteger(integers))
    return step, [v.name for v in outputs if v.type == "Real"] + [v.name for v in outputs if v.type == "Integer"]


def round_trip(fmu: Path, case: str) -> dict:
    """One FMU state round trip of ``case`` (see the module docstring).

    Returns
    -------
    dict
        ``first`` (the outputs of the steps after the snapshot), ``again`` (the same steps
        after restoring it), ``fresh`` (after deserialising it into a second instance with
        other parameters), ``blob`` (the serialised state), ``names`` (the output names)
        and ``md`` (the model description).
    """
    inputs, parameters, other_parameters = CASES[case]
    model = case.partition(":")[0]
    with slave(fmu, f"{model}_a", parameters) as (s, md, variables):
        assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
        step, names = stepper(s, variables, inputs)
        for k in range(START):
            step(k)
        state = s.getFMUstate()
        first = [step(k) for k in range(START, START + AFTER)]
        s.setFMUstate(state)
        again = [step(k) for k in range(START, START + AFTER)]
        blob = bytes(s.serializeFMUstate(state))
        s.freeFMUstate(state)
    with slave(fmu, f"{model}_b", other_parameters) as (s, _, variables):
        restored = s.deSerializeFMUstate(blob)
        s.setFMUstate(restored)
        s.freeFMUstate(restored)
        step, _ = stepper(s, variables, inputs)
        fresh = [step(k) for k in range(START, START + AFTER)]
    return {"first": first, "again": again, "fresh": fresh, "blob": blob, "names": names, "md": md}


@pytest.mark.parametrize("case", list(CASES))
def test_restore_and_deserialise_continue_bit_for_bit(project_fmus, case):
    model, _, kind = case.partition(":")
    trip = round_trip(project_fmus / f"{model}.fmu", case)
    first, again, blob, names = trip["first"], trip["again"], trip["blob"], trip["names"]
    inputs = CASES[case][0]
    assert again == first  # tuples of floats: bit for bit
    assert len(set(first)) > 1, "the outputs do not change: nothing is tested"
    saved = json.loads(blob)
    assert saved["model"] == model and saved["failure"] is None
    if model == "RmpcTDC":  # the disturbance estimate's memory travels with the state
        assert saved["internal"]["controller"]["disturbance"] is not None
        assert any(row[names.index("dhat_x")] != 0.0 for row in first), "the estimate was never exercised"
    if kind == "stuck":  # the monitor detected the fault before the snapshot: its degraded track travels
        assert saved["internal"]["monitor"]["status"][0] == 1 and saved["internal"]["monitor"]["joints"][1][4]
        assert saved["internal"]["faults"]["stuck_value"] is not None
    if kind == "delayed":  # the prediction's torque history travels with the state
        (torque,) = saved["internal"]["prediction"]["torques"]
        assert torque != [0.0, 0.0]
        predicted = [row[names.index("x_pred")] for row in first]
        assert all(p != inputs(k)["x_hat"] for p, k in zip(predicted, range(START, START + AFTER)))
    if kind == "stop":  # the controlled stop started before the snapshot
        assert saved["internal"]["stop"]["start_time"] is not None
        assert {row[names.index("stopping")] for row in first} == {1, 2}  # braking, then the standstill hold
    if model in ("RmpcT", "Rmpc", "RmpcTDC"):
        assert saved["internal"]["controller"]["active_set"], "snapshot with an empty working set"
        assert saved["internal"]["controller"]["previous"] is not None
        iterations = [row[names.index("qp_iterations")] for row in first]
        assert max(iterations) > 0, "the warm start was never exercised"
        assert {row[names.index("qp_status")] for row in first} == {1}
    assert trip["fresh"] == first


def test_plant_state_includes_the_failure_flag(fmus_of_each_kind):
    with slave(fmus_of_each_kind / "Plant5R.fmu", "plant_fail") as (s, _, variables):
        tau = [variables["tau1"].valueReference, variables["tau2"].valueReference]
        s.setReal(tau, [1.0, 0.0])
        s.doStep(0.0, TS)
        healthy = s.getFMUstate()
        s.setReal(tau, [float("nan"), 0.0])
        with pytest.raises(FMICallException):
            s.doStep(TS, TS)
        failed = s.getFMUstate()
        s.setFMUstate(healthy)  # rolled back before the bad step: steps again
        s.setReal(tau, [1.0, 0.0])
        s.doStep(TS, TS)
        s.setFMUstate(failed)   # the failed instance stays failed
        with pytest.raises(FMICallException):
            s.doStep(TS, TS)
        s.freeFMUstate(healthy)
        s.freeFMUstate(failed)
