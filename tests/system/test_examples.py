"""The examples run as a user runs them (``python examples/NAME.py``), each on the session's FMUs."""

import json
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.conftest import cache_lock

ROOT = Path(__file__).resolve().parents[2]


def run_example(name: str, *args) -> subprocess.CompletedProcess:
    started = time.perf_counter()
    proc = subprocess.run([sys.executable, str(ROOT / "examples" / f"{name}.py"), *map(str, args)], cwd=ROOT,
                          capture_output=True, text=True, timeout=600)
    print(f"examples/{name}.py: {time.perf_counter() - started:.1f} s")
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return proc


def test_figure_eight(project_fmus, tmp_path):
    proc = run_example("figure_eight", "--out", tmp_path, "--fmu-dir", project_fmus)
    assert "RMPC-T: true-TCP MSE" in proc.stdout and (tmp_path / "results" / "report.md").is_file()
    assert (tmp_path / "scenario" / "figure_eight.toml").is_file()


def test_payload(payload_run, tmp_path):
    folder, _, _ = payload_run
    with cache_lock("payload"):  # it may build into the payload's folder, which xdist's workers share
        proc = run_example("payload", "--out", tmp_path, "--fmu-dir", folder)
    assert "(payload.toml)" in proc.stdout and "starts with m_c = 2.5 kg" in proc.stdout
    assert (tmp_path / "results" / "report.md").is_file()


@pytest.mark.parametrize("name, made", [("campaign", ["summary.json", "campaign.csv"]),
                                        ("export", ["ssp/rmpct.ssp", "results/report.md"])])
def test_campaign_and_export(project_fmus, tmp_path, name, made):
    run_example(name, "--out", tmp_path, "--fmu-dir", project_fmus)
    for path in made:
        assert (tmp_path / path).is_file(), path


def test_calibration_study():
    proc = run_example("calibration_study", "--seeds", "1")  # 9 calibrations, no FMUs
    rows = [line for line in proc.stdout.splitlines() if line.startswith("| ") and line[2].isdigit()]
    assert [tuple(row.split(" | ")[:2]) for row in rows] == [(f"| {s}", str(n)) for s in (5, 20, 100)
                                                             for n in (10, 30, 100)]
    error_max = [float(row.split(" | ")[2]) for row in rows]  # µm: grows with σ, shrinks with N
    assert error_max[0] < error_max[3] < error_max[6] and error_max[6] > error_max[8]
    assert error_max[8] < 1e3 and float(proc.stdout.split("max ")[1].split(" mm")[0]) > 10  # from ~10 mm before


def test_transient_floor(tmp_path):
    proc = run_example("transient_floor", "--horizon", "0.3", "--step", "0.002")  # a coarser problem, ~3 s
    floor = float(proc.stdout.split("true MSE: ")[1].split(" m²")[0])
    assert 1e-7 < floor < 1e-5 and "error left 0.0" in proc.stdout  # caught up within the horizon
    (tmp_path / "rmpct").mkdir()  # a result folder: each variant's summary.json, its true MSE printed beside
    (tmp_path / "rmpct" / "summary.json").write_text(json.dumps({"mse": 1e-3}))
    proc = run_example("transient_floor", "--horizon", "0.3", "--step", "0.002", "--results", tmp_path)
    row = next(line for line in proc.stdout.splitlines() if line.startswith("| rmpct |")).strip("| ").split(" | ")
    assert row[1] == "1.000e-03" and abs(float(row[2]) / (1e-3 / floor) - 1) < 1e-3
