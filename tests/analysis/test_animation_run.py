"""The arm animation of a real run: ``python -m orchestrator run`` writes arm.gif, ``python -m analysis animate`` more.

One co-simulation of the stuck-encoder scenario (the fault acts at 2.37 s) with the project's
FMUs (:func:`tests.conftest.project_fmus`), cut at 2.65 s: the headline animation of the
report, its frames and size, and the five-bar it draws closing on the recorded TCP.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from analysis import signals as sig
from analysis.figures import animation
from analysis.report import load_run
from fmus.runtime.robot.kinematics import forward_kinematics

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[2]
STOP_TIME = 2.65  # rows at 0 .. 2.64 s: frames every 70 ms from 0 to 2.59 s
FRAMES = 38


@pytest.fixture(scope="module")
def stuck_run(project_fmus, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("stuck") / "results"
    scenario = ROOT / "robot_cosim" / "scenarios" / "stuck_encoder.toml"
    proc = subprocess.run([sys.executable, "-m", "orchestrator", "run", str(scenario), "--stop-time", str(STOP_TIME),
                           "--controller", "rmpct,ctc", "--out", str(out), "--fmu-dir", str(project_fmus),
                           "--no-build"], cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return out


def gif_facts(path: Path) -> tuple[int, tuple[int, int], list[int]]:
    with Image.open(path) as gif:
        durations = []
        for k in range(gif.n_frames):
            gif.seek(k)
            durations.append(gif.info["duration"])
        return gif.n_frames, gif.size, durations


def test_run_writes_the_headline_animation_and_the_report_shows_it(stuck_run):
    frames, size, durations = gif_facts(stuck_run / animation.ANIMATION_FILE)
    assert frames == FRAMES and durations == [70] * (FRAMES - 1) + [1500]
    assert size == (round(animation.PANEL_SIZE[0] * animation.DPI), round(animation.PANEL_SIZE[1] * animation.DPI))
    report = (stuck_run / "report.md").read_text()
    assert "## The arm in motion" in report and "![The arm in motion (RMPC-T)](arm.gif)" in report


def test_the_five_bar_drawn_from_the_joint_angles_closes_on_the_recorded_tcp(stuck_run):
    design, results, summaries = load_run(stuck_run)
    for name, result in results.items():
        geometry = animation.robot_geometry(design, summaries[name])
        q = np.column_stack([result.column(sig.Q1), result.column(sig.Q2)])
        drawn = np.array([forward_kinematics(geometry, q1, q2) for q1, q2 in q])
        truth = np.column_stack([result.column(sig.TRUE_X), result.column(sig.TRUE_Y)])
        assert np.max(np.abs(drawn - truth)) < 1e-9, name


def test_animate_draws_two_variants_side_by_side(stuck_run, tmp_path):
    out = tmp_path / "both.gif"
    proc = subprocess.run([sys.executable, "-m", "analysis", "animate", str(stuck_run), "-v", "rmpct", "-v", "ctc",
                           "-o", str(out)], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    frames, size, _ = gif_facts(out)
    assert frames == FRAMES and size == (2 * round(animation.PANEL_SIZE[0] * animation.DPI),
                                         round(animation.PANEL_SIZE[1] * animation.DPI))
    assert proc.stdout.splitlines()[0] == str(out) and "(rmpct, ctc)" in proc.stdout
