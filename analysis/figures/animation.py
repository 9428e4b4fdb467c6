"""The arm in motion: an animated GIF (or MP4) of recorded runs, drawn with blitting.

:func:`animate_arm` draws the five-bar of one run, or of several side by side
(:mod:`analysis.figures.arm_scene`: bases, proximal and distal links from ``plant.q1/q2``, the TCP
and its trail, X and X̄, the reference, the estimate beside the truth, the sensor fault and
the controlled stop when they happen). The figure is drawn once; each frame restores that
background and draws only the moving artists on it (blitting), so a frame costs a few
milliseconds. Frames are :data:`FRAME_PERIOD` of simulated time apart (at most 15 a
simulated second; 70 ms is a whole number of a GIF's centiseconds, so the GIF plays in real
time), the last is held :data:`HOLD_LAST` seconds.

A file name ending in ``.mp4`` is encoded by ``ffmpeg`` (it must be on ``PATH``); any other
is a GIF written with Pillow (a dependency of matplotlib) on one palette for every frame.
The report draws :data:`ANIMATION_FILE` of the headline variant (:func:`default_variants`);
``python -m analysis animate DIR`` any variants.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.colors import to_rgb
from PIL import Image

from fmus.runtime.design_data import ControllerDesign, DesignFileError
from fmus.runtime.robot.parameters import GEOMETRY_NAMES, RobotParameters
from orchestrator.files import write_atomic
from orchestrator.results import SimulationResult

from .. import guarantees
from .. import signals as sig
from ..errors import AnalysisError
from .arm_scene import ArmPanel, arm_limits, legend_handles, scene_colours
from .plots import controller_order, plt, workspace_polygon

__all__ = ["ANIMATION_FILE", "DPI", "FRAME_PERIOD", "HOLD_LAST", "Animation", "AnimationError", "animate_arm",
           "animation_problem", "default_variants", "frame_rows", "frame_times", "robot_geometry"]

#: The animation of a run report.
ANIMATION_FILE = "arm.gif"
#: Simulated time between frames [s]: ≤ 1/15 s and a whole number of centiseconds.
FRAME_PERIOD = 0.07
#: How long the last frame is shown [s].
HOLD_LAST = 1.5
#: Pixels per inch of the frames.
DPI = 80
#: The size of one variant's panel [in].
PANEL_SIZE = (8.0, 5.0)
_PALETTE_COLOURS = 48
_NEAR = 12  # palette colours closer than this (per channel, of 255) to an exact colour are dropped


class AnimationError(AnalysisError, ValueError):
    """The runs cannot be animated (a variant, the joint angles or the robot's geometry missing; no ffmpeg)."""


@dataclass(frozen=True)
class Animation:
    """What :func:`animate_arm` wrote.

    Attributes
    ----------
    path : Path
        The file.
    frames : int
        The number of frames.
    size : (int, int)
        Width and height [px].
    duration_s : float
        How long it plays [s] (the last frame's hold included).
    variants : tuple of str
        The runs drawn, left to right.
    """

    path: Path
    frames: int
    size: tuple[int, int]
    duration_s: float
    variants: tuple[str, ...]


def default_variants(results: Mapping[str, Any]) -> list[str]:
    """The headline variant: RMPC-T (:data:`analysis.signals.REFERENCE_CONTROLLER`), else the first in report order.

    Parameters
    ----------
    results : mapping
        The runs by variant name.

    Returns
    -------
    list of str
        One name (none without runs).
    """
    if sig.REFERENCE_CONTROLLER in results:
        return [sig.REFERENCE_CONTROLLER]
    return controller_order(list(results))[:1]


def robot_geometry(design: ControllerDesign, summary: Mapping[str, Any] | None = None) -> RobotParameters:
    """The real robot of a run: the design's ``real`` parameters, with the plant's geometry a scenario set.

    Parameters
    ----------
    design : ControllerDesign
        Its ``real`` table (:meth:`~fmus.runtime.design_data.ControllerDesign.robot_parameters`).
    summary : mapping, optional
        The run's summary: ``settings.parameters.plant`` overrides base joints and link lengths.

    Returns
    -------
    RobotParameters

    Raises
    ------
    DesignFileError
        If the design has no valid ``real`` table.
    """
    real = design.robot_parameters("real")
    plant = (((summary or {}).get("settings") or {}).get("parameters") or {}).get("plant") or {}
    return real.with_values(**{k: float(plant[k]) for k in GEOMETRY_NAMES if isinstance(plant.get(k), (int, float))})


def animation_problem(design: ControllerDesign, results: Mapping[str, SimulationResult],
                      variants: Sequence[str]) -> str | None:
    """Why the variants of these runs cannot be animated; None if they can.

    Parameters
    ----------
    design : ControllerDesign
        The runs' design (its real robot).
    results : mapping of str to SimulationResult
        The runs.
    variants : sequence of str
        The runs to draw.

    Returns
    -------
    str or None
    """
    if not variants:
        return "no run to animate"
    unknown = [v for v in variants if v not in results]
    if unknown:
        return f"no run of the variant(s) {', '.join(unknown)} (runs: {', '.join(results)})"
    for name in variants:
        missing = [c for c in (sig.Q1, sig.Q2, *sig.TRUE_POSITION, *sig.REF_POSITION) if c not in results[name]]
        if missing:
            return f"the run {name} lacks the column(s) {', '.join(missing)}"
        if len(results[name]) == 0:
            return f"the run {name} has no rows"
    try:
        design.robot_parameters("real")
    except DesignFileError as exc:
        return f"the robot's geometry is unknown: {exc}"
    return None


def frame_times(results: Sequence[SimulationResult]) -> np.ndarray:
    """The frames' times: every :data:`FRAME_PERIOD` from the first run's start to the last run's end.

    Parameters
    ----------
    results : sequence of SimulationResult
        The runs drawn (at least one row each).

    Returns
    -------
    np.ndarray
        ``t0 + k FRAME_PERIOD`` for k = 0 … ⌊(t_end − t0) / FRAME_PERIOD⌋.
    """
    start = min(float(r.time[0]) for r in results)
    end = max(float(r.time[-1]) for r in results)
    return start + FRAME_PERIOD * np.arange(int(np.floor((end - start) / FRAME_PERIOD + 1e-9)) + 1)


def frame_rows(result: SimulationResult, times: np.ndarray) -> np.ndarray:
    """For each frame time, the run's last row at or before it (its first row before its start).

    Parameters
    ----------
    result : SimulationResult
        A run.
    times : np.ndarray
        The frames' times [s].

    Returns
    -------
    np.ndarray
        Row indices.
    """
    tolerance = 1e-9 * max(1.0, float(np.max(np.abs(result.time))))
    return np.clip(np.searchsorted(result.time, np.asarray(times) + tolerance, side="right") - 1, 0, len(result) - 1)


class _Scene:
    """The figure of the panels and a time bar, its background and the frames drawn on it."""

    def __init__(self, design: ControllerDesign, results: Mapping[str, SimulationResult], variants: Sequence[str],
                 summaries: Mapping[str, Mapping[str, Any]], times: np.ndarray) -> None:
        geometry = {n: robot_geometry(design, summaries.get(n)) for n in variants}
        self.colours = scene_colours(variants)
        limits = arm_limits({n: (results[n], geometry[n]) for n in variants}, workspace_polygon(design))
        n = len(variants)
        self.fig = plt.figure(figsize=(PANEL_SIZE[0] * n, PANEL_SIZE[1]), dpi=DPI)
        grid = self.fig.add_gridspec(4, 2 * n, width_ratios=[2.3, 1.0] * n, height_ratios=(1.0, 0.6, 0.1, 0.07),
                                     left=0.07 / n, right=1.0 - 0.035 / n, bottom=0.08, top=0.95, wspace=0.3,
                                     hspace=0.3)
        self.panels = []
        for i, name in enumerate(variants):
            panel_design = guarantees.design_for_run(design, results[name])
            axes = (self.fig.add_subplot(grid[:2, 2 * i]), self.fig.add_subplot(grid[0, 2 * i + 1]),
                    self.fig.add_subplot(grid[1, 2 * i + 1]))
            self.panels.append(ArmPanel(axes, name, results[name], geometry[name], panel_design, limits))
        legend = self.fig.add_subplot(grid[2, :])
        legend.axis("off")
        legend.legend(handles=legend_handles(), loc="center", ncol=5 * n, fontsize=7, frameon=False,
                      columnspacing=1.2, handlelength=1.8)
        clock = self.fig.add_subplot(grid[3, :])
        clock.set_xlim(float(times[0]), float(times[-1]) + 1e-9)
        clock.set_ylim(0.0, 1.0)
        clock.set_yticks([])
        clock.tick_params(labelsize=7, length=2, pad=1)
        clock.set_xlabel("simulated time t [s]", fontsize=7, labelpad=1)
        self.clock = clock.plot([], [], color="0.35", lw=6, solid_capstyle="butt", animated=True)[0]
        self.canvas = self.fig.canvas
        self.start = float(times[0])
        self.base: Any = None  # the static figure, drawn once
        self.background: Any = None  # with the event texts
        width, height = self.canvas.get_width_height()
        self.size = (int(width), int(height))

    def frame(self, rows: Sequence[int], t: float) -> Image.Image:
        """The frame at time ``t`` (each panel at its row), as an RGB image.

        The static figure is drawn once. The event texts change a few times a run: then they
        are drawn on it once and that is the background the moving artists are drawn on.
        """
        changed = [panel.update(int(k), t) for panel, k in zip(self.panels, rows)]
        if self.base is None:
            self.canvas.draw()
            self.base = self.canvas.copy_from_bbox(self.fig.bbox)
        if self.background is None or any(changed):
            self.canvas.restore_region(self.base)
            for panel in self.panels:
                self.fig.draw_artist(panel.status)
            self.background = self.canvas.copy_from_bbox(self.fig.bbox)
        else:
            self.canvas.restore_region(self.background)
        self.clock.set_data([self.start, t], [0.5, 0.5])
        for artist in [self.clock] + [a for panel in self.panels for a in panel.artists()]:
            self.fig.draw_artist(artist)
        return Image.frombuffer("RGBA", self.size, self.canvas.buffer_rgba(), "raw", "RGBA", 0, 1).convert("RGB")

    def close(self) -> None:
        """Close the figure."""
        plt.close(self.fig)


def _palette(probe: Image.Image, exact: Sequence[str]) -> Image.Image:
    """A palette image: the ``exact`` colours (white paper, black ink, the scene's own), then the probe's.

    A probe colour within :data:`_NEAR` of an exact one is left out: Pillow maps a pixel to a
    palette entry through a cache of coarse colour cells, which would paint the white paper
    in a near-white.
    """
    colours = list(dict.fromkeys(tuple(round(255 * c) for c in to_rgb(name)) for name in exact))
    found = probe.quantize(2 * _PALETTE_COLOURS, method=Image.Quantize.MEDIANCUT).getpalette() or []
    for i in range(0, len(found), 3):
        colour = tuple(found[i:i + 3])
        if len(colours) < _PALETTE_COLOURS and all(max(abs(a - b) for a, b in zip(colour, c)) > _NEAR
                                                   for c in colours):
            colours.append(colour)
    palette = Image.new("P", (1, 1))
    palette.putpalette([v for colour in colours for v in colour])
    return palette


def _write_gif(scene: _Scene, frames: Sequence[tuple[Sequence[int], float]], target: Path) -> None:
    """The frames as a GIF on one palette (the scene's colours and those of the last frame, where every mark is)."""
    palette = _palette(scene.frame(*frames[-1]), scene.colours)
    images = [scene.frame(rows, t).quantize(palette=palette, dither=Image.Dither.NONE) for rows, t in frames]
    durations = [round(1e3 * FRAME_PERIOD)] * (len(images) - 1) + [round(1e3 * HOLD_LAST)]
    images[0].save(target, format="GIF", save_all=True, append_images=images[1:], duration=durations, loop=0)


def _write_mp4(scene: _Scene, frames: Sequence[tuple[Sequence[int], float]], target: Path, ffmpeg: str) -> None:
    """The frames as an H.264 MP4 through ``ffmpeg`` (raw RGB on its standard input; the last frame held)."""
    width, height = scene.size
    held = max(1, round(HOLD_LAST / FRAME_PERIOD))
    command = [ffmpeg, "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgb24", "-s", f"{width}x{height}",
               "-framerate", f"1000/{round(1e3 * FRAME_PERIOD)}", "-i", "-", "-an", "-vf",
               "pad=ceil(iw/2)*2:ceil(ih/2)*2", "-c:v", "libx264", "-pix_fmt", "yuv420p", "-f", "mp4", str(target)]
    with subprocess.Popen(command, stdin=subprocess.PIPE, stderr=subprocess.PIPE) as proc:
        assert proc.stdin is not None
        try:
            for index, (rows, t) in enumerate(frames):
                data = scene.frame(rows, t).tobytes()
                for _ in range(held if index == len(frames) - 1 else 1):
                    proc.stdin.write(data)
            proc.stdin.close()
        except BrokenPipeError:
            pass
        errors = proc.stderr.read().decode(errors="replace") if proc.stderr is not None else ""
    if proc.returncode != 0:
        raise AnimationError(f"ffmpeg failed (exit status {proc.returncode}): {' '.join(errors.split())[:300]}")


def animate_arm(path: str | os.PathLike, design: ControllerDesign, results: Mapping[str, SimulationResult],
                variants: Sequence[str] | None = None,
                summaries: Mapping[str, Mapping[str, Any]] | None = None) -> Animation:
    """Write the animation of the arm of ``variants`` (side by side) to ``path``.

    Parameters
    ----------
    path : path-like
        The file: ``.mp4`` is encoded by ``ffmpeg``, anything else is a GIF; written atomically.
    design : ControllerDesign
        The runs' design: the real robot, X and X̄ (each run's view for its loop delay).
    results : mapping of str to SimulationResult
        The runs by variant name.
    variants : sequence of str, optional
        The runs drawn, left to right (default: :func:`default_variants`).
    summaries : mapping, optional
        The runs' summaries (a scenario's plant geometry: :func:`robot_geometry`).

    Returns
    -------
    Animation

    Raises
    ------
    AnimationError
        If the runs cannot be animated (:func:`animation_problem`), or an MP4 is asked for
        without ``ffmpeg`` on ``PATH`` or ``ffmpeg`` fails.
    """
    path = Path(path)
    variants = list(default_variants(results) if not variants else variants)
    problem = animation_problem(design, results, variants)
    if problem is not None:
        raise AnimationError(f"cannot animate: {problem}")
    ffmpeg = shutil.which("ffmpeg") if path.suffix.lower() == ".mp4" else None
    if path.suffix.lower() == ".mp4" and ffmpeg is None:
        raise AnimationError(f"{path.name}: an MP4 needs ffmpeg on PATH (none found); write a .gif instead")
    times = frame_times([results[n] for n in variants])
    rows = np.column_stack([frame_rows(results[n], times) for n in variants])
    frames = [(rows[j], float(t)) for j, t in enumerate(times)]
    scene = _Scene(design, results, variants, summaries or {}, times)
    try:
        if ffmpeg is not None:
            write_atomic(path, lambda target: _write_mp4(scene, frames, target, ffmpeg))
        else:
            write_atomic(path, lambda target: _write_gif(scene, frames, target))
    finally:
        scene.close()
    return Animation(path, len(frames), scene.size, FRAME_PERIOD * (len(frames) - 1) + HOLD_LAST, tuple(variants))
