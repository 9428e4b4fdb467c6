"""The time plots of a run: the position errors and their MSE (paper Fig. 3), torques and speeds.

Each controller variant's lines have its style (:mod:`analysis.figures.styles`) and the legends are
outside the data (:func:`analysis.figures.plots.legend_outside`). The errors are on a log axis: the
RMPC's 95 mm beside the others' few millimetres would squeeze them into the bottom of a
linear one.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.ticker import NullLocator

from fmus.runtime.design_data import ControllerDesign
from orchestrator.results import SimulationResult

from .. import guarantees, metrics
from .. import signals as sig
from .plots import controller_order, legend_outside, plt, save_figure
from .set_views import support_value
from .styles import variant_style

__all__ = ["ERROR_FLOOR_MM", "plot_errors", "plot_speed", "plot_torques", "speed_bounds"]

#: The smallest error the log axes show [mm] (1 µm; an error of 0, at the start, is drawn there).
ERROR_FLOOR_MM = 1e-3


def _log_bottom(values: Sequence[np.ndarray]) -> float:
    """The lower end of a log axis showing the values: the decade under their 1st percentile (≥ the floor)."""
    positive = np.concatenate([v[np.isfinite(v) & (v > ERROR_FLOOR_MM)] for v in values] or [np.zeros(0)])
    if not positive.size:
        return ERROR_FLOOR_MM
    return max(ERROR_FLOOR_MM, 10.0 ** np.floor(np.log10(np.percentile(positive, 1))))


def _mse_bars(bx: Any, names: Sequence[str], true_mse: Sequence[Any], est_mse: Sequence[Any]) -> None:
    """Two bars per controller (true TCP, estimate x̂) in its colour; a log axis when they span > 50×."""
    x = np.arange(len(names))
    colors = [variant_style(n).color for n in names]
    vals_t = np.array([v if v is not None else np.nan for v in true_mse], dtype=float)
    vals_e = np.array([v if v is not None else np.nan for v in est_mse], dtype=float)
    bars = [bx.bar(x - 0.2, vals_t, 0.4, label="true TCP", color=colors),
            bx.bar(x + 0.2, vals_e, 0.4, label="estimate x̂", color=colors, alpha=0.45, hatch="//")]
    for group in bars:
        bx.bar_label(group, fmt="%.2e", fontsize=7)
    finite = np.concatenate([vals_t, vals_e])
    finite = finite[np.isfinite(finite) & (finite > 0)]
    if finite.size and finite.max() / finite.min() > 50:
        bx.set_yscale("log")
        bx.yaxis.set_minor_locator(NullLocator())
        bx.set_ylim(top=4.0 * finite.max())  # room for the largest bar's label
    elif finite.size:
        bx.set_ylim(top=1.15 * finite.max())
    bx.set_xticks(x, [sig.label(n) for n in names])
    bx.set_ylabel("MSE [m²]")
    bx.set_title("mean squared position error")
    bx.grid(True, axis="y", alpha=0.3)
    legend_outside(bx)


def plot_errors(results: Mapping[str, SimulationResult], path: str | os.PathLike, *,
                summaries: Mapping[str, Mapping[str, Any]] | None = None) -> Path:
    """TCP position error over time (log axis), that of the estimate, and the MSE per controller (paper Fig. 3).

    The log axes start at the decade under the 1st percentile of the settled errors
    (t ≥ :data:`analysis.metrics.SETTLE_TIME`); smaller errors (the start at 0) are drawn at
    that floor (at least :data:`ERROR_FLOOR_MM`).

    Parameters
    ----------
    results : mapping of str to SimulationResult
        Controller name → run.
    path : path-like
        PNG to write.
    summaries : mapping, optional
        Controller name → summary; if given, the bars show its ``mse`` / ``mse_estimated``
        (which respect its ``skip_time_s``), otherwise the MSE over all rows.

    Returns
    -------
    Path
        ``path``.
    """
    names = controller_order(list(results))
    fig, (ax, ex, bx) = plt.subplots(3, 1, figsize=(10.5, 10), gridspec_kw={"height_ratios": [3, 3, 2]})
    true_mse, est_mse, drawn = [], [], {ax: [], ex: []}
    for name in names:
        res, style = results[name], variant_style(name)
        settled = res.time >= res.time[0] + metrics.SETTLE_TIME if len(res) else np.zeros(0, dtype=bool)
        e = 1e3 * np.linalg.norm(metrics.tracking_error(res), axis=1)
        ax.plot(res.time, np.maximum(e, ERROR_FLOOR_MM), **style.line(lw=1.0, label=sig.label(name)))
        drawn[ax].append(e[settled] if np.any(settled) else e)
        ee = None
        if all(n in res for n in sig.EST_POSITION):
            ee = 1e3 * np.linalg.norm(metrics.tracking_error(res, estimated=True), axis=1)
            ex.plot(res.time, np.maximum(ee, ERROR_FLOOR_MM), **style.line(lw=1.0, label=sig.label(name)))
            drawn[ex].append(ee[settled] if np.any(settled) else ee)
        s = (summaries or {}).get(name)
        if s is not None:
            true_mse.append(s.get("mse"))
            est_mse.append(s.get("mse_estimated"))
        else:
            true_mse.append(float(np.mean((e / 1e3) ** 2)))
            est_mse.append(float(np.mean((ee / 1e3) ** 2)) if ee is not None else None)
    skip = max((float(s.get("skip_time_s") or 0.0) for s in (summaries or {}).values()), default=0.0)
    for axes, ylabel, what in ((ax, "|p − r| [mm]", "true TCP p"),
                               (ex, "|x̂ − r| [mm]", "estimate x̂ (what the controller sees)")):
        if skip > 0.0:
            axes.axvline(skip, color="k", lw=0.8, ls=":", label=f"MSE from t = {skip:g} s")
        axes.set_yscale("log")
        axes.yaxis.set_minor_locator(NullLocator())  # a decade's minor ticks cost more to lay out than the lines
        axes.set_ylim(bottom=_log_bottom(drawn[axes]))
        axes.set_xlabel("t [s]")
        axes.set_ylabel(ylabel)
        axes.set_title(f"position error of the {what} (log axis)")
        axes.grid(True, alpha=0.3)
    legend_outside(ax)
    if ex.get_lines():
        legend_outside(ex)
    _mse_bars(bx, names, true_mse, est_mse)
    return save_figure(fig, path)


def _time_plot(results: Mapping[str, SimulationResult], columns: Sequence[str], ylabels: Sequence[str],
               bounds: Sequence[list[tuple[float, str, str]]], title: str, path: str | os.PathLike) -> Path:
    names = controller_order(list(results))
    fig, axes = plt.subplots(len(columns), 1, figsize=(10.5, 3.2 * len(columns)), sharex=True)
    for ax, column, ylabel, lines in zip(np.atleast_1d(axes), columns, ylabels, bounds):
        for name in names:
            res = results[name]
            if column in res:
                ax.plot(res.time, res.column(column), **variant_style(name).line(lw=1.0, label=sig.label(name)))
        for value, text, style in lines:
            ax.axhline(value, color="k" if style == "-" else "tab:gray", ls=style, lw=0.9, label=text)
            ax.axhline(-value, color="k" if style == "-" else "tab:gray", ls=style, lw=0.9)
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
        legend_outside(ax)
    np.atleast_1d(axes)[-1].set_xlabel("t [s]")
    np.atleast_1d(axes)[0].set_title(title)
    return save_figure(fig, path)


def plot_torques(results: Mapping[str, SimulationResult], design: ControllerDesign,
                 path: str | os.PathLike) -> Path:
    """Torque commands tau1, tau2 over time with the ±tau_max limits.

    Parameters
    ----------
    results : mapping of str to SimulationResult
        The runs by controller name; each needs the torque columns.
    design : ControllerDesign
        Its ``tau_max`` is drawn as the limit.
    path : path-like
        The PNG file.

    Returns
    -------
    Path
        The written figure (``path``).
    """
    limit = [(design.tau_max, f"±tau_max = {design.tau_max:g} N·m", "-")]
    return _time_plot(results, sig.TAUS, ["tau1 [N·m]", "tau2 [N·m]"], [limit, limit],
                      "actuator torques", path)


def speed_bounds(design: ControllerDesign) -> list[list[tuple[float, str, str]]]:
    """The bounds of |vx| and |vy| in X and X̄: per axis, ``(bound, legend text, line style)`` of each set.

    Parameters
    ----------
    design : ControllerDesign
        Supplies X and X̄ (bounds = their support functions along ±vx, ±vy).

    Returns
    -------
    list of list
        ``[vx bounds, vy bounds]``; a set unbounded along an axis has no entry.
    """
    bounds = []
    for axis, name in ((2, "vx"), (3, "vy")):
        lines = []
        for set_name, text, style in (("X", "X", "-"), ("Xbar", "X̄", "--")):
            e = np.eye(4)[axis]
            hi, lo = support_value(design.sets[set_name], e), support_value(design.sets[set_name], -e)
            if hi is not None and lo is not None:
                lines.append((max(hi, lo), f"{text}: |{name}| ≤ {max(hi, lo):.3g} m/s", style))
        bounds.append(lines)
    return bounds


def plot_speed(results: Mapping[str, SimulationResult], design: ControllerDesign,
               path: str | os.PathLike) -> Path:
    """True TCP velocity components with the bound of X and the tightened bound of X̄.

    Parameters
    ----------
    results : mapping of str to SimulationResult
        The runs by controller name, with the plant's true velocity columns.
    design : ControllerDesign
        Supplies X and X̄ (:func:`speed_bounds`; for the runs' loop delay).
    path : path-like
        Where the PNG goes.

    Returns
    -------
    Path
        ``path``, written.
    """
    design = guarantees.design_for_delay_of(design, results.values())
    return _time_plot(results, (sig.TRUE_VX, sig.TRUE_VY), ["vx [m/s]", "vy [m/s]"], speed_bounds(design),
                      "true TCP velocity", path)
