"""The figures of a run report, drawn by up to two processes at once.

:func:`render_figures` writes every figure of a report (:data:`FIGURE_FILES`,
:data:`STOP_FIGURE` when a run detected a sensor fault, and the animation of the arm
:data:`ANIMATION_FILE` when the runs can be animated: :func:`animated_variants`) into a folder. The figures come in
groups of about equal cost (:data:`GROUPS`, or :data:`GROUPS_SETS_KEPT` when the set figure
of the design is in the cache of :mod:`analysis.figures.cache` and costs a copy); the first
group is drawn by the calling process, each other group by a worker process forked from it
(the runs and the design are inherited, not sent), so that on two cores the report takes
about the time of its larger group.

The figures are the same, byte for byte, whichever process draws them (the same functions
on the same data, each file written atomically). The calling process draws the other groups
itself, one after the other, when no worker can be had: on one core, with
:data:`WORKERS_VARIABLE` ``= 1``, without ``fork`` (Windows), while the process runs other
threads (a fork copies their locks, not the threads), when the pool cannot start (no
semaphores in a sandbox), or for the group of a worker that died.
"""

from __future__ import annotations

import multiprocessing
import os
import threading
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from fmus.runtime.design_data import ControllerDesign
from orchestrator.results import SimulationResult

from ..errors import AnalysisError
from . import cache, plots, time_plots
from .animation import ANIMATION_FILE, animate_arm, animation_problem, default_variants
from .fault_plots import plot_stops

__all__ = ["ANIMATION_FILE", "FIGURE_FILES", "GROUPS", "GROUPS_SETS_KEPT", "STOP_FIGURE", "WORKERS_VARIABLE",
           "animated_variants", "figure_processes", "render_figures"]

#: The environment variable that caps the processes drawing a report's figures (``1``: the calling one only).
WORKERS_VARIABLE = "RMPCT_FIGURE_WORKERS"
#: The figures of every report, in report order.
FIGURE_FILES = ("paths.png", "sets.png", "errors.png", "torques.png", "speed.png")
#: The figure of the controlled stops, drawn when a run detected a sensor fault.
STOP_FIGURE = "stop.png"


@dataclass(frozen=True)
class _Run:
    """What the figures are drawn from: the design for the runs' loop delay, the runs, their summaries."""

    design: ControllerDesign
    results: Mapping[str, SimulationResult]
    summaries: Mapping[str, Mapping[str, Any]]
    sets_key: str  # the set figure's key in the figure cache


def _draw_sets(run: _Run, path: Path) -> Path:
    """The set figure: copied from the cache if it is there, else drawn (and kept)."""
    return cache.draw_or_reuse(path, run.sets_key, lambda target: plots.plot_sets(run.design, target))


def animated_variants(design: ControllerDesign, results: Mapping[str, SimulationResult]) -> list[str]:
    """The variants the report animates: the headline one (:func:`analysis.figures.animation.default_variants`).

    Parameters
    ----------
    design : ControllerDesign
        The runs' design (its real robot).
    results : mapping of str to SimulationResult
        The runs.

    Returns
    -------
    list of str
        Empty when they cannot be animated (:func:`analysis.figures.animation.animation_problem`:
        no joint angles recorded, no real robot in the design).
    """
    variants = default_variants(results)
    return variants if animation_problem(design, results, variants) is None else []


def _draw_animation(run: _Run, path: Path) -> Path | None:
    """The animation of the arm (None, nothing written, when the runs cannot be animated)."""
    variants = animated_variants(run.design, run.results)
    return animate_arm(path, run.design, run.results, variants, run.summaries).path if variants else None


_DRAW: dict[str, Callable[[_Run, Path], Path | None]] = {
    "paths.png": lambda run, path: plots.plot_paths(run.results, run.design, path),
    "sets.png": _draw_sets,
    "errors.png": lambda run, path: time_plots.plot_errors(run.results, path, summaries=run.summaries),
    "torques.png": lambda run, path: time_plots.plot_torques(run.results, run.design, path),
    "speed.png": lambda run, path: time_plots.plot_speed(run.results, run.design, path),
    STOP_FIGURE: lambda run, path: plot_stops(run.results, run.summaries, path),
    ANIMATION_FILE: _draw_animation,
}
#: The figures one process draws in a row: the set figures (they share Φ_K's projection,
#: :func:`analysis.figures.set_views.projection_2d`) and a time plot, then the other time plots and
#: the animation; about equal in cost.
GROUPS = (("sets.png", "paths.png", "speed.png"), ("errors.png", "torques.png", ANIMATION_FILE, STOP_FIGURE))
#: The groups when the set figure is a copy from the cache.
GROUPS_SETS_KEPT = (("sets.png", "paths.png", ANIMATION_FILE), ("errors.png", "torques.png", "speed.png", STOP_FIGURE))

_WORKER_RUN: _Run | None = None  # a worker's copy of the run, set when it starts


def figure_processes(groups: int = len(GROUPS)) -> int:
    """How many processes draw the figures: the usable cores, at most one per group.

    Parameters
    ----------
    groups : int
        The number of figure groups.

    Returns
    -------
    int
        At least 1; at most :data:`WORKERS_VARIABLE` when it is set.

    Raises
    ------
    AnalysisError
        If :data:`WORKERS_VARIABLE` is set to anything but a positive integer.
    """
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    cap = os.environ.get(WORKERS_VARIABLE, "").strip()
    if cap:
        if not cap.isdigit() or int(cap) < 1:
            raise AnalysisError(f"{WORKERS_VARIABLE} must be a positive integer, not {cap!r}")
        cores = min(cores, int(cap))
    return max(1, min(cores, groups))


def _draw_group(run: _Run, names: Sequence[str], folder: str) -> list[str]:
    """Draw the figures ``names`` into ``folder``; the paths of those written."""
    written = (_DRAW[name](run, Path(folder) / name) for name in names)
    return [str(path) for path in written if path is not None]


def _adopt_run(run: _Run) -> None:
    """Worker initializer: keep the run inherited from the parent process."""
    global _WORKER_RUN
    _WORKER_RUN = run


def _draw_group_in_worker(names: Sequence[str], folder: str) -> list[str]:
    """:func:`_draw_group` on the worker's run."""
    assert _WORKER_RUN is not None, "a figure worker draws only after its initializer ran"
    return _draw_group(_WORKER_RUN, names, folder)


def _start_workers(run: _Run, groups: Sequence[Sequence[str]], folder: str,
                   processes: int) -> tuple[ProcessPoolExecutor | None, list[Future | None]]:
    """Fork ``processes - 1`` workers and give them the groups after the first; no pool if none can start."""
    if (processes < 2 or "fork" not in multiprocessing.get_all_start_methods()
            or threading.active_count() > 1):
        return None, [None] * (len(groups) - 1)
    try:
        pool = ProcessPoolExecutor(max_workers=processes - 1, mp_context=multiprocessing.get_context("fork"),
                                   initializer=_adopt_run, initargs=(run,))
    except (OSError, ValueError, NotImplementedError):
        return None, [None] * (len(groups) - 1)
    futures: list[Future | None] = []
    for names in groups[1:]:
        try:
            futures.append(pool.submit(_draw_group_in_worker, tuple(names), folder))
        except (OSError, BrokenProcessPool, RuntimeError):
            futures.append(None)
    return pool, futures


def render_figures(folder: str | os.PathLike, design: ControllerDesign, results: Mapping[str, SimulationResult],
                   summaries: Mapping[str, Mapping[str, Any]], *, processes: int | None = None) -> list[Path]:
    """Draw every figure of a report into ``folder``.

    Parameters
    ----------
    folder : path-like
        An existing folder (the report's staging folder).
    design : ControllerDesign
        The design for the runs' loop delay
        (:func:`analysis.guarantees.design_for_delay_of`).
    results, summaries : mapping
        The runs and their summaries by controller name (:func:`analysis.report.load_run`).
    processes : int, optional
        How many processes draw, at most one per group (default: :func:`figure_processes`;
        a number given here is not capped by the cores or :data:`WORKERS_VARIABLE`).

    Returns
    -------
    list of Path
        The files written, in the order of their groups (``stop.png`` only when a run
        detected a fault, ``arm.gif`` only when the runs can be animated).

    Raises
    ------
    Exception
        Whatever drawing a figure raised, in whichever process it was drawn.
    """
    run = _Run(design, results, summaries, cache.figure_key("sets.png", design.sets, (plots.DPI,)))
    kept = cache.kept_file("sets.png", run.sets_key)
    groups, folder = GROUPS_SETS_KEPT if kept is not None and kept.is_file() else GROUPS, str(folder)
    count = figure_processes(len(groups)) if processes is None else max(1, min(int(processes), len(groups)))
    pool, futures = _start_workers(run, groups, folder, count)
    try:
        written = _draw_group(run, groups[0], folder)
        for names, future in zip(groups[1:], futures):
            try:
                drawn = future.result() if future is not None else None
            except BrokenProcessPool:  # the worker died (killed, out of memory): draw its group here
                drawn = None
            written += drawn if drawn is not None else _draw_group(run, names, folder)
    finally:
        if pool is not None:
            pool.shutdown(wait=True, cancel_futures=True)
    return [Path(p) for p in written]
