"""The arm animation on synthetic runs of the real robot: frames, size, the marks, the report and the command line.

The synthetic runs (:func:`tests.analysis.synthetic_result`) get joint angles from the
project's inverse kinematics of their true TCP, and the synthetic design the real robot's
parameters, so the five-bar drawn closes on the recorded TCP.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from matplotlib.colors import to_rgb
from PIL import Image

from analysis import signals as sig
from analysis.figures import animation, arm_scene
from analysis.figures.styles import variant_style
from analysis.metrics import summarise_run, write_summary_json
from analysis.report import load_run, write_report
from fmus.runtime.design_data import design_from_dict
from fmus.runtime.robot.kinematics import inverse_kinematics
from fmus.runtime.robot.parameters import REAL
from orchestrator.results import write_csv

from . import replace_column, synthetic_design_dict, synthetic_result

ROOT = Path(__file__).resolve().parents[2]
ROWS = 151  # 1.5 s at 10 ms: 22 frames


def robot_design_dict() -> dict:
    """The synthetic design with the real robot's parameters (what design.json of a build has)."""
    return {**synthetic_design_dict(), "real": REAL.as_dict(), "assembly_mode": 1}


def robot_result(offset=(0.002, 0.0), **kwargs):
    """A synthetic run whose joint angles place the real robot's TCP at its true position."""
    result = synthetic_result(n=ROWS, offset=offset, **kwargs)
    q = np.array([inverse_kinematics(REAL, x, y) for x, y in zip(result.column(sig.TRUE_X), result.column(sig.TRUE_Y))])
    return replace_column(replace_column(result, sig.Q1, q[:, 0]), sig.Q2, q[:, 1])


def with_fault(result, at: float):
    """The run with a sensor fault detected at ``at`` and the controlled stop braking from there."""
    after = result.time >= at - 1e-9
    for name, values in ((sig.FAULT_TIME, np.where(after, at, -1.0)), (sig.STOPPING, after.astype(float)),
                         (sig.STOP_TIME, np.where(after, at, -1.0))):
        if name not in result:
            result = type(result)(result.time, [*result.names, name], np.column_stack([result.values, values]))
        else:
            result = replace_column(result, name, values)
    return result


def colour_pixels(image: Image.Image, colour: str) -> int:
    """How many pixels of ``image`` have exactly the colour (the palette holds the scene's colours exactly)."""
    rgb = np.asarray(image.convert("RGB"))
    return int(np.count_nonzero(np.all(rgb == np.round(255 * np.array(to_rgb(colour))).astype(int), axis=2)))


def gif_frames(path: Path) -> tuple[list[Image.Image], list[int], tuple[int, int]]:
    with Image.open(path) as gif:
        frames, durations = [], []
        for k in range(gif.n_frames):
            gif.seek(k)
            frames.append(gif.convert("RGB"))
            durations.append(gif.info["duration"])
        return frames, durations, gif.size


def expected_size(panels: int) -> tuple[int, int]:
    return (round(animation.PANEL_SIZE[0] * panels * animation.DPI), round(animation.PANEL_SIZE[1] * animation.DPI))


@pytest.fixture(scope="module")
def robot_run(tmp_path_factory) -> Path:
    """A run folder: the design with the real robot, rmpct (faultless) and ctc (a fault detected at 0.8 s)."""
    folder = tmp_path_factory.mktemp("robot") / "run"
    folder.mkdir(parents=True)
    (folder / "design.json").write_text(json.dumps(robot_design_dict()))
    design = design_from_dict(robot_design_dict())
    for name, result in (("rmpct", robot_result()), ("ctc", with_fault(robot_result((0.004, 0.0), mpc=False), 0.8))):
        (folder / name).mkdir()
        write_csv(result, folder / name / "signals.csv")
        write_summary_json(summarise_run(result, design, controller=name, settings={}), folder / name / "summary.json")
    return folder


def test_frames_are_every_70_ms_of_simulated_time_at_most_15_a_second(robot_run):
    _, results, _ = load_run(robot_run)
    times = animation.frame_times([results["rmpct"]])
    assert len(times) == 22 and times[0] == 0.0 and times[-1] == pytest.approx(1.47)
    assert 1.0 / animation.FRAME_PERIOD <= 15.0
    rows = animation.frame_rows(results["rmpct"], times)
    assert list(rows[:3]) == [0, 7, 14] and rows[-1] == 147
    assert list(animation.frame_rows(results["rmpct"], np.array([-1.0, 99.0]))) == [0, ROWS - 1]


def test_the_gif_has_a_frame_per_frame_time_the_panel_size_and_plays_in_real_time(robot_run, tmp_path):
    design, results, summaries = load_run(robot_run)
    made = animation.animate_arm(tmp_path / "arm.gif", design, results, summaries=summaries)
    frames, durations, size = gif_frames(made.path)
    assert made.variants == ("rmpct",) and made.frames == len(frames) == 22
    assert size == made.size == expected_size(1)
    assert durations == [70] * 21 + [1500] and made.duration_s == pytest.approx(21 * 0.07 + 1.5)
    first, last = frames[0], frames[-1]
    assert colour_pixels(last, arm_scene.LINK_COLORS[0]) > 200  # the proximal links
    assert colour_pixels(last, variant_style("rmpct").color) > colour_pixels(first, variant_style("rmpct").color)
    assert colour_pixels(first, "white") > 0.5 * size[0] * size[1]  # white paper, not a near-white
    assert list(tmp_path.iterdir()) == [made.path]  # written atomically: no temporary left


def test_side_by_side_and_the_fault_marked_when_it_happens(robot_run, tmp_path):
    design, results, summaries = load_run(robot_run)
    made = animation.animate_arm(tmp_path / "two.gif", design, results, ["rmpct", "ctc"], summaries)
    frames, _, size = gif_frames(made.path)
    assert size == expected_size(2) and made.variants == ("rmpct", "ctc")
    red = [colour_pixels(frame, "tab:red") for frame in frames]  # the legend's fault mark is red in every frame
    fault_frame = int(np.ceil(0.8 / animation.FRAME_PERIOD))  # the first frame at or after 0.8 s
    assert len(set(red[:fault_frame])) == 1 and red[fault_frame] > red[0] + 20 and red[-1] == red[fault_frame]


def test_the_event_text_says_fault_and_stop_from_their_rows(robot_run):
    _, results, _ = load_run(robot_run)
    fig = animation.plt.figure()
    try:
        axes = tuple(fig.add_subplot(3, 1, k) for k in (1, 2, 3))
        panel = arm_scene.ArmPanel(axes, "ctc", results["ctc"], REAL, design_from_dict(robot_design_dict()),
                                   ((-1, 1), (-0.5, 1.3)))
        assert panel.status_text(79, 0.79) == ""
        assert panel.status_text(80, 0.80) == "sensor fault detected at 0.80 s\ncontrolled stop from 0.80 s: braking"
        assert panel.update(79, 0.79) is False and panel.update(80, 0.80) is True and panel.update(81, 0.81) is False
        assert panel.fault_mark.get_visible() and panel.fault_mark in panel.artists()
    finally:
        animation.plt.close(fig)


def test_what_cannot_be_animated_is_said_in_one_sentence(robot_run, tmp_path):
    design, results, _ = load_run(robot_run)
    assert animation.animation_problem(design, results, ["rmpct"]) is None
    assert "no run of the variant(s) rmpc" in animation.animation_problem(design, results, ["rmpc"])
    no_robot = design_from_dict(synthetic_design_dict())
    assert "geometry is unknown" in animation.animation_problem(no_robot, results, ["rmpct"])
    run = results["rmpct"]
    keep = [i for i, n in enumerate(run.names) if n != sig.Q1]
    no_angles = {"rmpct": type(run)(run.time, [run.names[i] for i in keep], run.values[:, keep])}
    assert "lacks the column(s) plant.q1" in animation.animation_problem(design, no_angles, ["rmpct"])
    with pytest.raises(animation.AnimationError, match="cannot animate"):
        animation.animate_arm(tmp_path / "x.gif", no_robot, results)
    assert not (tmp_path / "x.gif").exists()


def test_an_mp4_without_ffmpeg_is_refused_before_drawing(robot_run, tmp_path, monkeypatch):
    design, results, _ = load_run(robot_run)
    monkeypatch.setattr(animation.shutil, "which", lambda name: None)
    with pytest.raises(animation.AnimationError, match="needs ffmpeg on PATH"):
        animation.animate_arm(tmp_path / "arm.mp4", design, results)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.skipif(animation.shutil.which("ffmpeg") is None, reason="ffmpeg is not on PATH")
def test_an_mp4_with_ffmpeg_holds_every_frame(robot_run, tmp_path):
    design, results, _ = load_run(robot_run)
    made = animation.animate_arm(tmp_path / "arm.mp4", design, results)
    probe = subprocess.run(["ffprobe", "-v", "error", "-count_frames", "-show_entries", "stream=nb_read_frames,width",
                            "-of", "csv=p=0", str(made.path)], capture_output=True, text=True, check=True)
    width, count = (int(v) for v in probe.stdout.strip().split(","))
    assert width == expected_size(1)[0] and count == 21 + round(animation.HOLD_LAST / animation.FRAME_PERIOD)


def test_the_report_shows_the_animation_of_the_headline_variant(robot_run):
    write_report(robot_run)
    text = (robot_run / "report.md").read_text()
    assert "## The arm in motion" in text and "![The arm in motion (RMPC-T)](arm.gif)" in text
    assert gif_frames(robot_run / "arm.gif")[2] == expected_size(1)


def test_the_command_line_animates_variants_side_by_side(robot_run, tmp_path):
    out = tmp_path / "side.gif"
    proc = subprocess.run([sys.executable, "-m", "analysis", "animate", str(robot_run), "--variant", "rmpct",
                           "--variant", "ctc", "--out", str(out)], cwd=ROOT, capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.splitlines() == [str(out), f"22 frames, {expected_size(2)[0]}x{expected_size(2)[1]} px, "
                                        "plays 2.97 s (rmpct, ctc)"]
    bad = subprocess.run([sys.executable, "-m", "analysis", "animate", str(robot_run), "--variant", "nope"],
                         cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert bad.returncode == 1 and bad.stderr.startswith("error: cannot animate: no run of the variant(s) nope")
    assert len(bad.stderr.splitlines()) == 1
