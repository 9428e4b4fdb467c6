"""The native FMUs in a C host with no Python and a cleared environment.

``fmi2_host.c`` (beside this file) is compiled with the machine's C compiler; it loads an
FMU's binary with dlopen, refuses to run if a Python interpreter is in its process, and
steps the FMU on inputs read from stdin. Its outputs equal those of the pythonfmu FMU on
the same inputs, bit for bit. The FMUs' own ``sources/`` compile elsewhere too: built from them under
AddressSanitizer and UndefinedBehaviorSanitizer, the plant, the estimator, Ctc and the three
MPCs (DAQP's C library included) run the paper run's inputs (a stuck encoder, a stop, failed
QPs), NaN and infinite inputs and bad parameters without a report. Without a C compiler the build says so in one line.
"""

from __future__ import annotations

import hashlib
import math
import os
import shutil
import subprocess
import tempfile
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description

from fmus.builder.native_fmu import CFLAGS, compiler, fmi_headers_dir, platform_folder
from fmus.runtime.reference import preview_names
from tests.native.test_differential import outputs_of, paper_parameters, replay

HOST_SOURCE = Path(__file__).with_name("fmi2_host.c")
SANITIZERS = ("-fsanitize=address,undefined", "-fno-sanitize-recover=all", "-fno-omit-frame-pointer", "-g")
#: Every sanitizer the native FMUs are rebuilt under: GCC's -fsanitize=undefined leaves float-cast-overflow out.
ALL_SANITIZERS = (*SANITIZERS, "-fsanitize=float-cast-overflow")
#: Only the sanitizers' own settings: no PATH, no PYTHONHOME, no LD_PRELOAD.
SANITIZER_ENV = {"ASAN_OPTIONS": "detect_leaks=1:abort_on_error=0", "UBSAN_OPTIONS": "print_stacktrace=1"}


def compile_host(out: Path, flags: tuple[str, ...] = (), cc: str | None = None,
                 libraries: tuple[str, ...] = ("-ldl",)) -> Path:
    """``fmi2_host.c`` compiled into ``out`` by ``cc`` (default: the native build's compiler)."""
    subprocess.run([cc or compiler(), "-std=c11", "-O2", "-Wall", "-Wextra", "-Werror", *flags, "-I",
                    str(fmi_headers_dir()), str(HOST_SOURCE), "-o", str(out), *libraries], check=True)
    return out


@pytest.fixture(scope="module")
def host(tmp_path_factory) -> Path:
    return compile_host(tmp_path_factory.mktemp("host") / "fmi2_host")


@pytest.fixture(scope="module")
def sanitized_host(tmp_path_factory) -> Path:
    return compile_host(tmp_path_factory.mktemp("asan_host") / "fmi2_host", SANITIZERS)


class Unpacked:
    """An FMU extracted into a folder: its binary, GUID, resources URI and value references."""

    def __init__(self, fmu: Path, folder: Path, extract: bool = True):
        if extract:   # else: extracted (and maybe rebuilt) before
            with zipfile.ZipFile(fmu) as archive:
                archive.extractall(folder)
        md = read_model_description(str(fmu))
        self.folder, self.guid = folder, md.guid
        self.binary = folder / "binaries" / platform_folder() / f"{md.coSimulation.modelIdentifier}.so"
        self.resources = (folder / "resources").as_uri()
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.types = {v.name: v.type for v in md.modelVariables}
        self.causality = {v.name: v.causality for v in md.modelVariables}

    def rebuild_from_sources(self, flags: tuple[str, ...]) -> None:
        """Compile ``sources/`` into the binary again, with ``flags`` added."""
        sources = sorted(str(p) for p in (self.folder / "sources").rglob("*.c"))  # with DAQP's in sources/daqp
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
    """Run the host in a cleared environment (``env``: the only variables it gets).

    Its output is read from files, not pipes: a process the host starts that outlives it (Wine's
    wineserver) would hold a pipe open for seconds.
    """
    text = "" if rows is None else "".join(" ".join(repr(float(v)) for v in row) + "\n" for row in rows)
    with tempfile.TemporaryFile("w+") as out, tempfile.TemporaryFile("w+") as err:
        proc = subprocess.run(args, input=text, stdout=out, stderr=err, text=True, env=dict(env or {}), timeout=120)
        out.seek(0)
        err.seek(0)
        return subprocess.CompletedProcess(args, proc.returncode, out.read(), err.read())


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
    np.testing.assert_array_equal(native, python)  # %.17g round-trips a double exactly


def test_reference_in_a_host_without_python_equals_the_pythonfmu_reference(project_fmus, native_fmus, host,
                                                                           tmp_path):
    parameters = paper_parameters(project_fmus, "reference")
    reference = Unpacked(native_fmus / "Reference.fmu", tmp_path / "reference")
    names = [n for n in outputs_of(native_fmus / "Reference.fmu") if reference.types[n] == "Real"]
    proc = run_host(reference.command(host, parameters, [], names, steps=600), None)
    assert proc.returncode == 0, proc.stderr
    python = replay(project_fmus, "Reference", tmp_path, parameters, {}, "python")[:, :len(names)]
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
    assert python[-1, names.index("fault_time")] > 2.37  # the stuck encoder was detected
    np.testing.assert_array_equal(parse(proc.stdout), python)


def test_a_pythonfmu_fmu_does_not_load_without_python(project_fmus, host, tmp_path):
    """What the runs above stand against: a pythonfmu FMU needs the interpreter's symbols."""
    reference = Unpacked(project_fmus / "Reference.fmu", tmp_path / "python_reference")
    proc = run_host(reference.command(host, {}, [], ["x_ref_0"], steps=1), None)
    assert proc.returncode == 1 and "undefined symbol: _Py" in proc.stderr, proc.stderr


def test_the_host_sees_an_interpreter_when_one_is_loaded(native_fmus, host, tmp_path):
    """The host's check is real: with libpython preloaded it refuses to run (exit 3)."""
    import sysconfig

    libpython = Path(sysconfig.get_config_var("LIBDIR") or "") / (sysconfig.get_config_var("LDLIBRARY") or "")
    if not (sysconfig.get_config_var("Py_ENABLE_SHARED") and libpython.is_file()):
        pytest.skip("this Python has no shared libpython to preload")
    reference = Unpacked(native_fmus / "Reference.fmu", tmp_path / "reference")
    proc = run_host(reference.command(host, {}, [], ["x_ref_0"], steps=1), None, {"LD_PRELOAD": str(libpython)})
    assert proc.returncode == 3 and "a Python interpreter is in the process" in proc.stderr, proc.stderr


def rebuilt_under(native_fmus: Path, tmp_path_factory, flags: tuple[str, ...]):
    """``build(model)``: the native FMU rebuilt from its own ``sources/`` with ``flags``.

    Once per FMU content and flags: kept in the test build cache (a folder per model, its FMU's
    sha256 and the flags), so the test modules, xdist's workers and later runs share a build
    (a fresh folder per session with ``RMPCT_TEST_FRESH=1``). Tests only read it.
    """
    from tests.conftest import TEST_BUILD, _fresh, cache_lock

    def build(model: str) -> Unpacked:
        fmu = native_fmus / f"{model}.fmu"
        key = hashlib.sha256(fmu.read_bytes() + repr(flags).encode()).hexdigest()[:16]
        if _fresh():
            folder = tmp_path_factory.getbasetemp() / "sanitized" / f"{model}-{key}"
        else:
            folder = TEST_BUILD / "sanitized" / f"{model}-{key}"
        with cache_lock(f"sanitized-{model}"):
            if not (folder / "built").is_file():
                shutil.rmtree(folder, ignore_errors=True)
                Unpacked(fmu, folder).rebuild_from_sources(flags)
                (folder / "built").write_text(" ".join(flags) + "\n")
        return Unpacked(fmu, folder, extract=False)
    return build


@pytest.fixture(scope="module")
def sanitized(native_fmus, tmp_path_factory):
    """``sanitized(model)``: the native FMU rebuilt from its own ``sources/`` under every sanitizer."""
    return rebuilt_under(native_fmus, tmp_path_factory, ALL_SANITIZERS)


def assert_clean(proc: subprocess.CompletedProcess, status: int = 0) -> None:
    assert proc.returncode == status, proc.stderr[-3000:]
    assert "Sanitizer" not in proc.stderr and "runtime error" not in proc.stderr, proc.stderr[-3000:]


def controller_rows(closed_loop, fault_from: float) -> tuple[list[str], np.ndarray]:
    """The controller's inputs of the paper run (from the estimator's and the reference's outputs), a fault reported
    from ``fault_from`` on."""
    names = ["x_hat", "y_hat", "vx_hat", "vy_hat", *preview_names(), "fault_time"]
    columns = [closed_loop.column(f"estimator.{n}" if n.endswith("_hat") or n == "fault_time" else f"reference.{n}")
               for n in names]
    rows = np.column_stack(columns)
    rows[closed_loop.time >= fault_from, -1] = fault_from
    return names, rows


def test_sources_build_under_sanitizers_and_run_the_paper_run_cleanly(sanitized, sanitized_host, closed_loop):
    plant, estimator, ctc = sanitized("Plant5R"), sanitized("TcpEstimator"), sanitized("Ctc")
    torques = paper_torques(closed_loop)
    proc = run_host(plant.command(sanitized_host, {}, ["tau1", "tau2"], ["x", "y"]), torques, SANITIZER_ENV)
    assert_clean(proc)
    assert len(parse(proc.stdout)) == len(torques) + 1
    joints = np.column_stack([closed_loop.column(f"plant.{n}") for n in ("q1", "q2", "dq1", "dq2")])
    stuck = {"fault_stuck_after": 2.37, "fault_joint": 2, "counts_per_revolution": 16384}
    proc = run_host(estimator.command(sanitized_host, stuck, ["q1", "q2", "dq1", "dq2"], ["x_hat", "fault_time"]),
                    joints, SANITIZER_ENV)
    assert_clean(proc)
    assert parse(proc.stdout)[-1, 1] > 2.37  # the monitor caught the stuck encoder
    names, rows = controller_rows(closed_loop, fault_from=3.0)
    proc = run_host(ctc.command(sanitized_host, {"actuation_delay": 0.002}, names, ["tau1", "tau2", "stop_time"]),
                    rows, SANITIZER_ENV)
    assert_clean(proc)
    assert parse(proc.stdout)[-1, 2] == pytest.approx(3.002)  # braking from the fault on, with the 2 ms delay


@pytest.mark.parametrize("model", ["RmpcT", "Rmpc", "RmpcTDC"])
def test_the_mpcs_built_from_their_sources_run_cleanly_under_sanitizers(sanitized, sanitized_host, closed_loop,
                                                                         model):
    """DAQP's C library from sources/daqp too: the paper run's inputs with both fallbacks, a stop and its hold."""
    mpc = sanitized(model)
    names, rows = controller_rows(closed_loop, fault_from=3.0)
    rows[[0, 150, 151], names.index("vx_hat")] += 20.0  # no plan yet (LQR), then the shifted plan twice
    outputs = ["tau1", "tau2", "qp_cost", "stop_time"]
    proc = run_host(mpc.command(sanitized_host, {"actuation_delay": 0.002}, names, outputs), rows, SANITIZER_ENV)
    assert_clean(proc)
    out = parse(proc.stdout)
    assert len(out) == len(rows) + 1 and np.all(np.isfinite(out))
    assert np.all(out[[1, 151, 152], 2] == 0.0) and out[2, 2] != 0.0  # qp_cost is 0 on a fallback step
    assert out[-1, 3] == pytest.approx(3.002)


@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_a_non_finite_input_is_discarded_with_a_log_line_under_sanitizers(sanitized, sanitized_host, bad):
    rows = np.array([[1.0, 0.0], [1.0, 0.0], [0.5, bad], [1.0, 0.0]])
    proc = run_host(sanitized("Plant5R").command(sanitized_host, {}, ["tau1", "tau2"], ["x", "y"]), rows,
                    SANITIZER_ENV)
    assert_clean(proc, status=2)
    assert "fmi2DoStep returned status 2 at step 2" in proc.stderr  # fmi2Discard, the host went on living
    assert f"input tau2 = {bad:g} is not finite" in proc.stderr
    assert np.all(np.isfinite(parse(proc.stdout)))


@pytest.mark.parametrize("model, parameters, words", [
    ("Plant5R", {"L2": -0.2, "substeps": 2}, "robot parameter L2 must be positive, got -0.2"),
    ("TcpEstimator", {"fault_joint": 3}, "fault_joint = 3 is not a joint of the 5R robot"),
    ("Ctc", {"actuation_delay": 0.004}, "the loop delay 4 ms (measurement_delay + actuation_delay) has no design"),
    ("RmpcT", {"sample_period": 0.02}, "sample_period = 0.02 s differs from the design's Ts = 0.01 s"),
])
def test_bad_parameters_fail_initialisation_under_sanitizers(sanitized, sanitized_host, model, parameters, words):
    fmu = sanitized(model)
    first_input = next(n for n, v in fmu.vr.items() if fmu.causality[n] == "input")
    proc = run_host(fmu.command(sanitized_host, parameters, [first_input], [first_input]), np.zeros((2, 1)),
                    SANITIZER_ENV)
    assert_clean(proc, status=2)
    assert "InitializationMode returned status 3" in proc.stderr and words in proc.stderr, proc.stderr


def test_without_a_compiler_the_native_build_says_so_in_one_line(tmp_path):
    import sys

    env = {**os.environ, "CC": "no-such-cc"}
    proc = subprocess.run([sys.executable, "-m", "fmus", "build", "--kind", "native", "--out", str(tmp_path / "b"),
                           "Reference"], capture_output=True, text=True, env=env, cwd=Path(__file__).parents[2])
    assert proc.returncode == 1
    (line,) = proc.stderr.strip().splitlines()
    assert "no 'no-such-cc' on PATH" in line and "--kind python" in line, line
    assert not (tmp_path / "b" / "native" / "Reference.fmu").exists()


def test_without_a_compiler_the_default_build_makes_the_pythonfmu_fmus_and_says_so(project_fmus, tmp_path):
    import shutil
    import sys

    # the session's design, up to date in the new folder (its stamp too): only the FMU is built
    (tmp_path / "b" / ".stamps").mkdir(parents=True)
    shutil.copy2(project_fmus / ".stamps" / "design.sha256", tmp_path / "b" / ".stamps" / "design.sha256")
    shutil.copy2(project_fmus / "design.json", tmp_path / "b" / "design.json")
    env = {**os.environ, "CC": "no-such-cc"}
    proc = subprocess.run([sys.executable, "-m", "fmus", "build", "--out", str(tmp_path / "b"), "Reference"],
                          capture_output=True, text=True, env=env, cwd=Path(__file__).parents[2])
    assert proc.returncode == 0, proc.stderr
    (line,) = [n for n in proc.stdout.splitlines() if "native FMUs not built" in n]
    assert "no 'no-such-cc' on PATH" in line
    assert (tmp_path / "b" / "Reference.fmu").is_file() and not (tmp_path / "b" / "native").exists()
    assert "design        up to date" in proc.stdout
