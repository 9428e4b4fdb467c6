"""The second process of a campaign's worst-sample figures (robot_cosim.campaigns.worst_drawer).

The drawer's child draws every other job; the command draws the rest, and whatever the
child did not confirm (it died, drawing raised there). The cases are in drawer_cases.py, each
run in an interpreter of its own (a drawer forks only where one thread runs). With ``sweep``
the figures are the same bytes whichever process draws them.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from analysis.figures.workers import WORKERS_VARIABLE

ROOT = Path(__file__).resolve().parents[2]
CASES = ("child_draws_every_other_job", "dead_childs_rest_drawn_here", "failure_in_child_fails_here",
         "unused_child_ends_with_the_drawer", "no_child_where_threads_run")


def _run_case(case: str, folder: Path, **env: str) -> subprocess.CompletedProcess:
    """Run ``tests.system.drawer_cases.<case>(folder)`` in a fresh interpreter (one thread: it may fork)."""
    code = f"from tests.system.drawer_cases import {case}; {case}({str(folder)!r})"
    return subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120,
                          env={**os.environ, **env})


@pytest.fixture
def two_processes(monkeypatch):
    monkeypatch.delenv(WORKERS_VARIABLE, raising=False)
    if len(os.sched_getaffinity(0)) < 2:
        pytest.skip("one usable core: the drawer forks no child")


@pytest.mark.parametrize("case", CASES)
def test_the_drawer_in_a_process_of_its_own(case, tmp_path, two_processes):
    proc = _run_case(case, tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]


def test_with_one_figure_worker_everything_is_drawn_here(tmp_path):
    proc = _run_case("no_child_with_one_figure_worker", tmp_path, **{WORKERS_VARIABLE: "1"})
    assert proc.returncode == 0, proc.stderr[-3000:]


def test_the_sweeps_worst_figures_are_the_same_bytes_whoever_draws_them(project_fmus, tmp_path, two_processes):
    folders = {}
    for workers in ("2", "1"):
        out = tmp_path / f"figure-workers-{workers}"
        proc = subprocess.run(
            [sys.executable, "-m", "orchestrator", "sweep", "--no-build", "--fmu-dir", str(project_fmus),
             "--out", str(out), "--samples", "2", "--controller", "rmpct,ctc,ctc-nff", "--workers", "1",
             "--stop-time", "0.3", "--seed", "3"],
            cwd=ROOT, capture_output=True, text=True, timeout=180, env={**os.environ, WORKERS_VARIABLE: workers})
        assert proc.returncode == 0, proc.stderr[-3000:]
        folders[workers] = out
    for name in ("worst_rmpct.png", "worst_ctc.png", "worst_ctc-nff.png", "mse_distribution.png"):
        assert (folders["2"] / name).read_bytes() == (folders["1"] / name).read_bytes(), name
