"""A user's own work at system level: a tabulated trajectory, a changed robot, an unknown payload.

- The figure of eight of ``examples/figure_eight.csv`` (601 rows of t, x, y: the paper's
  Lissajous sampled every 10 ms) runs with every controller, keeps every MPC's guarantees
  and gives the paper scenario's results to 1 % in true MSE.
- A 2 kg payload given by ``--design-config`` alone changes the design, the plant's ``m_c``
  and the results; the folder is never rebuilt with another design, and an FMU of another
  design is refused by name.
- The payload unknown to the controllers (the plant's ``m_c`` changed in the scenario, the
  default design) makes the hypotheses fail, and the run says so in ``warning:`` lines.
"""

import json
import zipfile
from pathlib import Path

import pytest

import robot_cosim as rc
from fmus.builder.design_identity import fmu_design_identity
from orchestrator.scenario import model_description
from robot_cosim.system import default_scenario

from .conftest import orchestrator

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "examples"
MPC_VARIANTS = ("rmpct", "rmpc", "rmpct-dc")




def start_value(fmu: Path, name: str) -> float:
    return next(float(v.start) for v in model_description(fmu).modelVariables if v.name == name)


@pytest.fixture(scope="module")
def figure_eight(project_fmus, tmp_path_factory):
    """The figure-eight table and the paper scenario, every variant, native FMUs."""
    work = tmp_path_factory.mktemp("figure_eight")
    table = rc.run(rc.scenario_from_table(EXAMPLES / "figure_eight.csv", work), fmu_dir=project_fmus,
                   fmu_kind="native", build=False)
    sinusoid = rc.run(fmu_dir=project_fmus, fmu_kind="native", build=False)
    return table, sinusoid


def test_the_figure_eight_table_has_601_rows_of_t_x_y():
    rows = [line for line in (EXAMPLES / "figure_eight.csv").read_text().splitlines()
            if line.strip() and not line.startswith("#")]
    assert rows[0] == "t,x,y" and len(rows) == 602


def test_the_figure_eight_table_keeps_every_mpc_guarantee(figure_eight):
    table, _ = figure_eight
    assert set(table.runs) == {"rmpct", "rmpc", "ctc", "ctc-nff", "rmpct-dc"}
    for variant in MPC_VARIANTS:
        s = table[variant].summary
        assert s["settings"]["reference_check"]["status"] == "admitted", variant
        assert s["violations"]["state_outside_X"] == 0, variant
        assert s["violations"]["torque_over_limit"] == 0, variant
        assert s["infeasible_steps"] == 0 and s["shift_step_failures"] == 0, variant
    assert table.warnings() == []


def test_the_compensated_rmpct_tracks_the_estimate_ten_times_closer_than_the_ctc(figure_eight):
    table, _ = figure_eight
    assert table["rmpct-dc"].summary["mse_estimated_settled"] <= 0.1 * table["ctc"].summary["mse_estimated_settled"]


def test_the_table_gives_the_sinusoid_scenario_results_to_one_percent(figure_eight):
    table, sinusoid = figure_eight
    for variant in table.runs:
        a, b = table[variant].summary["mse"], sinusoid[variant].summary["mse"]
        assert abs(a - b) <= 0.01 * b, (variant, a, b)


def test_a_payload_design_config_changes_the_design_the_plant_and_the_results(payload_run, project_fmus):
    folder, out, proc = payload_run
    design = json.loads((folder / "design.json").read_text())
    default = json.loads((project_fmus / "design.json").read_text())
    assert design["config_source"] == "payload.toml" and design["config_sha256"] != default["config_sha256"]
    assert design["real"]["m_c"] == 2.5 and design["identified"]["m_c"] == 2.5
    assert f"design: payload.toml ({design['config_sha256'][:12]})" in proc.stdout
    assert start_value(folder / "Plant5R.fmu", "m_c") == 2.5 and start_value(project_fmus / "Plant5R.fmu", "m_c") == 0.5
    for fmu in folder.glob("*.fmu"):
        assert fmu_design_identity(fmu).config_sha256 == design["config_sha256"], fmu.name
    # a heavier TCP leaves less acceleration for the same torques: the input sets shrink
    assert design["info"]["U_inner_box"][0] < default["info"]["U_inner_box"][0]
    summary = json.loads((out / "rmpct" / "summary.json").read_text())
    assert summary["settings"]["design"]["config_source"] == "payload.toml"
    assert summary["violations"]["state_outside_X"] == 0 and summary["infeasible_steps"] == 0
    sizes = (out / "report.md").read_text().split("## Design sizes")[1].split("\n## ")[0]
    assert "U inner box" in sizes and "| RMPC-T |" in sizes


def test_the_payload_folder_is_never_rebuilt_with_the_default_design(payload_run, tmp_path):
    folder, _, _ = payload_run
    before = {p.name: p.read_bytes() for p in folder.glob("*.fmu")} | {"design.json": (folder / "design.json")
                                                                      .read_bytes()}
    proc = orchestrator("run", "--fmu-dir", folder, "--controller", "rmpct", "--stop-time", "0.2",
                        "--out", tmp_path / "r")
    assert proc.returncode == 1
    line = proc.stderr.strip()
    assert line.startswith("error:") and len(line.splitlines()) == 1, proc.stderr
    held = json.loads(before["design.json"])["config_sha256"][:12]
    assert held in line and "payload.toml" in line and "(default)" in line, line
    after = {p.name: p.read_bytes() for p in folder.glob("*.fmu")} | {"design.json": (folder / "design.json")
                                                                     .read_bytes()}
    assert after == before and not (tmp_path / "r").exists()
    # --no-build takes the folder's design as it is
    ok = orchestrator("run", "--fmu-dir", folder, "--no-build", "--controller", "ctc", "--stop-time", "0.2",
                      "--out", tmp_path / "r2")
    assert ok.returncode == 0 and f"design: payload.toml ({held})" in ok.stdout, ok.stderr


def test_an_fmu_of_another_design_is_refused_by_name(payload_run, project_fmus, tmp_path):
    folder, _, _ = payload_run
    text = default_scenario().read_text().replace('[variants.rmpct.components.controller]\nfmu = "RmpcT.fmu"',
                                                  f'[variants.rmpct.components.controller]\nfmu = '
                                                  f'"{folder / "RmpcT.fmu"}"')
    scenario = tmp_path / "mixed.toml"
    scenario.write_text(text)
    proc = orchestrator("run", scenario, "--fmu-dir", project_fmus, "--no-build", "--controller", "rmpct",
                        "--stop-time", "0.2", "--out", tmp_path / "r")
    assert proc.returncode == 1
    assert "component 'controller'" in proc.stderr and "payload.toml" in proc.stderr and "(default)" in proc.stderr
    with zipfile.ZipFile(folder / "RmpcT.fmu") as fmu:
        assert "resources/design.json" in fmu.namelist()


def test_a_payload_unknown_to_the_controllers_is_a_warning_per_variant(project_fmus, tmp_path):
    text = default_scenario().read_text().replace("x0 = 0.0\ny0 = 0.95\n", "x0 = 0.0\ny0 = 0.95\nm_c = 2.5\n")
    scenario = tmp_path / "unknown_payload.toml"
    scenario.write_text(text)
    out = tmp_path / "r"
    proc = orchestrator("run", scenario, "--fmu-dir", project_fmus, "--no-build", "--fmu-kind", "native",
                        "--controller", "rmpct,ctc", "--stop-time", "3", "--out", out)
    assert proc.returncode == 0, proc.stderr
    warnings = [line for line in proc.stdout.splitlines() if line.startswith("warning: RMPC-T:")]
    assert len(warnings) == 1 and "hypotheses failed" in warnings[0], proc.stdout
    assert not any(line.startswith("warning: CTC") for line in proc.stdout.splitlines())
    summary = json.loads((out / "rmpct" / "summary.json").read_text())
    failures = summary["shift_step_failures"] + summary["hypotheses"]["w_outside_W"]
    assert failures > 0 and str(summary["shift_step_failures"] or summary["hypotheses"]["w_outside_W"]) in warnings[0]
    report = (out / "report.md").read_text()
    assert report.split("\n## ")[1].startswith("Warnings") and "hypotheses failed" in report
