"""``python -m orchestrator run`` end to end in a subprocess: the files it writes, and bad input."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from orchestrator.results import read_csv
from robot_cosim.system import default_scenario

ROOT = Path(__file__).resolve().parents[1]


def run_cli(*args, cwd=ROOT):
    return subprocess.run([sys.executable, "-m", "orchestrator", "run", *map(str, args)],
                          cwd=cwd, capture_output=True, text=True, timeout=600)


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
])
def test_bad_input_is_one_line_nonzero_and_leaves_results_alone(project_fmus, tmp_path, case, words):
    scenario = tmp_path / "scenario.toml"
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
    out = tmp_path / "results"
    out.mkdir()
    (out / "previous.txt").write_text("kept")
    extra = ["--controller", "mpc"] if case == "unknown-controller" else []
    proc = run_cli(scenario, "--stop-time", "0.2", "--out", out, "--fmu-dir", project_fmus, "--no-build", *extra)
    assert proc.returncode == 1
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:") and words in lines[0], proc.stderr
    assert "Traceback" not in proc.stderr
    assert sorted(p.name for p in out.iterdir()) == ["previous.txt"]
