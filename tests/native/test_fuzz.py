"""A fuzz test of the seven native FMUs: seeded random FMI 2.0 call sequences with odd values.

``fuzz_host.c`` (beside this file) loads an FMU's binary and makes random call sequences with its own copy of
the FMI 2.0 calling-sequence tables (written from the standard, not from the glue): a call accepted against
them, a variable set where the standard does not allow it, a non-finite output read with fmi2OK, fmi2Fatal and
an instance for a wrong GUID or fmuType are findings; a sequence over its time budget is a hang. Odd values
include non-finite and extreme reals and integers, unknown and wrongly typed value references, odd step sizes
and times, wrong GUIDs, fmuTypes and resource URIs, and FMU states serialised and restored with fields
overwritten (crafted states).

The quick loop runs a bounded number of sequences on the binaries as built; under ``slow`` each FMU is rebuilt
from its own ``sources/`` under AddressSanitizer and UndefinedBehaviorSanitizer (float-cast-overflow included)
and runs 1,500 sequences (10,500 in all), which must leave no sanitizer report either. A finding prints the
sequence's number: ``fuzz_host … SEED N 1 LENGTH --trace`` replays it alone.
"""

from __future__ import annotations

import math
import subprocess
from pathlib import Path

import pytest
from fmpy import read_model_description

from fmus.builder.native_fmu import NATIVE_MODELS, compiler, fmi_headers_dir
from tests.fmus.test_slave_hardening import DISCARD, ERROR, OK, TS, logged_instance
from tests.native.test_c_host import ALL_SANITIZERS, SANITIZER_ENV, Unpacked, rebuilt_under

FUZZ_SOURCE = Path(__file__).with_name("fuzz_host.c")
SEED = 28
LENGTH = 100
#: Sequences per FMU: the quick loop's and the sanitizer run's (7 FMUs: 10,500 in all).
QUICK_SEQUENCES, SLOW_SEQUENCES = 200, 1500
CAUSALITY = {"parameter": "p", "input": "i", "output": "o", "local": "l", "calculatedParameter": "c",
             "independent": "x"}
VARIABILITY = {"fixed": "f", "tunable": "t", "discrete": "d", "continuous": "c", "constant": "k"}
INITIAL = {"exact": "e", "approx": "a", "calculated": "c", None: "c"}


def compile_fuzzer(out: Path, flags: tuple[str, ...] = ()) -> Path:
    """``fuzz_host.c`` compiled into ``out`` (warnings as errors)."""
    subprocess.run([compiler(), "-std=c11", "-O2", "-Wall", "-Wextra", "-Werror", *flags, "-I",
                    str(fmi_headers_dir()), str(FUZZ_SOURCE), "-o", str(out), "-ldl", "-lm"], check=True)
    return out


def write_spec(fmu: Path, out: Path) -> Path:
    """The fuzzer's description of ``fmu``: whether it has Model Exchange, then each variable's attributes."""
    md = read_model_description(str(fmu))
    lines = [f"me {int(md.modelExchange is not None)}"]
    for v in md.modelVariables:
        kind = {"Real": "r", "Integer": "i", "Boolean": "b", "String": "s"}[v.type]
        start = float(v.start) if v.start not in (None, "") and v.type in ("Real", "Integer") else 0.0
        lines.append(f"{v.valueReference} {kind} {CAUSALITY[v.causality]} {VARIABILITY[v.variability]} "
                     f"{INITIAL[v.initial]} {start!r}")
    out.write_text("\n".join(lines) + "\n")
    return out


def fuzz(fuzzer: Path, fmu: Unpacked, spec: Path, count: int, first: int = 0) -> subprocess.CompletedProcess:
    """Run ``count`` sequences on ``fmu``'s binary in a cleared environment (the sanitizers' settings only)."""
    args = [str(fuzzer), str(fmu.binary), fmu.guid, fmu.resources, str(spec), str(SEED), str(first), str(count),
            str(LENGTH)]
    return subprocess.run(args, capture_output=True, text=True, env=dict(SANITIZER_ENV), timeout=1800)


def summary(proc: subprocess.CompletedProcess) -> dict[str, int]:
    """The counts on the fuzzer's last line (sequences, calls, statuses, findings)."""
    words = proc.stdout.strip().splitlines()[-1].split()
    return {words[k]: int(words[k + 1]) for k in range(len(words) - 1) if words[k + 1].lstrip("-").isdigit()}


def assert_no_findings(model: str, proc: subprocess.CompletedProcess, count: int) -> dict[str, int]:
    report = "\n".join(proc.stdout.splitlines()[:20]) + "\n" + proc.stderr[-3000:]
    assert "Sanitizer" not in proc.stderr and "runtime error" not in proc.stderr, f"{model}:\n{report}"
    assert proc.returncode == 0, f"{model} (exit {proc.returncode}):\n{report}"
    counts = summary(proc)
    assert counts["sequences"] == count and counts["findings"] == 0, f"{model}:\n{report}"
    return counts


@pytest.fixture(scope="module")
def fuzzer(tmp_path_factory) -> Path:
    return compile_fuzzer(tmp_path_factory.mktemp("fuzz") / "fuzz_host")


@pytest.fixture(scope="module")
def unpacked(native_fmus, tmp_path_factory):
    """``unpacked(model)``: the native FMU as built, extracted, with its fuzzer description."""
    found = {}

    def unpack(model: str) -> tuple[Unpacked, Path]:
        if model not in found:
            folder = tmp_path_factory.mktemp(f"fuzz_{model}")
            fmu = Unpacked(native_fmus / f"{model}.fmu", folder / "fmu")
            found[model] = fmu, write_spec(native_fmus / f"{model}.fmu", folder / "spec.txt")
        return found[model]
    return unpack


@pytest.mark.parametrize("model", NATIVE_MODELS)
def test_random_call_sequences_find_nothing(model, fuzzer, unpacked):
    fmu, spec = unpacked(model)
    counts = assert_no_findings(model, fuzz(fuzzer, fmu, spec, QUICK_SEQUENCES), QUICK_SEQUENCES)
    assert counts["ok"] > QUICK_SEQUENCES * 10   # the sequences get past the instantiation: they step


def test_the_fuzzer_finds_a_call_accepted_against_the_table(fuzzer, unpacked, tmp_path):
    """The fuzzer's check can fail: with the Reference's parameters described as outputs, the FMU's (right)
    acceptance of a parameter set before initialisation is, for the fuzzer, an output set: a finding."""
    fmu, spec = unpacked("Reference")
    lines = spec.read_text().splitlines()
    edited = [lines[0]] + [line.replace(" p f e ", " o f c ") for line in lines[1:]]
    (tmp_path / "spec.txt").write_text("\n".join(edited) + "\n")
    proc = fuzz(fuzzer, fmu, tmp_path / "spec.txt", 20)
    assert proc.returncode == 5 and "FINDING" in proc.stdout and "accepted in state instantiated" in proc.stdout


def test_the_fuzzer_finds_a_call_the_table_does_not_allow(unpacked, tmp_path):
    """The fuzzer's table check can fail: built with doStep allowed in no state, every accepted step is found."""
    fmu, spec = unpacked("Ctc")
    proc = fuzz(compile_fuzzer(tmp_path / "fuzz_host", ("-DFUZZ_DROP_DO_STEP",)), fmu, spec, 20)
    assert proc.returncode == 5 and "DoStep accepted in state step complete" in proc.stdout, proc.stdout[-2000:]


@pytest.fixture(scope="module")
def sanitized_fuzzer(tmp_path_factory) -> Path:
    return compile_fuzzer(tmp_path_factory.mktemp("fuzz_asan") / "fuzz_host", ALL_SANITIZERS)


@pytest.mark.slow
@pytest.mark.parametrize("model", NATIVE_MODELS)
def test_random_call_sequences_under_the_sanitizers(model, native_fmus, tmp_path_factory, sanitized_fuzzer):
    built = rebuilt_under(native_fmus, tmp_path_factory, ALL_SANITIZERS)(model)
    spec = write_spec(native_fmus / f"{model}.fmu", tmp_path_factory.mktemp(f"fuzz_spec_{model}") / "spec.txt")
    assert_no_findings(model, fuzz(sanitized_fuzzer, built, spec, SLOW_SEQUENCES), SLOW_SEQUENCES)


# The faults the fuzzer found, each as a regression test through fmpy.

def test_a_failed_step_leaves_the_outputs_of_the_last_completed_step(fmus_of_each_kind, tmp_path):
    """A step whose outputs came out infinite was Discarded, and the infinite outputs were then read with fmi2OK."""
    with logged_instance(fmus_of_each_kind / "Rmpc.fmu", tmp_path) as inst:
        outputs = [inst.vr[v.name] for v in inst.md.modelVariables if v.causality == "output" and v.type == "Real"]
        assert inst.status("doStep", 0.0, TS) == OK
        before = inst.slave.getReal(outputs)
        inst.slave.setReal([inst.vr["vx_hat"]], [1e300])
        assert inst.status("doStep", TS, TS) == DISCARD
        assert inst.logged("is not finite"), inst.lines
        after = inst.slave.getReal(outputs)
        assert all(math.isfinite(v) for v in after) and after == before


def plant_model_exchange(native_fmus: Path, tmp_path: Path):
    """The native Plant5R as a Model Exchange instance in continuous-time mode (fmpy's FMU2Model)."""
    from fmpy import extract
    from fmpy.fmi2 import FMU2Model

    fmu = native_fmus / "Plant5R.fmu"
    md = read_model_description(str(fmu))
    model = FMU2Model(guid=md.guid, unzipDirectory=extract(str(fmu), str(tmp_path / "me")),
                      modelIdentifier=md.modelExchange.modelIdentifier, instanceName="me")
    model.instantiate()
    model.setupExperiment(startTime=0.0)
    model.enterInitializationMode()
    model.exitInitializationMode()
    model.enterContinuousTimeMode()
    return model, {v.name: v.valueReference for v in md.modelVariables}


def call_status(call, *args) -> int:
    from fmpy.fmi1 import FMICallException

    try:
        call(*args)
    except FMICallException as exc:
        return exc.status
    return OK


def test_model_exchange_derivatives_that_are_not_finite_are_an_error(native_fmus, tmp_path):
    """A finite state far out of range gave NaN derivatives with fmi2OK."""
    import ctypes

    model, _ = plant_model_exchange(native_fmus, tmp_path)
    try:
        x = (ctypes.c_double * 4)()
        model.getContinuousStates(x, 4)
        x[2] = 1e300   # vx: the velocity terms overflow
        model.setContinuousStates(x, 4)
        dx = (ctypes.c_double * 4)()
        assert call_status(model.getDerivatives, dx, 4) == ERROR
    finally:
        model.freeInstance()


def test_an_error_stays_an_error_after_a_failed_output_update(native_fmus, tmp_path):
    """Outputs updated at a singular pose failed as a step failure, lifting the error state: SetTime then passed."""
    import ctypes

    model, vr = plant_model_exchange(native_fmus, tmp_path)
    try:
        x = (ctypes.c_double * 4)(0.0, 0.0, 0.0, 0.0)   # the TCP on base joint 1's line: no inverse kinematics
        model.setContinuousStates(x, 4)
        assert call_status(model.getReal, [vr["q1"]]) == ERROR
        assert call_status(model.setTime, 0.001) == ERROR   # the error state: SetTime is not allowed
    finally:
        model.freeInstance()
