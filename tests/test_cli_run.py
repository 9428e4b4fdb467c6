"""``python -m orchestrator run`` end to end in a subprocess: the files it writes, and bad input."""

import io
import json
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from orchestrator.results import read_csv
from orchestrator.ssp import SSD_NAME, write_ssp
from robot_cosim.system import default_scenario, read_scenario

ROOT = Path(__file__).resolve().parents[1]


def run_cli(*args, cwd=ROOT, command="run", env=None):
    return subprocess.run([sys.executable, "-m", "orchestrator", command, *map(str, args)],
                          cwd=cwd, capture_output=True, text=True, timeout=600, env=env)


def assert_one_error_line(proc, *words):
    """Exit code 1 and one ``error:`` line on stderr holding every one of ``words``."""
    assert proc.returncode == 1, proc.stdout + proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:"), proc.stderr
    for word in words:
        assert word in lines[0], (word, lines[0])


def test_short_run_writes_signals_summaries_plots_and_report(project_fmus, tmp_path):
    out = tmp_path / "results"
    proc = run_cli("--stop-time", "0.3", "--controller", "rmpct,ctc", "--out", out,
                   "--fmu-dir", project_fmus, "--no-build")
    assert proc.returncode == 0, proc.stderr
    for controller in ("rmpct", "ctc"):
        result = read_csv(out / controller / "signals.csv")
        assert result.names[0] != "time" and len(result.time) == 30
        assert result.time[0] == 0.0 and abs(result.time[-1] - 0.29) < 1e-12
        for column in ("plant.x", "estimator.x_hat", "controller.tau1", "reference.x_ref_3"):
            assert column in result.names
        summary = json.loads((out / controller / "summary.json").read_text())
        for key in ("mse", "mse_estimated", "max_error", "violations", "infeasible_steps",
                    "solve_time_median_s", "settings"):
            assert key in summary, key
        assert summary["violations"]["state_outside_X"] == 0
        assert summary["violations"]["torque_over_limit"] == 0
    assert json.loads((out / "rmpct" / "summary.json").read_text())["infeasible_steps"] == 0
    header = (out / "rmpct" / "signals.csv").read_text().splitlines()[0]
    assert header.startswith("time,")
    for name in ("report.md", "paths.png", "sets.png", "errors.png", "torques.png", "speed.png", "design.json"):
        assert (out / name).is_file(), name
    assert "RMPC-T" in (out / "report.md").read_text()
    assert not [p for p in out.iterdir() if p.name.startswith(".partial")]
    assert "RMPC-T" in proc.stdout and "CTC" in proc.stdout


def test_a_run_into_the_folder_of_an_earlier_run_replaces_that_run_and_keeps_other_files(project_fmus, tmp_path):
    """A re-run of fewer controllers left the earlier run's other controllers beside it (and analysis mixed them)."""
    out = tmp_path / "results"
    common = ("--fmu-dir", project_fmus, "--no-build", "--fmu-kind", "native", "--out", out)
    assert run_cli("--stop-time", "0.2", "-c", "rmpct,ctc,rmpc", *common).returncode == 0
    (out / "notes.txt").write_text("mine")
    shutil.copytree(out / "ctc", out / "ctc_baseline")  # the user's copy, under another name: kept
    (out / "rmpc" / "notes.txt").write_text("mine too")  # the user's file in a run's folder: kept, and its folder
    (out / "rmpct-dc").mkdir()  # a folder named like a controller, without results: left alone
    (out / "linked").symlink_to(out / "ctc_baseline")
    proc = run_cli("--stop-time", "0.3", "-c", "rmpct", *common)
    assert proc.returncode == 0, proc.stderr
    assert not (out / "ctc").exists() and sorted(p.name for p in (out / "rmpc").iterdir()) == ["notes.txt"]
    assert (out / "notes.txt").read_text() == "mine" and (out / "ctc_baseline" / "summary.json").is_file()
    assert (out / "rmpct-dc").is_dir() and (out / "linked").is_symlink()
    assert json.loads((out / "rmpct" / "summary.json").read_text())["settings"]["stop_time"] == 0.3
    for folder in ("ctc_baseline", "rmpc", "rmpct-dc"):  # what analysis would take for results, or refuse
        shutil.rmtree(out / folder)
    (out / "linked").unlink()
    assert subprocess.run([sys.executable, "-m", "analysis", "report", str(out)], cwd=ROOT, capture_output=True,
                          text=True, timeout=120).returncode == 0


def test_an_ssp_run_into_the_folder_of_a_toml_run_is_not_reported_with_it(project_fmus, tmp_path):
    out, ssp = tmp_path / "results", tmp_path / "rmpct.ssp"
    assert run_cli("--stop-time", "0.2", "-c", "rmpct,ctc", "--fmu-dir", project_fmus, "--no-build", "--fmu-kind",
                   "native", "--out", out).returncode == 0
    write_ssp(read_scenario(default_scenario(), project_fmus, 0.2).with_variant("rmpct"), ssp)
    assert run_cli("--ssp", ssp, "--out", out).returncode == 0  # its rmpct/ replaces the TOML run's
    proc = subprocess.run([sys.executable, "-m", "analysis", "report", str(out)], cwd=ROOT, capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 1 and "are of 2 runs (rmpct: run " in proc.stderr, proc.stderr


def test_a_variant_with_its_own_master_is_one_run(project_fmus, tmp_path):
    """A variant's own [simulation] keys made the report of its run refuse it as two runs."""
    scenario = tmp_path / "scenario.toml"
    scenario.write_text(_scenario_text() + '\n[variants.ctc.simulation]\nmaster = "jacobi"\n')
    proc = run_cli(scenario, "--stop-time", "0.2", "-c", "rmpct,ctc", "--fmu-dir", project_fmus, "--no-build",
                   "--fmu-kind", "native", "--out", tmp_path / "out")
    assert proc.returncode == 0, proc.stderr
    masters = {n: json.loads((tmp_path / "out" / n / "summary.json").read_text())["settings"]["master"]
               for n in ("rmpct", "ctc")}
    assert masters == {"rmpct": "gauss-seidel", "ctc": "jacobi"}


def test_stuck_encoder_scenario_reports_the_fault_and_the_stop(project_fmus, tmp_path):
    out = tmp_path / "stuck"
    proc = run_cli(ROOT / "robot_cosim" / "scenarios" / "stuck_encoder.toml", "--stop-time", "3",
                   "--controller", "rmpct,ctc", "--out", out, "--fmu-dir", project_fmus, "--no-build")
    assert proc.returncode == 0, proc.stderr
    for controller in ("rmpct", "ctc"):
        fault = json.loads((out / controller / "summary.json").read_text())["fault"]
        assert fault["detected"] and fault["joint"] == 1 and fault["kind"] == "inconsistent"
        assert abs(fault["injected_time_s"] - 2.37) < 1e-9 and fault["detection_delay_s"] <= 0.05
        assert fault["time_to_rest_s"] is not None and fault["time_to_rest_s"] <= 0.5
        label = {"rmpct": "RMPC-T", "ctc": "CTC"}[controller]  # the console says so too, under the table
        line = next(x for x in proc.stdout.splitlines() if x.startswith(f"{label}: sensor fault"))
        assert line.startswith(f"{label}: sensor fault (inconsistent, joint 1) detected at 2.38 s, injected at 2.37 s; "
                               f"at rest {fault['time_to_rest_s']:.2f} s later"), line
    report = (out / "report.md").read_text()
    assert "## Sensor faults and controlled stops" in report and "(stop.png)" in report
    assert (out / "stop.png").is_file()


def test_a_run_without_faults_has_no_fault_section(project_fmus, tmp_path):
    out = tmp_path / "plain"
    proc = run_cli("--stop-time", "0.2", "--controller", "rmpct", "--out", out, "--fmu-dir", project_fmus,
                   "--no-build")
    assert proc.returncode == 0, proc.stderr
    assert "Sensor faults" not in (out / "report.md").read_text() and not (out / "stop.png").exists()


def _scenario_text(**replacements):
    text = default_scenario().read_text()
    for old, new in replacements.items():
        assert old in text
        text = text.replace(old, new)
    return text


@pytest.mark.parametrize("case, words", [
    ("missing", "does not exist"),
    ("malformed", "not valid TOML"),
    ("unknown-key", "stop_tme"),
    ("missing-fmu", "Nothing.fmu"),
    ("inadmissible", "leaves the workspace X by 0.05; it is outside the workspace there: move it inward"),
    ("unknown-controller", "unknown controller"),
    ("step-not-dividing", "the communication step 3 ms does not divide"),
    ("negative-delay", "measurement_delay = -0.001 must be a non-negative time"),
    ("undesigned-delay", "the loop delay 4 ms (measurement_delay + actuation_delay) has no design"),
    ("jacobi-undesigned-step", "the loop delay 10 ms (measurement_delay + actuation_delay) has no design"),
    ("stop-time-1e308", "stop_time - start_time = 1e+308 s is inf steps of 0.01 s, more than the 10000000 steps"),
    ("option-stop-time-1e308", "the stop time given, 1e+308 s, does not fit scenario.toml: stop_time - start_time = "
                               "1e+308 s is inf steps of 0.01 s, more than the 10000000 steps"),
    ("option-stop-time-off-grid", "the stop time given, 0.005 s, does not fit scenario.toml: stop_time - start_time "
                                  "= 0.005 s is not a whole number of steps of 0.01 s"),
    ("option-stop-time-bad-step", "scenario.toml: [simulation] step_size 1e-300 s is below the smallest step"),
    ("step-1e-7", "6 s is 6e+07 steps of 1e-07 s, more than the 10000000 steps"),
    ("step-1e-300", "step_size 1e-300 s is below the smallest step the master runs, 1e-09 s"),
    ("not-utf8", "the scenario file is not UTF-8 text (byte 0xe9 on line 1); TOML files are UTF-8"),
    ("deep-array", "arrays or tables nested too deeply to be parsed"),
    ("long-name", "invalid component name 'eeeeeeeeeeeeeeee"),
    ("non-ascii-name", "invalid component name 'estimateur_é': a component name is 1 to 64 ASCII letters"),
    ("substeps-2**32+1", "component 'plant': parameter 'substeps' is Integer, a 32-bit fmi2Integer, so its "
                         "value must be in [-2147483648, 2147483647], not 4294967297"),
    ("counts-2**32+16384", "component 'estimator': parameter 'counts_per_revolution' is Integer, a 32-bit "
                           "fmi2Integer, so its value must be in [-2147483648, 2147483647], not 4294983680"),
])
def test_bad_input_is_one_line_nonzero_and_leaves_results_alone(project_fmus, tmp_path, case, words):
    scenario = tmp_path / "scenario.toml"
    stop_time = ["--stop-time", "0.2"]
    if case == "malformed":
        scenario.write_text("[simulation\nstep_size = 0.01\n")
    elif case == "unknown-key":
        scenario.write_text(_scenario_text(**{"stop_time = 6.0": "stop_tme = 6.0"}))
    elif case == "missing-fmu":
        scenario.write_text(_scenario_text(**{'fmu = "TcpEstimator.fmu"': 'fmu = "Nothing.fmu"'}))
    elif case == "inadmissible":
        scenario.write_text(_scenario_text(**{"center_y = 0.95": "center_y = 1.25"}))
    elif case in ("unknown-controller",):
        scenario.write_text(_scenario_text())
    elif case == "step-not-dividing":
        scenario.write_text(_scenario_text(**{"step_size = 0.01": "step_size = 0.003"}))
    elif case in ("negative-delay", "undesigned-delay"):
        delays = "-0.001, actuation_delay = 0.0" if case == "negative-delay" else "0.0, actuation_delay = 0.004"
        scenario.write_text(_scenario_text(**{'[components.controller]\nfmu = "RmpcT.fmu"':
                                              '[components.controller]\nfmu = "RmpcT.fmu"\nparameters = '
                                              f'{{ measurement_delay = {delays} }}'}))
    elif case == "jacobi-undesigned-step":  # Jacobi at 5 ms: a loop delay of 10 ms, not designed
        scenario.write_text(_scenario_text(**{"step_size = 0.01": "step_size = 0.005",
                                              'master = "gauss-seidel"': 'master = "jacobi"'}))
    elif case == "option-stop-time-bad-step":  # the file's own step is wrong, not the stop time given
        scenario.write_text(_scenario_text(**{"step_size = 0.01": "step_size = 1e-300"}))
    elif case in ("stop-time-1e308", "step-1e-7", "step-1e-300"):  # the scenario's own time grid
        stop_time = []
        scenario.write_text(_scenario_text(**{"stop_time = 6.0": "stop_time = 1e308"} if case == "stop-time-1e308"
                                           else {"step_size = 0.01": f"step_size = {case[5:]}"}))
    elif case in ("option-stop-time-1e308", "option-stop-time-off-grid"):
        stop_time = ["--stop-time", "1e308" if case == "option-stop-time-1e308" else "0.005"]
        scenario.write_text(_scenario_text())
    elif case == "not-utf8":
        scenario.write_bytes("# Caf\xe9 (Latin-1)\n".encode("latin-1") + _scenario_text().encode())
    elif case == "deep-array":
        scenario.write_text(_scenario_text(**{"ramp_time = 0.5": "ramp_time = 0.5\ndeep = "
                                              + "[" * 100_000 + "]" * 100_000}))
    elif case == "substeps-2**32+1":
        scenario.write_text(_scenario_text(**{"y0 = 0.95": f"y0 = 0.95\nsubsteps = {2**32 + 1}"}))
    elif case == "counts-2**32+16384":
        scenario.write_text(_scenario_text(**{'fmu = "TcpEstimator.fmu"': 'fmu = "TcpEstimator.fmu"\nparameters = '
                                              f'{{ counts_per_revolution = {2**32 + 16384} }}'}))
    elif case in ("long-name", "non-ascii-name"):
        name = "e" * 100_000 if case == "long-name" else "estimateur_é"
        scenario.write_text(_scenario_text(**{"[components.estimator]": f'[components."{name}"]',
                                              '"estimator"': f'"{name}"'}))
    out = tmp_path / "results"
    out.mkdir()
    (out / "previous.txt").write_text("kept")
    extra = ["--controller", "mpc"] if case == "unknown-controller" else []
    proc = run_cli(scenario, *stop_time, "--out", out, "--fmu-dir", project_fmus, "--no-build", *extra)
    assert_one_error_line(proc, words)
    assert "Traceback" not in proc.stderr
    assert sorted(p.name for p in out.iterdir()) == ["previous.txt"]


@pytest.mark.parametrize("case, words", [
    ("option", "1e+308 s is inf steps of 0.01 s, more than the 10000000 steps"),
    ("archive", "1e+308 s is inf steps of 0.01 s, more than the 10000000 steps"),
    ("archive-step", "step_size 1e-300 s is below the smallest step the master runs, 1e-09 s"),
])
def test_an_ssp_beyond_the_time_grid_bounds_is_one_line(project_fmus, tmp_path, case, words):
    ssp = tmp_path / "rmpct.ssp"
    write_ssp(read_scenario(default_scenario(), project_fmus, 0.2).with_variant("rmpct"), ssp)
    option = ["--stop-time", "1e308"] if case == "option" else []
    if case != "option":  # the archive's own stop time or step
        edited = tmp_path / "edited.ssp"
        with zipfile.ZipFile(ssp) as zin, zipfile.ZipFile(edited, "w") as zout:
            for item in zin.infolist():
                data = zin.read(item.filename)
                if item.filename == SSD_NAME:
                    old, new = ('stopTime="0.2"', 'stopTime="1e308"') if case == "archive" else \
                        ('stepSize="0.01"', 'stepSize="1e-300"')
                    assert old.encode() in data
                    data = data.replace(old.encode(), new.encode())
                zout.writestr(item, data)
        ssp = edited
    out = tmp_path / "out"
    proc = run_cli("--ssp", ssp, *option, "--out", out)
    assert_one_error_line(proc, str(ssp), words)
    assert not out.exists()


@pytest.mark.parametrize("out, words", [
    ("/dev/null", "--out /dev/null is a character device, not a folder"),
    ("/proc/x", "--out /proc/x cannot be created in /proc: No such file or directory"),
    ("", "--out is empty: name the folder to write to"),
])
@pytest.mark.parametrize("command", ["run", "export", "sweep"])
def test_an_output_folder_that_cannot_be_written_is_refused_first(project_fmus, tmp_path, command, out, words):
    if out.startswith("/proc") and not Path("/proc/self").is_dir():
        pytest.skip("no /proc on this system")
    work = tmp_path / "work"  # the working folder, which --out "" would have written into
    work.mkdir()
    samples = ["--samples", "1"] if command == "sweep" else []
    proc = run_cli("--out", out, "--fmu-dir", project_fmus, "--no-build", *samples, cwd=work, command=command,
                   env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert_one_error_line(proc, words)
    assert not list(work.iterdir())


def _signals_but_timing(folder: Path) -> list[list[str]]:
    """The columns of a run's signals.csv as written, but its wall-clock measurements (solve and compute times)."""
    columns = list(zip(*(line.split(",") for line in (folder / "signals.csv").read_text().splitlines())))
    return [list(column) for column in columns if not column[0].endswith(("solve_time", "compute_time"))]


def test_a_tmpdir_whose_file_uri_pythonfmu_misreads_runs_and_leaves_nothing(project_fmus, tmp_path):
    # pythonfmu 0.7 decodes only %20 in its resource URI and segfaulted on any other escape
    args = ("--stop-time", "0.1", "-c", "rmpct", "--fmu-dir", project_fmus, "--no-build")
    proc = run_cli(*args, "--out", tmp_path / "plain")
    assert proc.returncode == 0, proc.stderr
    expected = _signals_but_timing(tmp_path / "plain" / "rmpct")
    for name in ("a^b", "a%b %20 é日本"):
        tmpdir = tmp_path / name
        tmpdir.mkdir()
        proc = run_cli(*args, "--out", tmp_path / "out", env={**os.environ, "TMPDIR": str(tmpdir)})
        assert proc.returncode == 0, (name, proc.returncode, proc.stderr)
        assert _signals_but_timing(tmp_path / "out" / "rmpct") == expected
        assert not list(tmpdir.iterdir()), name


def _with_design(fmu: bytes, edit) -> bytes:
    """An FMU archive's bytes with its ``resources/design.json`` edited by ``edit``."""
    out = io.BytesIO()
    with zipfile.ZipFile(io.BytesIO(fmu)) as zin, zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "resources/design.json":
                design = json.loads(data)
                edit(design)
                data = json.dumps(design).encode()
            zout.writestr(item, data)
    return out.getvalue()


def test_a_design_with_a_nan_tau_max_is_one_line_from_an_ssp_and_from_a_folder(project_fmus, tmp_path):
    def nan_tau_max(design):
        design["tau_max"] = "NaN"

    words = "design file's 'tau_max' is 'NaN', not a positive finite number"
    ssp = tmp_path / "ctc.ssp"  # native FMUs: they take tau_max from their parameters, not the design
    write_ssp(read_scenario(default_scenario(), project_fmus, 0.2, fmu_kind="native").with_variant("ctc"), ssp)
    edited = tmp_path / "nan.ssp"
    with zipfile.ZipFile(ssp) as zin, zipfile.ZipFile(edited, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            zout.writestr(item, _with_design(data, nan_tau_max) if item.filename.endswith(".fmu") else data)
    proc = run_cli("--ssp", edited, "--out", tmp_path / "from-ssp")
    assert_one_error_line(proc, words)
    assert not (tmp_path / "from-ssp").exists()

    folder = tmp_path / "fmus"
    shutil.copytree(project_fmus, folder, ignore=shutil.ignore_patterns(".stamps"))
    design = json.loads((folder / "design.json").read_text())
    nan_tau_max(design)
    (folder / "design.json").write_text(json.dumps(design))
    proc = run_cli("--stop-time", "0.1", "-c", "ctc", "--fmu-dir", folder, "--no-build", "--fmu-kind", "native",
                   "--out", tmp_path / "from-folder")
    assert_one_error_line(proc, words)
    assert not (tmp_path / "from-folder").exists()
