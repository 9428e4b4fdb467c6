"""The native FMUs in a C host with no Python and a cleared environment.

``fmi2_host.c`` (beside this file) is compiled with the machine's C compiler; it loads an
FMU's binary with dlopen, refuses to run if a Python interpreter is in its process, and
steps the FMU on inputs read from stdin. Its outputs equal those of the pythonfmu FMU on
the same inputs. The FMU's own ``sources/`` compile elsewhere too: built from them under
AddressSanitizer and UndefinedBehaviorSanitizer, the FMU runs the paper's torques, a NaN
input and bad parameters without a report.
"""

from __future__ import annotations

import math
import os
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description

from fmus.builder.native_fmu import CFLAGS, compiler, fmi_headers_dir, platform_folder
from tests.native.test_differential import outputs_of, paper_parameters, replay

HOST_SOURCE = Path(__file__).with_name("fmi2_host.c")
SANITIZERS = ("-fsanitize=address,undefined", "-fno-sanitize-recover=all", "-fno-omit-frame-pointer", "-g")
#: Only the sanitizers' own settings: no PATH, no PYTHONHOME, no LD_PRELOAD.
SANITIZER_ENV = {"ASAN_OPTIONS": "detect_leaks=1:abort_on_error=0", "UBSAN_OPTIONS": "print_stacktrace=1"}


def compile_host(out: Path, flags: tuple[str, ...] = ()) -> Path:
    subprocess.run([compiler(), "-std=c11", "-O2", "-Wall", "-Wextra", "-Werror", *flags, "-I",
                    str(fmi_headers_dir()), str(HOST_SOURCE), "-o", str(out), "-ldl"], check=True)
    return out


@pytest.fixture(scope="module")
def host(tmp_path_factory) -> Path:
    return compile_host(tmp_path_factory.mktemp("host") / "fmi2_host")


@pytest.fixture(scope="module")
def sanitized_host(tmp_path_factory) -> Path:
    return compile_host(tmp_path_factory.mktemp("asan_host") / "fmi2_host", SANITIZERS)


class Unpacked:
    """An FMU extracted into a folder: its binary, GUID, resources URI and value references."""

    def __init__(self, fmu: Path, folder: Path):
        with zipfile.ZipFile(fmu) as archive:
            archive.extractall(folder)
        md = read_model_description(str(fmu))
        self.folder, self.guid = folder, md.guid
        self.binary = folder / "binaries" / platform_folder() / f"{md.coSimulation.modelIdentifier}.so"
        self.resources = (folder / "resources").as_uri()
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.types = {v.name: v.type for v in md.modelVariables}

    def rebuild_from_sources(self, flags: tuple[str, ...]) -> None:
        """Compile ``sources/`` into the binary again, with ``flags`` added."""
        sources = sorted(str(p) for p in (self.folder / "sources").glob("*.c"))
        subprocess.run([compiler(), *CFLAGS, *flags, "-I", str(self.folder / "sources"), "-o", str(self.binary),
                        *sources, "-lm"], check=True)

    def command(self, host: Path, parameters: dict, inputs: list[str], outputs: list[str], steps: int = 0):
        args = [str(host), str(self.binary), self.guid, self.resources, "0.01"]
        for name, value in parameters.items():
            kind = "--integer" if self.types[name] == "Integer" else "--real"
            args += [kind, f"{self.vr[name]}={value!r}"]
        if inputs:
            args += ["--inputs", ",".join(str(self.vr[n]) for n in inputs)]
        else:
            args += ["--steps", str(steps)]
        return args + ["--outputs", ",".join(str(self.vr[n]) for n in outputs)]


def run_host(args: list[str], rows: np.ndarray | None, env: dict | None = None) -> subprocess.CompletedProcess:
    """Run the host in a cleared environment (``env``: the only variables it gets)."""
    text = "" if rows is None else "".join(" ".join(repr(float(v)) for v in row) + "\n" for row in rows)
    return subprocess.run(args, input=text, capture_output=True, text=True, env=dict(env or {}), timeout=120)


def parse(stdout: str) -> np.ndarray:
    return np.array([[float(v) for v in line.split()] for line in stdout.splitlines()])


def paper_torques(closed_loop) -> np.ndarray:
    return np.column_stack([closed_loop.column("controller.tau1"), closed_loop.column("controller.tau2")])


def test_plant_in_a_host_without_python_equals_the_pythonfmu_plant(project_fmus, native_fmus, closed_loop, host,
                                                                   tmp_path):
    torques = paper_torques(closed_loop)
    parameters = paper_parameters(project_fmus, "plant")
    plant = Unpacked(native_fmus / "Plant5R.fmu", tmp_path / "plant")
    names = outputs_of(native_fmus / "Plant5R.fmu")
    proc = run_host(plant.command(host, parameters, ["tau1", "tau2"], names), torques)
    assert proc.returncode == 0, proc.stderr
    native = parse(proc.stdout)
    python = replay(project_fmus, "Plant5R", tmp_path, parameters,
                    {"tau1": torques[:, 0], "tau2": torques[:, 1]}, "python")[:, :-1]  # no failed step
    assert native.shape == python.shape == (len(torques) + 1, len(names))
    error = np.max(np.abs(native - python), axis=0) / np.max(np.abs(python), axis=0)
    assert np.all(error <= 1e-12), dict(zip(names, error))


def test_reference_in_a_host_without_python_equals_the_pythonfmu_reference(project_fmus, native_fmus, host,
                                                                           tmp_path):
    parameters = paper_parameters(project_fmus, "reference")
    reference = Unpacked(native_fmus / "Reference.fmu", tmp_path / "reference")
    names = outputs_of(native_fmus / "Reference.fmu")
    proc = run_host(reference.command(host, parameters, [], names, steps=600), None)
    assert proc.returncode == 0, proc.stderr
    python = replay(project_fmus, "Reference", tmp_path, parameters, {}, "python")[:, :-1]
    np.testing.assert_array_equal(parse(proc.stdout), python)


def test_estimator_in_a_host_without_python_equals_the_pythonfmu_estimator(project_fmus, native_fmus, closed_loop,
                                                                           host, tmp_path):
    parameters = {**paper_parameters(project_fmus, "estimator"), "fault_stuck_after": 2.37, "fault_joint": 2}
    estimator = Unpacked(native_fmus / "TcpEstimator.fmu", tmp_path / "estimator")
    names = [n for n in outputs_of(native_fmus / "TcpEstimator.fmu") if estimator.types[n] == "Real"]
    joints = np.column_stack([closed_loop.column(f"plant.{n}") for n in ("q1", "q2", "dq1", "dq2")])
    proc = run_host(estimator.command(host, parameters, ["q1", "q2", "dq1", "dq2"], names), joints)
    assert proc.returncode == 0, proc.stderr
    python = replay(project_fmus, "TcpEstimator", tmp_path, parameters,
                    dict(zip(("q1", "q2", "dq1", "dq2"), joints.T)), "python")[:, :len(names)]
    native = parse(proc.stdout)
    assert python[-1, names.index("fault_time")] > 2.37  # the stuck encoder was detected
    error = np.max(np.abs(native - python), axis=0) / np.maximum(np.max(np.abs(python), axis=0), 1e-300)
    assert np.all(error <= 1e-14), dict(zip(names, error))


def test_the_host_refuses_a_pythonfmu_fmu(project_fmus, host, tmp_path):
    """The check that makes the tests above mean something: a pythonfmu FMU needs Python."""
    reference = Unpacked(project_fmus / "Reference.fmu", tmp_path / "python_reference")
    proc = run_host(reference.command(host, {}, [], ["x_ref_0"], steps=1), None)
    assert proc.returncode in (1, 3), proc.stderr
    assert "Python" in proc.stderr or "libpython" in proc.stderr or "_Py" in proc.stderr, proc.stderr


@pytest.fixture(scope="module")
def sanitized_plant(native_fmus, tmp_path_factory) -> Unpacked:
    plant = Unpacked(native_fmus / "Plant5R.fmu", tmp_path_factory.mktemp("asan_plant"))
    plant.rebuild_from_sources(SANITIZERS)
    return plant


def test_sources_build_under_sanitizers_and_run_the_paper_torques_cleanly(sanitized_plant, sanitized_host,
                                                                          closed_loop):
    proc = run_host(sanitized_plant.command(sanitized_host, {}, ["tau1", "tau2"], ["x", "y"]),
                    paper_torques(closed_loop), SANITIZER_ENV)
    assert proc.returncode == 0 and "runtime error" not in proc.stderr, proc.stderr
    assert len(parse(proc.stdout)) == len(paper_torques(closed_loop)) + 1


@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_a_non_finite_input_is_discarded_with_a_log_line_under_sanitizers(sanitized_plant, sanitized_host, bad):
    rows = np.array([[1.0, 0.0], [1.0, 0.0], [0.5, bad], [1.0, 0.0]])
    proc = run_host(sanitized_plant.command(sanitized_host, {}, ["tau1", "tau2"], ["x", "y"]), rows, SANITIZER_ENV)
    assert proc.returncode == 2, proc.stderr
    assert "fmi2DoStep returned status 2 at step 2" in proc.stderr  # fmi2Discard, the host went on living
    assert f"input tau2 = {bad:g} is not finite" in proc.stderr
    assert "Sanitizer" not in proc.stderr and "runtime error" not in proc.stderr, proc.stderr
    assert np.all(np.isfinite(parse(proc.stdout)))


def test_bad_parameters_fail_initialisation_under_sanitizers(sanitized_plant, sanitized_host):
    proc = run_host(sanitized_plant.command(sanitized_host, {"L2": -0.2, "substeps": 2}, ["tau1", "tau2"], ["x"]),
                    np.zeros((2, 2)), SANITIZER_ENV)
    assert proc.returncode == 2 and "fmi2EnterInitializationMode returned status 3" in proc.stderr, proc.stderr
    assert "robot parameter L2 must be positive, got -0.2" in proc.stderr
    assert "Sanitizer" not in proc.stderr, proc.stderr


def test_without_a_compiler_the_native_build_says_so_in_one_line(tmp_path):
    import sys

    env = {**os.environ, "CC": "no-such-cc"}
    proc = subprocess.run([sys.executable, "-m", "fmus", "build", "--kind", "native", "--out", str(tmp_path / "b"),
                           "Reference"], capture_output=True, text=True, env=env, cwd=Path(__file__).parents[2])
    assert proc.returncode == 1
    (line,) = proc.stderr.strip().splitlines()
    assert "no 'no-such-cc' on PATH" in line and "--kind python" in line, line
    assert not (tmp_path / "b" / "native" / "Reference.fmu").exists()
