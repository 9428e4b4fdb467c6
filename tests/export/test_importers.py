"""What another FMI importer meets: each FMU alone on its defaults, a failed step that ends the run,
the exported system under a master without an initial exchange.

- Every input's start value is the value the shipped system gives it at ``t = 0`` (after our
  master's initial exchange), so each FMU alone with nothing set runs its DefaultExperiment
  to the end: in FMPy's ``simulate_fmu`` (both kinds) and in ``importer_host.c``, a C host
  that follows the life cycle FMPy and fmusim follow (retrying a Discarded step unless the
  FMU says it terminated).
- A controller given a pose out of reach fails its step with one log line and reports
  ``fmi2Terminated``, so the importer stops at once instead of retrying for ever.
- FMPy's ``fmpy.ssp`` starts every connected input at 0 and exchanges only after stepping:
  the Jacobi-ready archives still run without a sensor fault or an infeasible QP (every
  block samples only values that crossed an exchange), with the true MSE of our own master.
"""

from __future__ import annotations

import math
import subprocess
import tempfile
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu

from analysis.metrics import tracking_error
from fmus.builder import native_dir
from fmus.builder.native_fmu import compiler, fmi_headers_dir
from orchestrator.master import CoSimulation, simulate
from orchestrator.results import SimulationResult
from orchestrator.scenario import expand_connections
from orchestrator.ssp import read_ssp
from orchestrator.ssp.connections import connection_table
from robot_cosim.system import default_scenario, read_scenario
from tests.native.test_c_host import Unpacked, run_host

MODELS = ("Plant5R", "Reference", "TcpEstimator", "RmpcT", "RmpcTDC", "Rmpc", "Ctc")
CONTROLLERS = ("RmpcT", "RmpcTDC", "Rmpc", "Ctc")
HOST_SOURCE = Path(__file__).resolve().parents[1] / "native" / "importer_host.c"
#: How far the fmpy.ssp run's true MSE may be from our master's on the same archive.
MSE_TOLERANCE = 0.05
#: Seconds of the Jacobi-ready systems run in fmpy.ssp (the start is what differs).
SSP_STOP_TIME = 2.0


def _start_values(fmu: Path) -> dict[str, float]:
    return {v.name: float(v.start) for v in read_model_description(str(fmu)).modelVariables
            if v.causality == "input"}


@pytest.mark.parametrize("kind", ["python", "native"])
def test_every_input_starts_at_the_value_the_shipped_system_gives_it(project_fmus, kind):
    scenario = read_scenario(default_scenario(), project_fmus, fmu_kind=kind)
    checked = 0
    for variant in scenario.variants:
        sc = scenario.with_variant(variant)
        with CoSimulation(sc) as sim:
            sim.initialise()
            for src, out, dst, inp in expand_connections(sc, sim.model_descriptions):
                start = _start_values(sc.components[dst].fmu)[inp]
                assert start == pytest.approx(sim.value(f"{src}.{out}"), rel=1e-12, abs=1e-15), (
                    f"{variant}: {dst}.{inp} starts at {start}, the system gives it {sim.value(f'{src}.{out}')}")
                checked += 1
    assert checked >= 4 * 33


@pytest.mark.parametrize("model", MODELS)
def test_each_fmu_alone_runs_its_default_experiment_in_fmpy(fmus_of_each_kind, model):
    fmu = fmus_of_each_kind / f"{model}.fmu"
    experiment = read_model_description(str(fmu)).defaultExperiment
    assert (experiment.startTime, experiment.stopTime, experiment.stepSize) == ("0.0", "5.0", "0.01")
    result = simulate_fmu(str(fmu), timeout=120)  # nothing set: start values and the DefaultExperiment
    assert result["time"][-1] == pytest.approx(5.0)
    for name in result.dtype.names:
        assert np.all(np.isfinite(result[name])), f"{model}.{name} is not finite"


@pytest.mark.parametrize("model", CONTROLLERS)
def test_a_controller_given_an_unreachable_pose_stops_fmpy_at_once(fmus_of_each_kind, model):
    messages = []
    result = simulate_fmu(str(fmus_of_each_kind / f"{model}.fmu"), start_values={"x_hat": 5.0}, timeout=60,
                          debug_logging=True,  # pythonfmu forwards its log only with debug logging on
                          logger=lambda _c, _i, status, _cat, message: messages.append((status, message.decode())))
    assert result["time"][-1] == 0.0 and len(result) <= 2
    errors = [text for status, text in messages if status >= 3]
    assert len(errors) == 1 and "out of reach" in errors[0], messages


@pytest.fixture(scope="module")
def importer_host(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("importer_host") / "importer_host"
    subprocess.run([compiler(), "-std=c11", "-O2", "-Wall", "-Wextra", "-Werror", "-I", str(fmi_headers_dir()),
                    str(HOST_SOURCE), "-o", str(out), "-ldl"], check=True)
    return out


def _run_host(host: Path, fmu: Path, folder: Path, reals: dict[str, float] | None = None
              ) -> tuple[subprocess.CompletedProcess, dict[str, str]]:
    unpacked = Unpacked(fmu, folder)
    experiment = read_model_description(str(fmu)).defaultExperiment
    args = [str(host), str(unpacked.binary), unpacked.guid, unpacked.resources, experiment.startTime,
            experiment.stopTime, experiment.stepSize]
    for name, value in (reals or {}).items():
        args += ["--real", f"{unpacked.vr[name]}={value!r}"]
    proc = run_host(args, None)
    fields = dict(item.split("=", 1) for item in proc.stdout.split())
    return proc, fields


@pytest.mark.parametrize("model", MODELS)
def test_each_native_fmu_alone_runs_its_default_experiment_in_a_c_importer(project_fmus, importer_host, tmp_path,
                                                                           model):
    proc, fields = _run_host(importer_host, native_dir(project_fmus) / f"{model}.fmu", tmp_path)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert fields["reason"] == "stop_time" and fields["steps"] == "500" and fields["logs"] == "0", proc.stdout
    assert float(fields["end"]) == pytest.approx(5.0)


@pytest.mark.parametrize("model", CONTROLLERS)
def test_a_failed_step_ends_the_c_importers_run_with_one_log_line(project_fmus, importer_host, tmp_path, model):
    proc, fields = _run_host(importer_host, native_dir(project_fmus) / f"{model}.fmu", tmp_path, {"x_hat": 5.0})
    assert proc.returncode == 4, proc.stdout + proc.stderr  # terminated, not retried
    assert fields["reason"] == "terminated" and fields["end"] == "0" and fields["logs"] == "1", proc.stdout
    assert "out of reach" in proc.stderr


def _fmpy_ssp_run(archive: Path, stop_time: float) -> SimulationResult:
    """``fmpy.ssp.simulate_ssp`` of an archive with its own ``.ssv`` values, rows at their times.

    fmpy.ssp applies no parameter binding itself: each component's ``.ssv`` is passed as
    one parameter set, its names prefixed with the component's. Its rows are recorded
    after each step under the step's start time: they are shifted to the end of the step.
    """
    from fmpy.ssp.simulation import simulate_ssp
    from fmpy.ssp.ssd import ParameterSet, read_ssd, read_ssv

    combined = ParameterSet(name="system")
    with zipfile.ZipFile(archive) as zf, tempfile.TemporaryDirectory() as tmp:
        for component in read_ssd(str(archive)).system.elements:
            for binding in component.parameterBindings:
                ssv = Path(tmp) / f"{component.name}.ssv"
                ssv.write_bytes(zf.read(binding.source))
                for parameter in read_ssv(str(ssv)).parameters:
                    parameter.name = f"{component.name}.{parameter.name}"
                    combined.parameters.append(parameter)
    step = float(read_ssp(archive, tempfile.mkdtemp()).step_size)
    rows = simulate_ssp(str(archive), stop_time=stop_time, step_size=step, parameter_set=combined)
    names = [n for n in rows.dtype.names if n != "time"]
    return SimulationResult(time=rows["time"] + step, names=names,
                            values=np.column_stack([rows[n] for n in names]).astype(float))


def _true_mse(result: SimulationResult, until: float) -> float:
    error = tracking_error(result)[result.time <= until + 1e-9]
    return float(np.nanmean(np.sum(error ** 2, axis=1)))


@pytest.mark.parametrize("variant", ["rmpct", "rmpc", "ctc", "rmpct-dc"])
def test_the_jacobi_ready_archive_runs_in_fmpy_ssp_without_an_initial_exchange(exported, tmp_path, variant):
    archive = exported / f"{variant}.ssp"
    theirs = _fmpy_ssp_run(archive, SSP_STOP_TIME)
    assert theirs.column("estimator.fault_time").max() == -1.0, "a false sensor fault"
    assert theirs.column("controller.stopping").max() == 0
    if "controller.infeasible_steps" in theirs:
        assert theirs.column("controller.infeasible_steps")[-1] == 0
    ours = simulate(read_ssp(archive, tmp_path / "ours", stop_time=SSP_STOP_TIME))
    mse_theirs, mse_ours = _true_mse(theirs, SSP_STOP_TIME), _true_mse(ours, SSP_STOP_TIME)
    assert math.isfinite(mse_theirs) and abs(mse_theirs / mse_ours - 1.0) <= MSE_TOLERANCE, (mse_theirs, mse_ours)


def test_the_tool_guide_shows_the_exported_systems_connections(exported, tmp_path):
    text = (Path(__file__).resolve().parents[2] / "docs" / "other-tools.md").read_text()
    shown = text.split("<!-- connection table: begin")[1].split("-->\n", 1)[1].split("<!-- connection table: end")[0]
    assert shown == connection_table(read_ssp(exported / "rmpct.ssp", tmp_path)), (
        "docs/other-tools.md's connection table differs from the exported SSD's: paste connections.md of "
        "python -m orchestrator export")
