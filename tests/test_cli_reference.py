"""One's own reference through ``python -m orchestrator run``: tables, any reference FMU, the preflight's words.

Every case runs the command in a subprocess on the session's FMUs, as a user would: a bad
table is one line naming the file, the row and the problem, with nothing written; a
reference FMU of any name is checked on what it publishes, per variant against that
variant's design; a reference the check cannot sample is said to be unchecked.
"""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from robot_cosim.system import default_scenario

ROOT = Path(__file__).resolve().parents[1]
SINUSOID = """[components.reference.parameters]
center_x = 0.0
center_y = 0.95
amplitude_x = 0.25
amplitude_y = 0.18
frequency_x = 1.0
frequency_y = 2.0
phase_x = 0.0
phase_y = 0.0
ramp_time = 0.5
"""


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "orchestrator", "run", *map(str, args)],
                          cwd=ROOT, capture_output=True, text=True, timeout=600)


def scenario_with(tmp_path: Path, reference: str, name: str = "scenario.toml") -> Path:
    """The paper scenario with its reference component's block replaced by ``reference``."""
    text = default_scenario().read_text()
    head = '[components.reference]\nfmu = "Reference.fmu"\noutput_time = "step_start"\n'
    assert head + SINUSOID in text
    path = tmp_path / name
    path.write_text(text.replace(head + SINUSOID, reference))
    return path


def table_scenario(tmp_path: Path, csv_text: str) -> Path:
    (tmp_path / "path.csv").write_text(csv_text)
    return scenario_with(tmp_path, '[components.reference]\nfmu = "Reference.fmu"\noutput_time = "step_start"\n'
                                   'table = "path.csv"\n')


def circle(rows: int = 301, radius: float = 0.05) -> str:
    """A slow circle about the workspace centre, starting and ending at its first point."""
    import math

    lines = ["t,x,y"]
    for k in range(rows):
        t = k * 0.01
        a = 2 * math.pi * t / ((rows - 1) * 0.01)
        lines.append(f"{t:.2f},{radius * math.sin(a):.9f},{0.95 + radius * (1 - math.cos(a)):.9f}")
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize("case, text, words", [
    ("time goes back", "t,x,y\n0,0,0.95\n0.02,0,0.95\n0.01,0,0.95\n", ["row 4", "is not after"]),
    ("NaN", "t,x,y\n0,0,0.95\n0.01,nan,0.95\n0.02,0,0.95\n", ["row 3", "column x", "not a finite"]),
    ("too few rows", "t,x,y\n0,0,0.95\n0.01,0,0.95\n", ["2 data rows", "at least 3"]),
    ("a missing column", "t,x\n0,0\n0.01,0\n0.02,0\n", ["missing the column y"]),
    ("outside the workspace", "t,x,y\n0,0,0.95\n0.5,0,1.3\n1,0,0.95\n", ["row 3", "outside the workspace"]),
])
def test_a_bad_table_is_one_line_naming_the_file_and_row_and_nothing_is_written(project_fmus, tmp_path, case, text,
                                                                                  words):
    out = tmp_path / "results"
    proc = run_cli(table_scenario(tmp_path, text), "--out", out, "--fmu-dir", project_fmus, "--no-build")
    assert proc.returncode == 1, case
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: reference table "), proc.stderr
    assert "path.csv" in lines[0] and all(w in lines[0] for w in words), lines[0]
    assert "Traceback" not in proc.stderr and not out.exists()


def test_a_table_beside_the_sinusoid_parameters_is_refused(project_fmus, tmp_path):
    (tmp_path / "path.csv").write_text(circle())
    scenario = scenario_with(tmp_path, '[components.reference]\nfmu = "Reference.fmu"\noutput_time = "step_start"\n'
                                       'table = "path.csv"\n' + SINUSOID)
    proc = run_cli(scenario, "--out", tmp_path / "r", "--fmu-dir", project_fmus, "--no-build")
    assert proc.returncode == 1 and "a table replaces the sinusoid" in proc.stderr and "center_x" in proc.stderr


def test_a_table_runs_and_the_run_records_it(project_fmus, tmp_path):
    out = tmp_path / "results"
    proc = run_cli(table_scenario(tmp_path, circle()), "--controller", "rmpct,ctc", "--stop-time", "1",
                   "--out", out, "--fmu-dir", project_fmus, "--no-build")
    assert proc.returncode == 0, proc.stderr
    assert "reference table of reference:" in proc.stdout
    for variant in ("rmpct", "ctc"):
        summary = json.loads((out / variant / "summary.json").read_text())
        assert summary["settings"]["tables"]["reference"].endswith("path.csv")
        assert summary["settings"]["reference_check"]["status"] == "admitted"
        assert summary["settings"]["reference_check"]["points"] > 400
        assert summary["violations"]["state_outside_X"] == 0
    assert "warning:" not in proc.stdout


def test_a_reference_fmu_of_another_name_is_checked(project_fmus, tmp_path):
    own = tmp_path / "MyPath.fmu"
    shutil.copy2(project_fmus / "Reference.fmu", own)
    fast = SINUSOID.replace("frequency_x = 1.0", "frequency_x = 1.7")  # |vx| 2.67 m/s: in X, not in X̄
    scenario = scenario_with(tmp_path, f'[components.reference]\nfmu = "{own}"\noutput_time = "step_start"\n'
                                       + fast)
    proc = run_cli(scenario, "--controller", "rmpct,ctc", "--stop-time", "1.5", "--out", tmp_path / "r",
                   "--fmu-dir", project_fmus, "--no-build")
    assert proc.returncode == 1
    line = proc.stderr.strip()
    assert line.startswith("error: variant rmpct:") and "component 'reference'" in line, line
    assert "too fast" in line and "RMPC-T's and RMPC's sets, loop delay 0 ms" in line, line
    assert not (tmp_path / "r").exists()


def test_a_ctc_is_warned_not_refused_by_the_mpc_sets(project_fmus, tmp_path):
    fast = SINUSOID.replace("frequency_x = 1.0", "frequency_x = 1.7")  # |vx| 2.67 m/s: in X, not in X̄
    scenario = scenario_with(tmp_path, '[components.reference]\nfmu = "Reference.fmu"\noutput_time = "step_start"\n'
                                       + fast)
    out = tmp_path / "r"
    proc = run_cli(scenario, "--controller", "ctc", "--stop-time", "1.5", "--out", out, "--fmu-dir", project_fmus,
                   "--no-build")
    assert proc.returncode == 0, proc.stderr
    warnings = [line for line in proc.stdout.splitlines() if line.startswith("warning: variant ctc:")]
    assert warnings and "no guarantee to break" in warnings[0]
    assert json.loads((out / "ctc" / "summary.json").read_text())["settings"]["reference_check"]["status"] \
        == "warning"
    assert "variant ctc" in (out / "report.md").read_text().split("\n## ")[1]


def test_the_centre_outside_the_workspace_is_refused_for_every_variant_with_the_centre_as_the_fix(project_fmus,
                                                                                                  tmp_path):
    off = SINUSOID.replace("center_y = 0.95", "center_y = 1.25").replace("amplitude_y = 0.18", "amplitude_y = 0.01")
    scenario = scenario_with(tmp_path, '[components.reference]\nfmu = "Reference.fmu"\noutput_time = "step_start"\n'
                                       + off)
    proc = run_cli(scenario, "--controller", "ctc", "--stop-time", "0.5", "--out", tmp_path / "r",
                   "--fmu-dir", project_fmus, "--no-build")
    assert proc.returncode == 1
    assert "the workspace X" in proc.stderr and "move it inward (its centre)" in proc.stderr, proc.stderr


def test_a_reference_the_check_cannot_sample_is_reported_unchecked(project_fmus, tmp_path):
    from fmus.runtime.reference import preview_names

    # two Reference FMUs, one for x and one for y: the preview comes from two components
    text = scenario_with(tmp_path, '[components.reference]\nfmu = "Reference.fmu"\noutput_time = "step_start"\n'
                                   + SINUSOID + '\n[components.reference_y]\nfmu = "Reference.fmu"\n'
                                   'output_time = "step_start"\n').read_text()
    text = text.replace('[[connections]]\nfrom = "reference"      # x_ref_0 .. ay_ref_3\nto = "controller"\n', "".join(
        f'[[connections]]\nfrom = "{"reference_y" if name.startswith(("y", "vy", "ay")) else "reference"}.{name}"\n'
        f'to = "controller.{name}"\n' for name in preview_names()))
    text = text.replace('order = ["reference", "estimator"', 'order = ["reference", "reference_y", "estimator"')
    scenario = tmp_path / "two.toml"
    scenario.write_text(text)
    out = tmp_path / "r"
    proc = run_cli(scenario, "--controller", "rmpct", "--stop-time", "0.3", "--out", out, "--fmu-dir", project_fmus,
                   "--no-build")
    assert proc.returncode == 0, proc.stderr
    warnings = [line for line in proc.stdout.splitlines() if line.startswith("warning: variant rmpct:")]
    assert warnings and "unchecked" in warnings[0] and "several components" in warnings[0], proc.stdout
    assert "unchecked" in (out / "report.md").read_text()
