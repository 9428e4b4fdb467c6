"""The examples run as a user runs them (``python examples/NAME.py``), each on the session's FMUs."""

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
