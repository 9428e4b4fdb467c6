"""Report generation end to end on a synthetic run directory, and the command line."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from analysis.metrics import summarise_run, write_summary_json
from analysis.report import FIGURES, ReportError, format_comparison_table, load_run, write_report
from fmus.runtime.design_data import design_from_dict
from orchestrator.results import write_csv

from . import synthetic_design_dict, synthetic_result, write_synthetic_design

ROOT = Path(__file__).resolve().parents[2]
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def make_run_dir(folder: Path) -> Path:
    """design.json + rmpct (2 mm offset, MPC columns) + ctc (4 mm offset, no MPC columns)."""
    folder.mkdir(parents=True, exist_ok=True)
    write_synthetic_design(folder / "design.json")
    design = design_from_dict(synthetic_design_dict())
    for name, offset, mpc in (("rmpct", 0.002, True), ("ctc", 0.004, False)):
        result = synthetic_result(n=151, offset=(offset, 0.0), est_offset=(offset / 2, 0.0), mpc=mpc)
        (folder / name).mkdir()
        write_csv(result, folder / name / "signals.csv")
        settings = {"scenario": "circle", "stop_time": 1.5, "gain": 28.0 if name == "ctc" else None}
        write_summary_json(summarise_run(result, design, controller=name, settings=settings, skip_time=0.1),
                           folder / name / "summary.json")
    return folder


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    return make_run_dir(tmp_path_factory.mktemp("analysis") / "run")


def snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "analysis", *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=60)


def test_write_report_end_to_end(run_dir):
    before = set(p.name for p in run_dir.iterdir())
    report = write_report(run_dir)
    assert report == run_dir / "report.md"
    for name in FIGURES:
        data = (run_dir / name).read_bytes()
        assert data.startswith(PNG_MAGIC) and len(data) > 5000, name
    assert set(p.name for p in run_dir.iterdir()) == before | set(FIGURES) | {"report.md"}  # no temp left
    text = report.read_text()
    assert "| controller | MSE true [m²] |" in text
    assert "| RMPC-T | 4.000e-06 | 1.000e-06 |" in text
    assert "| CTC | 1.600e-05 | 4.000e-06 |" in text
    assert "+75.0 | +75.0 |" in text  # 100 (1 - 4e-6 / 16e-6)
    for name in FIGURES:
        assert f"]({name})" in text
    assert "circle" in text and "gain" in text
    # a design file without the choice is the paper's tightening
    assert "- the guarantee holds on the estimate: X̄ = X ⊖ Φ (the paper's) keeps x̂ in X" in text


def test_format_comparison_table(run_dir):
    _, _, summaries = load_run(run_dir)
    table = format_comparison_table(summaries).splitlines()
    assert table[0].startswith("controller")
    assert table[2].startswith("RMPC-T") and table[3].startswith("CTC")
    assert table[3].rstrip().endswith("+75.0")
    assert "0/0/0" in table[2] and "0/0/–" in table[3]


def test_cli_report_on_a_good_dir(run_dir):
    proc = run_cli("report", str(run_dir))
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    assert Path(lines[0]) == run_dir / "report.md"
    assert any(line.startswith("RMPC-T") for line in lines)


def test_cli_errors_are_one_line_and_write_nothing(tmp_path):
    missing = tmp_path / "nope"
    proc = run_cli("report", str(missing))
    assert proc.returncode == 1 and proc.stdout == ""
    assert len(proc.stderr.splitlines()) == 1 and proc.stderr.startswith("error: ")
    assert "does not exist" in proc.stderr and not missing.exists()

    empty = tmp_path / "empty"
    empty.mkdir()
    proc = run_cli("report", str(empty))
    assert proc.returncode == 1
    assert len(proc.stderr.splitlines()) == 1 and "no results" in proc.stderr
    assert list(empty.iterdir()) == []


def test_malformed_or_incomplete_dirs_write_nothing(tmp_path):
    bad_csv = make_run_dir(tmp_path / "bad_csv")
    (bad_csv / "ctc" / "signals.csv").write_text("time,plant.x\n0.0,abc\n")
    bad_json = make_run_dir(tmp_path / "bad_json")
    (bad_json / "rmpct" / "summary.json").write_text("{")
    no_design = make_run_dir(tmp_path / "no_design")
    (no_design / "design.json").unlink()
    half = make_run_dir(tmp_path / "half")
    (half / "ctc" / "summary.json").unlink()
    for folder, words in ((bad_csv, "signals.csv"), (bad_json, "not valid JSON"), (no_design, "design"),
                          (half, "lacks summary.json")):
        before = snapshot(folder)
        with pytest.raises(ReportError, match=words):
            write_report(folder)
        assert snapshot(folder) == before
        assert not any(p.name.startswith(".") for p in folder.iterdir())
    proc = run_cli("report", str(bad_json))
    assert proc.returncode == 1 and len(proc.stderr.splitlines()) == 1
    assert "Traceback" not in proc.stderr and not (bad_json / "report.md").exists()


def test_other_controller_folders_are_found(tmp_path):
    run = make_run_dir(tmp_path / "run")
    (run / "ctc_ff").mkdir()
    for file in ("signals.csv", "summary.json"):
        (run / "ctc_ff" / file).write_bytes((run / "ctc" / file).read_bytes())
    (run / "notes").mkdir()  # no result files: ignored
    _, results, summaries = load_run(run)
    assert list(results) == ["rmpct", "ctc", "ctc_ff"] and list(summaries) == list(results)


def test_results_of_two_runs_in_one_folder_are_refused_naming_both_sides(tmp_path):
    """A shorter re-run of one controller beside an earlier run's others was reported beside them, unremarked."""
    run = make_run_dir(tmp_path / "run")
    for name, run_id, stop_time in (("rmpct", "B", 0.5), ("ctc", "A", 1.5)):
        summary = json.loads((run / name / "summary.json").read_text())
        summary["settings"].update(run_id=run_id, stop_time=stop_time)  # a variant may have its own stop time
        (run / name / "summary.json").write_text(json.dumps(summary))
    before = snapshot(run)
    with pytest.raises(ReportError, match=r"are of 2 runs \(rmpct: run B; ctc: run A\)"):
        write_report(run)
    assert snapshot(run) == before
    summary = json.loads((run / "rmpct" / "summary.json").read_text())
    summary["settings"]["run_id"] = "A"  # one run, its variants' stop times apart: reported
    (run / "rmpct" / "summary.json").write_text(json.dumps(summary))
    write_report(run)


def test_section_of_a_set_with_non_unit_rows():
    import numpy as np

    from analysis.figures.set_views import projection_2d, section_2d
    from fmus.runtime.design_data import HalfSpaces

    # 3-D box |z_i| <= 1 written with rows scaled by 5 and a row that does not involve dims (0, 1).
    H = 5.0 * np.vstack([np.eye(3), -np.eye(3)])
    box = HalfSpaces(H, 5.0 * np.ones(6))
    vertices = section_2d(box, (0, 1), np.array([0.0, 0.0, 0.5]))
    assert vertices is not None and len(vertices) == 4
    assert np.allclose(np.sort(np.abs(vertices).ravel()), 1.0)
    assert section_2d(box, (0, 1), np.array([0.0, 0.0, 2.0])) is None  # empty section
    hull = projection_2d(box, (0, 2))
    assert hull is not None and np.allclose(np.max(np.abs(hull), axis=0), 1.0, atol=1e-6)
