"""The figure of a campaign's worst sample: its path, and the quantity that violated against its bound.

A sample is worst by its violations (:func:`analysis.campaign.worst_sample`): rows with the
true state outside X (its position part: the workspace; its speed part: |vx|, |vy|) or a
torque over τ_max. :func:`plot_worst_sample` draws the re-run sample's XY path beside the
three quantities over time, each against its bound: the true TCP's excess over X's position
rows, |vx| and |vy| against X's speed bounds, |τ1| and |τ2| against τ_max. The rows that
violate are marked, and each panel's title says whether (how many rows, by how much) — the
figure shows what ``campaign.csv`` only counts.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from fmus.runtime.design_data import ControllerDesign, HalfSpaces
from orchestrator.results import SimulationResult

from .. import guarantees, metrics
from .. import signals as sig
from ..samples import stack_columns
from .plots import PathTube, draw_path_view, legend_outside, plt, save_figure
from .styles import variant_style
from .time_plots import speed_bounds

__all__ = ["plot_worst_sample", "position_excess"]

_VIOLATION = "tab:red"


def position_excess(X: HalfSpaces, result: SimulationResult) -> np.ndarray:
    """The true TCP's excess over X's rows on the position, per row [m]: > 0 outside the workspace.

    Parameters
    ----------
    X : HalfSpaces
        The state set over [x, y, vx, vy].
    result : SimulationResult
        The run.

    Returns
    -------
    np.ndarray
        max(H_p z − h_p) over the rows of X with a position coefficient (rows without one:
        the speed bounds, :func:`analysis.figures.time_plots.speed_bounds`).
    """
    position_rows = np.any(np.abs(X.H[:, :2]) > 0.0, axis=1)
    part = HalfSpaces(X.H[position_rows], X.h[position_rows])
    return metrics.row_violations(part, stack_columns(result, sig.TRUE_STATE))


def _status(ax: Any, name: str, over: np.ndarray, excess: np.ndarray, unit: str, scale: float) -> None:
    """The panel's title: the quantity, and whether it violated its bound (rows, largest excess)."""
    rows = int(np.count_nonzero(over))
    if rows:
        worst = float(np.max(excess[over], initial=-np.inf))
        ax.set_title(f"{name}: VIOLATED in {rows} row(s), by up to {scale * worst:.3g} {unit}",
                     color=_VIOLATION, fontsize=10, fontweight="bold")
    else:
        ax.set_title(f"{name}: within its bound", fontsize=10)


def _magnitudes(ax: Any, time: np.ndarray, values: np.ndarray, names: tuple[str, str], bounds: list[float],
                variant: str) -> np.ndarray:
    """|component| of two columns in the variant's colour (the second lighter), their bounds; rows over."""
    style = variant_style(variant)
    over = np.zeros(len(time), dtype=bool)
    for k, (label, bound) in enumerate(zip(names, bounds)):
        magnitude = np.abs(values[:, k])
        ax.plot(time, magnitude, **style.line(lw=1.1 if k == 0 else 0.9, alpha=1.0 if k == 0 else 0.5,
                                              label=f"|{label}|"))
        ax.axhline(bound, color="k", ls="-" if k == 0 else "--", lw=0.9, label=f"bound of |{label}|: {bound:.3g}")
        bad = ~(magnitude <= bound + metrics.TOL)
        ax.plot(time[bad], magnitude[bad], "x", color=_VIOLATION, ms=4, label=None)
        over |= bad
    return over


def plot_worst_sample(result: SimulationResult, design: ControllerDesign, variant: str, sample_id: int,
                      path: str | os.PathLike) -> Path:
    """The worst sample's XY path and its position, speed and torque against their bounds.

    Parameters
    ----------
    result : SimulationResult
        The sample, re-run (:func:`orchestrator.campaigns.sweep.rerun_sample`).
    design : ControllerDesign
        The design (its view for the run's loop delay is used).
    variant : str
        The controller variant (its style, :mod:`analysis.figures.styles`).
    sample_id : int
        The sample's id in the campaign (the title).
    path : path-like
        The PNG file.

    Returns
    -------
    Path
        ``path``, written.
    """
    design = guarantees.design_for_run(design, result)
    X = design.sets["X"]
    fig = plt.figure(figsize=(15, 7.5))
    grid = fig.add_gridspec(3, 2, width_ratios=(1.0, 1.25))
    ax = fig.add_subplot(grid[:, 0])
    draw_path_view(ax, {variant: result}, [variant], design, PathTube({variant: result}, [variant], design, 80),
                   labels={variant: f"{sig.label(variant)} (true TCP)"})
    excess = position_excess(X, result)
    outside = excess > metrics.TOL
    ax.plot(result.column(sig.TRUE_X)[outside], result.column(sig.TRUE_Y)[outside], "x", color=_VIOLATION, ms=5,
            label="outside X (any part)" if np.any(metrics.row_violations(
                X, stack_columns(result, sig.TRUE_STATE)) > metrics.TOL) else None)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.autoscale_view()
    ax.grid(True, alpha=0.3)
    ax.set_title(f"{sig.label(variant)}, worst sample {sample_id}: TCP path (sets at v = 0)")
    legend_outside(ax, "below", ncol=2)
    t = result.time
    px = fig.add_subplot(grid[0, 1])
    px.plot(t, 1e3 * excess, **variant_style(variant).line(lw=1.1, label="true TCP's excess over X's edges"))
    px.axhline(0.0, color="k", lw=0.9, label="bound: 0 (on the edge of the workspace)")
    px.plot(t[outside], 1e3 * excess[outside], "x", color=_VIOLATION, ms=4)
    px.set_ylabel("excess [mm]\n(< 0: inside)")
    _status(px, "position", outside, excess, "mm", 1e3)
    vx = fig.add_subplot(grid[1, 1], sharex=px)
    vx_bound, vy_bound = (lines[0][0] if lines else np.inf for lines in speed_bounds(design))
    over = _magnitudes(vx, t, stack_columns(result, (sig.TRUE_VX, sig.TRUE_VY)), ("vx", "vy"),
                       [vx_bound, vy_bound], variant)
    speed_excess = np.max(np.abs(stack_columns(result, (sig.TRUE_VX, sig.TRUE_VY))) - [vx_bound, vy_bound], axis=1)
    vx.set_ylabel("true TCP speed\ncomponent [m/s]")
    _status(vx, "speed (X's bounds)", over, speed_excess, "m/s", 1.0)
    tx = fig.add_subplot(grid[2, 1], sharex=px)
    over = _magnitudes(tx, t, stack_columns(result, sig.TAUS), ("τ1", "τ2"), [design.tau_max] * 2, variant)
    _status(tx, "torque (τ_max)", over, np.max(np.abs(stack_columns(result, sig.TAUS)), axis=1) - design.tau_max,
            "N·m", 1.0)
    tx.set_ylabel("torque [N·m]")
    tx.set_xlabel("t [s]")
    for panel in (px, vx, tx):
        panel.grid(True, alpha=0.3)
        legend_outside(panel)
    return save_figure(fig, path)
