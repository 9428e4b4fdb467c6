"""The native FMUs against crafted FMU states, calls out of the calling sequence and bad data (issue 28).

Through the FMI interface (fmpy's ``FMU2Slave``, the C host ``fmi2_host.c``): a serialised
state edited at a field's offset (found by compiling ``offsetof`` against the FMU's own
``sources/``) is refused naming the field and restores nothing (a fault joint of 3 overflowed
a stack buffer, 64 torque segments read out of bounds); the glue's own fields (phase, failure
flag and text, time, outputs) are checked too; a state of another FMU, a freed instance and an
fmuType of neither kind are refused; calls out of the FMI 2.0 table fail naming the function
and the state (the pythonfmu twins' side: tests/fmus/test_slave_hardening.py); a QP resource
with a non-finite or non-positive-definite Hessian fails the initialisation; and, rebuilt
under the sanitizers, a time or a delay of 1e20 s or 1e308 s and a failed QP setup leave no
report (UBSan's float-cast-overflow, which -fsanitize=undefined leaves out in GCC, included).
"""

from __future__ import annotations

import ctypes
import json
import math
import shutil
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fmus.builder.native_fmu import compiler
from orchestrator.fmu import FMUError
from tests.conftest import fmu_instance
from tests.export.test_fmu_state import consistent_estimator_inputs, controller_inputs, plant_inputs
from tests.fmus.test_slave_hardening import ERROR, OK, TS, logged_instance
from tests.native.test_c_host import (
    ALL_SANITIZERS,
    SANITIZER_ENV,
    Unpacked,
    assert_clean,
    compile_host,
    rebuilt_under,
    run_host,
)
from tests.native.test_native_fmi import qp_data_of, with_qp_data

#: Bytes of a serialised state's header (magic, GUID, size) before the instance's block.
HEADER = 32 + 64 + 8
PROBE = r"""
#include <stdio.h>
#include MODEL_FILE
int main(void)
{
    size_t head = (sizeof(InstanceStatus) + 15) / 16 * 16;
    printf("{\"time\": %zu, \"phase\": %zu, \"failed\": %zu, \"failure\": %zu, \"failure_size\": %zu, \"r\": %zu, "
           "\"i\": %zu, \"state\": %zu", offsetof(InstanceStatus, time), offsetof(InstanceStatus, phase),
           offsetof(InstanceStatus, failed), offsetof(InstanceStatus, failure), sizeof ((InstanceStatus *)0)->failure,
           head, head + N_VARIABLES * sizeof(double),
           head + (N_VARIABLES * (sizeof(double) + sizeof(int)) + 15) / 16 * 16);
    FIELDS
    printf("}\n");
    return 0;
}
"""
#: model -> (its model file, {field: the offsetof expression in its model state}).
FIELDS = {
    "Plant5R": ("plant5r.c", {"substeps": "offsetof(Plant, substeps)", "x": "offsetof(Plant, x)"}),
    "TcpEstimator": ("tcp_estimator.c", {"fault_joint": "offsetof(Estimator, faults.joint)",
                                         "fault_steps": "offsetof(Estimator, faults.steps)",
                                         "monitor_code": "offsetof(Estimator, monitor.code)"}),
    "Ctc": ("ctc.c", {"segments": "offsetof(Ctc, controller.segments)",
                      "stop_active": "offsetof(Ctc, controller.stop_active)"}),
    "RmpcT": ("tube_mpc_slave.c", {"segments": "offsetof(TubeMpcFmu, controller.segments)",
                                   "active": "offsetof(TubeMpcFmu, mpc.active)"}),
}


@pytest.fixture(scope="module")
def layout(native_fmus, tmp_path_factory):
    """``layout(model)``: byte offsets in the instance's block (status fields, r, i, the model state and FIELDS)."""
    found = {}

    def offsets(model: str) -> dict[str, int]:
        if model not in found:
            folder = tmp_path_factory.mktemp(f"layout_{model}")
            Unpacked(native_fmus / f"{model}.fmu", folder)
            model_file, fields = FIELDS[model]
            (folder / "probe.c").write_text(PROBE)
            printed = "".join(f'printf(", \\"{name}\\": %zu", {expr});' for name, expr in fields.items())
            sources = [str(p) for p in sorted((folder / "sources").rglob("*.c")) if p.name != model_file]
            subprocess.run([compiler(), "-std=c11", "-D_POSIX_C_SOURCE=200809L", "-I", str(folder / "sources"),
                            f'-DMODEL_FILE="{model_file}"', f"-DFIELDS={printed}", str(folder / "probe.c"),
                            *sources, "-lm", "-o", str(folder / "probe")], check=True)
            found[model] = json.loads(subprocess.run([str(folder / "probe")], capture_output=True, text=True,
                                                     check=True).stdout)
        return found[model]
    return offsets


def serialised(inst) -> bytes:
    state = inst.slave.getFMUstate()
    blob = bytes(inst.slave.serializeFMUstate(state))
    inst.slave.freeFMUstate(state)
    return blob


def restore_status(inst, blob: bytes) -> int:
    """The status of fmi2SetFMUstate of the deserialised ``blob``."""
    state = inst.slave.deSerializeFMUstate(blob)
    try:
        return inst.status("setFMUstate", state)
    finally:
        inst.slave.freeFMUstate(state)


def edited(blob: bytes, offset: int, fmt: str, value) -> bytes:
    """``blob`` with ``value`` packed (little-endian ``fmt``) at ``offset`` of the instance's block."""
    at = HEADER + offset
    packed = struct.pack("<" + fmt, value)
    return blob[:at] + packed + blob[at + len(packed):]


def stepped(inst, inputs, steps: int, first: int = 0) -> None:
    for k in range(first, first + steps):
        values = inputs(k)
        inst.slave.setReal([inst.vr[n] for n in values], list(values.values()))
        inst.slave.doStep(k * TS, TS)


def outputs(inst) -> list[float]:
    """The Real outputs but the wall-time diagnostics."""
    return inst.slave.getReal([v.valueReference for v in inst.md.modelVariables if v.causality == "output"
                               and v.type == "Real" and v.name not in ("compute_time", "solve_time")])


def assert_refused(inst, saved: bytes, crafted: bytes, words: str, steps: int, inputs) -> None:
    """``crafted`` (``saved`` after ``steps`` steps, edited) is refused naming ``words`` and restores nothing.

    Then ``saved`` restores the instance, which steps on.
    """
    before = outputs(inst)
    assert restore_status(inst, crafted) == ERROR
    assert inst.logged(f"fmi2SetFMUstate: the FMU state is refused, nothing restored: {words}"), inst.lines[-3:]
    assert outputs(inst) == before  # nothing of the crafted state arrived
    assert inst.step_refused(steps * TS)  # the refusal is an fmi2Error: the instance has failed
    assert restore_status(inst, saved) == OK
    stepped(inst, inputs, 1, first=steps)


@pytest.mark.parametrize("joint, words", [
    (3, "the fault injection's joint 3 differs from its parameter fault_joint = 2"),
    (1 << 30, "the fault injection's joint 1073741824 differs from its parameter fault_joint = 2"),
])
def test_a_crafted_fault_joint_is_refused(native_fmus, layout, tmp_path, joint, words):
    """Restored unchecked, joint 3 indexed the readings past their end (ASan: stack-buffer-overflow)."""
    at = layout("TcpEstimator")
    with logged_instance(native_fmus / "TcpEstimator.fmu", tmp_path, {"fault_joint": 2, "fault_stuck_after": 0.03,
                                                                        "counts_per_revolution": 65536}) as inst:
        stepped(inst, consistent_estimator_inputs, 6)
        blob = serialised(inst)
        assert restore_status(inst, blob) == OK  # the state as saved restores

        def refused(offset, fmt, value, words):
            assert_refused(inst, blob, edited(blob, offset, fmt, value), words, 6, consistent_estimator_inputs)
        refused(at["state"] + at["fault_joint"], "i", joint, words)
        refused(at["i"] + 4 * inst.vr["fault_joint"], "i", 3, "fault_joint = 3 is not a joint of the 5R robot")
        refused(at["state"] + at["fault_steps"], "q", -5, "the fault injection's step count is negative")
        refused(at["state"] + at["monitor_code"], "i", 9, "the plausibility monitor's latched fault (code, joint) is "
                "not one of the monitor's")


@pytest.mark.parametrize("model", ["Ctc", "RmpcT"])
def test_a_crafted_torque_segment_count_is_refused(native_fmus, layout, tmp_path, model):
    """With a 2 ms loop delay the prediction has one segment; restored unchecked, 64 read past the history."""
    at = layout(model)
    with logged_instance(native_fmus / f"{model}.fmu", tmp_path, {"actuation_delay": 0.002}) as inst:
        stepped(inst, controller_inputs, 5)
        blob = serialised(inst)

        def refused(offset, fmt, value, words):
            assert_refused(inst, blob, edited(blob, offset, fmt, value), words, 5, controller_inputs)
        for segments in (64, -1):
            refused(at["state"] + at["segments"], "i", segments,
                    f"the delay prediction has {segments} torque segments; its loop delay gives 1")
        if model == "Ctc":
            refused(at["state"] + at["stop_active"], "i", 2, "the controller's flags are not 0 or 1")
        else:
            refused(at["state"] + at["active"], "B", 7, "the MPC's working set holds a value other than 0 or 1")


def test_the_glue_checks_the_instance_s_own_fields(native_fmus, layout, tmp_path):
    at = layout("Plant5R")
    with logged_instance(native_fmus / "Plant5R.fmu", tmp_path) as inst:
        stepped(inst, plant_inputs, 3)
        blob = serialised(inst)
        cases = [
            (at["phase"], "i", 9, "the life-cycle phase 9 is not one of the glue's"),
            (at["failed"], "i", 7, "the failure flag 7 is not 0, 1 or 2"),
            (at["time"], "d", math.nan, "the time nan s is not finite or beyond the FMUs' time bound of 1e+09 s"),
            (at["time"], "d", 1e20, "the time 1e+20 s is not finite or beyond"),
            (at["failure"], f"{at['failure_size']}s", b"x" * at["failure_size"], "the failure text is not "
                                                                                  "NUL-terminated"),
            (at["r"] + 8 * inst.vr["x"], "d", math.nan, "output x = nan is not finite in a state that has not "
                                                           "failed"),
            (at["i"] + 4 * inst.vr["substeps"], "i", 10**6, "substeps = 1000000 is more than 1000"),
            (at["state"] + at["substeps"], "i", 10**6, "the plant's robot model or its substeps (1000000) differ from "
                                                        "its parameters'"),
            (at["state"] + at["x"], "d", math.inf, "the plant's state (inf, "),
        ]
        for offset, fmt, value, words in cases:
            assert_refused(inst, blob, edited(blob, offset, fmt, value), words, 3, plant_inputs)


def test_an_instance_or_a_state_of_another_fmu_is_refused(native_fmus, tmp_path):
    """Copied unchecked, a smaller block of another FMU was read past its end (a heap over-read)."""
    with logged_instance(native_fmus / "Reference.fmu", tmp_path, name="other") as reference, \
            logged_instance(native_fmus / "Plant5R.fmu", tmp_path) as plant:
        other = reference.slave.component  # the Reference's instance given to the plant's library
        assert plant.status("fmi2DoStep", other, 0.0, TS, 1) == ERROR
        assert plant.status("fmi2SetReal", other, (ctypes.c_uint * 1)(0), 1, (ctypes.c_double * 1)(1.0)) == ERROR
        plant.slave.fmi2FreeInstance(other)  # left alone: not the plant's
        assert reference.status("doStep", 0.0, TS) == OK and plant.status("doStep", 0.0, TS) == OK
        foreign = reference.slave.getFMUstate()
        assert plant.status("setFMUstate", foreign) == ERROR
        assert plant.logged("fmi2SetFMUstate: not a live FMU state of this FMU (freed, or another FMU's)")
        assert plant.status("serializeFMUstate", foreign) == ERROR
        assert plant.status("freeFMUstate", foreign) == ERROR  # not freed by the plant: still the Reference's
        reference.slave.freeFMUstate(foreign)


def test_get_real_before_the_initialisation_and_a_type_of_neither_kind_are_refused(native_fmus, tmp_path):
    with logged_instance(native_fmus / "Plant5R.fmu", tmp_path, initialise=False) as inst:
        assert inst.status("getReal", [inst.vr["x"]]) == ERROR
        assert inst.logged("fmi2GetReal is not allowed in state instantiated (the FMI 2.0 calling sequence)")
        assert inst.slave.fmi2Instantiate(b"seven", 7, inst.slave.guid.encode(), b"", inst.slave.callbacks, 0, 0) \
            is None
        assert inst.logged("Plant5R: fmuType 7 is neither fmi2ModelExchange (0) nor fmi2CoSimulation (1)")


FREE_TWICE = """
import sys
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
fmu = sys.argv[1]
md = read_model_description(fmu)
s = FMU2Slave(guid=md.guid, unzipDirectory=extract(fmu, sys.argv[2]), modelIdentifier=md.coSimulation.modelIdentifier,
              instanceName="twice")
s.instantiate()
freed = s.component
s.fmi2FreeInstance(freed)
s.fmi2FreeInstance(freed)  # used to free the instance's memory a second time
s.instantiate()
s.setupExperiment(startTime=0.0)
s.enterInitializationMode()
s.exitInitializationMode()
s.doStep(0.0, 0.01)
print("stepped")
"""


def test_freeing_an_instance_twice_is_harmless(native_fmus, tmp_path):
    """The second fmi2FreeInstance sees no live tag and leaves the memory alone (in a process of its own)."""
    proc = subprocess.run([sys.executable, "-c", FREE_TWICE, str(native_fmus / "Plant5R.fmu"), str(tmp_path / "x")],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0 and "stepped" in proc.stdout, proc.stderr[-2000:]


def hessian_offset(data: bytes) -> tuple[int, int]:
    """The first design's H (its byte offset and nz): after the magic, the 7 header values and 3 sizes."""
    nz = int(struct.unpack_from("<d", data, 32 + 2 * 8)[0])
    return 32 + 10 * 8, nz


@pytest.mark.parametrize("change, words", [
    ("nan", "design 0: H[1][2] = nan is not finite"),
    ("zero", "design 0: the Hessian's diagonal H[0][0] = 0 is not positive (H must be positive definite)"),
])
def test_a_qp_resource_with_a_bad_hessian_fails_the_initialisation(native_fmus, tmp_path, change, words):
    """It initialised, and every step returned fmi2OK on the LQR fallback."""
    data = bytearray(qp_data_of(native_fmus, "RmpcT"))
    start, nz = hessian_offset(data)
    if change == "nan":
        struct.pack_into("<d", data, start + 8 * (nz + 2), math.nan)
    else:
        data[start:start + 8 * nz * nz] = bytes(8 * nz * nz)
    folder = with_qp_data(native_fmus, tmp_path / "fmus", "RmpcT", bytes(data))
    with pytest.raises(FMUError) as info:
        with fmu_instance(folder, "RmpcT", tmp_path):
            pass
    assert info.value.status == ERROR and words in str(info.value), str(info.value)


@pytest.fixture(scope="module")
def all_sanitizers_host(tmp_path_factory) -> Path:
    return compile_host(tmp_path_factory.mktemp("hardening_host") / "fmi2_host", ALL_SANITIZERS)


@pytest.fixture(scope="module")
def sanitized_fmu(native_fmus, tmp_path_factory):
    """``sanitized_fmu(model)``: the native FMU rebuilt from its ``sources/`` under every sanitizer."""
    return rebuilt_under(native_fmus, tmp_path_factory, ALL_SANITIZERS)


@pytest.mark.parametrize("model, parameters, words", [
    ("Ctc", {"actuation_delay": 1e308}, "actuation_delay = 1e+308 s is beyond the FMUs' time bound of 1e+09 s"),
    ("Ctc", {"measurement_delay": 1e9}, "the loop delay 1e+12 ms (measurement_delay + actuation_delay) has no design"),
    ("TcpEstimator", {"sample_period": 1e-300}, "sample_period = 1e-300 s is out of range"),
    ("Plant5R", {"substeps": 2**31 - 1}, "substeps = 2147483647 is more than 1000"),
])
def test_times_and_counts_beyond_their_bounds_are_refused_under_sanitizers(sanitized_fmu, all_sanitizers_host,
                                                                           model, parameters, words):
    """A delay of 1e308 s converted ceil(delay / Ts) to an int (UBSan: float-cast-overflow, controller.c)."""
    fmu = sanitized_fmu(model)
    first_input = next(n for n, c in fmu.causality.items() if c == "input")
    proc = run_host(fmu.command(all_sanitizers_host, parameters, [first_input], [first_input]), np.zeros((2, 1)),
                    SANITIZER_ENV)
    assert_clean(proc, status=2)
    assert "InitializationMode returned status 3" in proc.stderr and words in proc.stderr, proc.stderr[-3000:]


def test_a_failed_qp_setup_leaks_nothing_under_sanitizers(native_fmus, sanitized_fmu, all_sanitizers_host,
                                                          tmp_path):
    """An indefinite H (its diagonal positive) passes the resource's checks; DAQP's setup fails at the first step.

    DAQP drops settings it did not allocate without freeing them: 136 bytes lost per failed setup.
    """
    shutil.copytree(sanitized_fmu("RmpcT").folder, tmp_path / "rmpct")   # the shared build stays as built
    mpc = Unpacked(native_fmus / "RmpcT.fmu", tmp_path / "rmpct", extract=False)
    resource = mpc.folder / "resources" / "tube_mpc_qp.bin"
    data = bytearray(resource.read_bytes())
    start, nz = hessian_offset(data)
    h00, h11 = struct.unpack_from("<d", data, start)[0], struct.unpack_from("<d", data, start + 8 * (nz + 1))[0]
    for at in (start + 8, start + 8 * nz):  # H[0][1] = H[1][0]: far beyond sqrt(H00 H11)
        struct.pack_into("<d", data, at, 10.0 * math.sqrt(h00 * h11))
    resource.write_bytes(bytes(data))
    names = list(controller_inputs(0))
    rows = np.array([[controller_inputs(k)[n] for n in names] for k in range(3)])
    proc = run_host(mpc.command(all_sanitizers_host, {}, names, ["tau1"]), rows, SANITIZER_ENV)
    assert_clean(proc, status=2)
    assert "fmi2DoStep returned status 2 at step 0" in proc.stderr and "DAQP could not set the QP up" in proc.stderr


UBSAN_STEP = """
import sys
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave
folder = sys.argv[1]
md = read_model_description(folder)
s = FMU2Slave(guid=md.guid, unzipDirectory=folder, modelIdentifier=md.coSimulation.modelIdentifier, instanceName="t")
s.instantiate()
s.setupExperiment(startTime=0.0)
s.enterInitializationMode()
s.exitInitializationMode()
try:
    s.doStep(1e20, 0.01)
except FMICallException as exc:
    print("status", exc.status)
s.fmi2FreeInstance(s.component)
"""


def test_a_step_at_1e20_s_is_refused_under_the_undefined_behaviour_sanitizer(native_fmus, tmp_path):
    """The sample clock converted (t - offset) / period to a long long (UBSan: float-cast-overflow, sampling.c)."""
    estimator = Unpacked(native_fmus / "TcpEstimator.fmu", tmp_path / "ubsan")
    estimator.rebuild_from_sources(("-fsanitize=undefined,float-cast-overflow", "-fno-sanitize-recover=all"))
    proc = subprocess.run([sys.executable, "-c", UBSAN_STEP, str(estimator.folder)], capture_output=True, text=True,
                          timeout=120, env={"UBSAN_OPTIONS": "print_stacktrace=1", "PATH": "/usr/bin:/bin"})
    assert proc.returncode == 0 and "status 3" in proc.stdout, proc.stderr[-3000:]
    assert "runtime error" not in proc.stderr, proc.stderr[-3000:]

