"""Figures of a run (the paper's Figs. 2 and 3 and the constraint checks), as PNG files.

Every ``plot_*`` function draws with matplotlib's Agg backend, saves one PNG (written to a
temporary name in the target folder, then moved into place with ``os.replace``) and
returns its path. ``results`` maps a controller name (``rmpct``, ``rmpc``, ``ctc``, ...) to
its :class:`~orchestrator.results.SimulationResult`.

Sets are drawn as 2-D sections or projections of their H-representations
(:mod:`analysis.set_views`). Slices used: X and X̄ in the XY plane at v = 0 (the position part; X is a polygon × speed
box, so this is also the projection); X, X̄ in the x–vx plane at (y, vy) = (y_c, 0) and in
the y–vy plane at (x, vx) = (x_c, 0); Φ_K around 0 with the other axis at 0; Ω (over
[x, y, vx, vy, θx, θy]) in the x–vx plane at θ = θ_c, y = θ_c,y, vy = 0 (a steady state of
the y axis), and likewise for y–vy. θ_c = 0 if the origin lies in X̄'s position part,
otherwise the centre of X̄'s bounding box in XY (its Chebyshev centre if
that is outside; the workspace of the 5R robot does not contain y = 0,
so Ω's section at θ = 0 would be empty). A second Ω section is drawn at θ shifted by half
X̄'s half-width along the plotted axis.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Polygon as PolygonPatch  # noqa: E402

from fmus.design.polytope import Polytope  # noqa: E402
from fmus.runtime.control.design_data import ControllerDesign  # noqa: E402
from orchestrator.files import write_atomic  # noqa: E402
from orchestrator.results import SimulationResult  # noqa: E402

from . import guarantees, metrics  # noqa: E402
from . import signals as sig  # noqa: E402
from .set_views import projection_2d, section_2d, support_value, vertices_2d  # noqa: E402

__all__ = ["plot_paths", "plot_sets", "plot_errors", "plot_torques", "plot_speed",
           "section_2d", "projection_2d", "DPI"]

DPI = 120
_SET_STYLE = {"X": ("black", "-"), "Xbar": ("tab:gray", "--"), "Phi": ("tab:purple", "-"),
              "Omega": ("tab:green", "-"), "Omega2": ("tab:olive", ":"), "U": ("black", "-"),
              "Ubar": ("tab:red", "--")}


def controller_color(name: str, order: Sequence[str]) -> str:
    """The line colour of controller ``name`` among ``order`` (fixed for the shipped controllers)."""
    fixed = {"rmpct": "tab:blue", "rmpc": "tab:orange", "ctc": "tab:green"}
    if name in fixed:
        return fixed[name]
    extra = ["tab:red", "tab:purple", "tab:brown", "tab:pink", "tab:cyan", "tab:olive"]
    others = [n for n in order if n not in fixed]
    return extra[others.index(name) % len(extra)] if name in others else "tab:gray"


def controller_order(names: Sequence[str]) -> list[str]:
    """``names`` with the shipped controllers first, in report order (:data:`analysis.signals.CONTROLLERS`)."""
    return [n for n in sig.CONTROLLERS if n in names] + [n for n in names if n not in sig.CONTROLLERS]


def _scaled(vertices: np.ndarray | None, factors: tuple[float, float]) -> np.ndarray | None:
    """2-D vertices with each coordinate multiplied by its factor (m → mm: 1e3)."""
    return None if vertices is None else np.asarray(vertices) * np.asarray(factors)


def _draw(ax: Any, vertices: np.ndarray | None, label: str, style: str, fill: bool = False) -> None:
    if vertices is None:
        return
    color, ls = _SET_STYLE[style]
    ax.add_patch(PolygonPatch(vertices, closed=True, fill=fill, alpha=0.25 if fill else 1.0,
                              facecolor=color if fill else "none", edgecolor=color, ls=ls, lw=1.4,
                              label=label))
    ax.autoscale_view()


def save_figure(fig: Any, path: str | os.PathLike) -> Path:
    """Lay out ``fig``, write it atomically to ``path`` as PNG and close it.

    The tight layout is applied once; the figure then has no layout engine, so ``savefig``
    draws it once (with the placeholder engine ``tight_layout`` leaves, it would draw it a
    second time, without output, only to lay it out again).
    """
    try:
        fig.tight_layout()
        fig.set_layout_engine(None)
        return write_atomic(path, lambda tmp: fig.savefig(tmp, dpi=DPI, format="png"))
    finally:
        plt.close(fig)


def _workspace(design: ControllerDesign) -> np.ndarray | None:
    polygon = (design.raw.get("workspace") or {}).get("polygon")
    if polygon is not None and len(polygon) >= 3:
        return np.asarray(polygon, dtype=float)
    return section_2d(design.sets["X"], (0, 1), np.zeros(4))


def _theta_centre(design: ControllerDesign) -> np.ndarray:
    """0 if X̄ holds the origin, else the centre of X̄'s bounding box in XY, else its Chebyshev centre."""
    xbar = design.sets["Xbar"]
    if xbar.contains(np.zeros(4)):
        return np.zeros(2)
    ends = [support_value(xbar, sign * np.eye(4)[i]) for i in (0, 1) for sign in (1.0, -1.0)]
    if all(e is not None for e in ends):
        centre = np.array([0.5 * (ends[0] - ends[1]), 0.5 * (ends[2] - ends[3])])
        if xbar.contains(np.r_[centre, 0.0, 0.0]):
            return centre
    try:
        return Polytope(xbar.H[:, :2], xbar.h).chebyshev_center()[0]
    except (ValueError, RuntimeError):
        return np.zeros(2)


def plot_paths(results: Mapping[str, SimulationResult], design: ControllerDesign,
               path: str | os.PathLike, tube_samples: int = 80) -> Path:
    """XY paths of the true TCP against the reference, X, X̄ and the tube (paper Fig. 2a).

    Parameters
    ----------
    results : mapping of str to SimulationResult
        Controller name → run.
    design : ControllerDesign
        Supplies X (workspace polygon), X̄ and Φ_K (those for the runs' loop delay).
    path : path-like
        PNG to write.
    tube_samples : int
        Number of nominal positions x̄*(t) around which Φ_K's (x, y) projection is drawn
        (for the first MPC run in the order rmpct, rmpc, ...).

    Returns
    -------
    Path
        ``path``.
    """
    design = guarantees.design_for_delay_of(design, results.values())
    fig, ax = plt.subplots(figsize=(7.5, 6.5))
    names = controller_order(list(results))
    _draw(ax, _workspace(design), "X (workspace)", "X")
    _draw(ax, section_2d(design.sets["Xbar"], (0, 1), np.zeros(4)), r"$\bar{X} = X \ominus \Phi_K$", "Xbar")
    tube_of = next((n for n in names if sig.is_mpc(results[n])), None)
    if tube_of is not None:
        res = results[tube_of]
        phi = projection_2d(guarantees.design_for_run(design, res).sets["Phi"], (0, 1))
        if phi is not None and len(res):
            centres = np.column_stack([res.column(sig.XBAR_X), res.column(sig.XBAR_Y)])
            idx = np.unique(np.linspace(0, len(res) - 1, min(tube_samples, len(res))).astype(int))
            for k, i in enumerate(idx):
                if np.all(np.isfinite(centres[i])):
                    ax.add_patch(PolygonPatch(phi + centres[i], closed=True, facecolor="tab:purple",
                                              edgecolor="none", alpha=0.25,
                                              label=rf"tube $\bar{{x}}^*(t) \oplus \Phi_K$ ({sig.label(tube_of)})"
                                              if k == 0 else None))
    if names:
        ref = results[names[0]]
        ax.plot(ref.column(sig.REF_X), ref.column(sig.REF_Y), "k--", lw=1.2, label="reference r(t)")
    for name in names:
        res = results[name]
        ax.plot(res.column(sig.TRUE_X), res.column(sig.TRUE_Y), color=controller_color(name, names), lw=1.0,
                label=f"{sig.label(name)} (true TCP)")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title("TCP paths in the operational workspace (sets at v = 0)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.autoscale_view()
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    return save_figure(fig, path)


def plot_sets(design: ControllerDesign, path: str | os.PathLike) -> Path:
    """Invariant sets per axis and the input sets (paper Fig. 2b).

    Rows: x–vx and y–vy planes with X, X̄ and two sections of Ω (slices: module docstring),
    Φ_K around 0 (zoomed, its own axes); right column: U and Ū in the (ax, ay) plane and
    Φ_K's (x, y) projection.

    Parameters
    ----------
    design : ControllerDesign
        The design.
    path : path-like
        PNG to write.

    Returns
    -------
    Path
        ``path``.
    """
    S = design.sets
    theta_c = _theta_centre(design)
    fig, axes = plt.subplots(2, 3, figsize=(14, 8.5))
    for row, (axis, name) in enumerate(((0, "x"), (1, "y"))):
        other = 1 - axis
        dims = (axis, axis + 2)
        point = np.zeros(4)
        point[other] = theta_c[other]
        ax = axes[row, 0]
        _draw(ax, section_2d(S["X"], dims, point), "X", "X")
        _draw(ax, section_2d(S["Xbar"], dims, point), r"$\bar{X}$", "Xbar")
        half = 0.0
        lo, hi = support_value(S["Xbar"], -np.eye(4)[axis]), support_value(S["Xbar"], np.eye(4)[axis])
        if lo is not None and hi is not None:
            half = 0.5 * (hi + lo)
        for k, (shift, style) in enumerate(((0.0, "Omega"), (0.5 * half, "Omega2"))):
            theta = theta_c.copy()
            theta[axis] += shift
            z = np.concatenate([np.zeros(4), theta])
            z[other] = theta[other]
            _draw(ax, section_2d(S["Omega"], dims, z),
                  rf"$\Omega$ at $\theta$ = ({theta[0]:.3g}, {theta[1]:.3g}) m", style, fill=(k == 0))
        ax.set_xlabel(f"{name} [m]")
        ax.set_ylabel(f"v{name} [m/s]")
        ax.set_title(f"{name}–v{name} plane (at {'yx'[axis]} = {theta_c[other]:.3g} m, v{'yx'[axis]} = 0)")
        ax = axes[row, 1]  # the tube's position widths are millimetres: ticks in mm stay legible
        _draw(ax, _scaled(section_2d(S["Phi"], dims, np.zeros(4)), (1e3, 1.0)), r"$\Phi_K$", "Phi", fill=True)
        ax.set_xlabel(f"{name} − {name}̄ [mm]")
        ax.set_ylabel(f"v{name} − v{name}̄ [m/s]")
        ax.set_title(rf"$\Phi_K$ in the {name}–v{name} plane (other axis at 0)")
    ax = axes[0, 2]
    _draw(ax, vertices_2d(S["U"].H, S["U"].h) if S["U"].H.shape[1] == 2 else None, "U", "U")
    _draw(ax, section_2d(S["Ubar"], (0, 1), np.zeros(2)), r"$\bar{U} = U \ominus K\Phi_K$", "Ubar")
    ax.set_xlabel(r"$a_x$ [m/s²]")
    ax.set_ylabel(r"$a_y$ [m/s²]")
    ax.set_title("input sets")
    ax.set_aspect("equal", adjustable="datalim")
    ax = axes[1, 2]
    _draw(ax, _scaled(projection_2d(S["Phi"], (0, 1)), (1e3, 1e3)), r"$\Phi_K$ projected on (x, y)", "Phi",
          fill=True)
    ax.set_xlabel("x − x̄ [mm]")
    ax.set_ylabel("y − ȳ [mm]")
    ax.set_title(r"tube cross-section $\Phi_K$ (x, y)")
    for ax in axes.ravel():
        ax.grid(True, alpha=0.3)
        ax.autoscale_view()
        if ax.get_legend_handles_labels()[0]:  # the state planes' lower left corner is outside X̄'s sets
            ax.legend(fontsize=7, loc="lower left" if ax in axes[:, 0] else "best")
    fig.suptitle("Sets of the offline design")
    return save_figure(fig, path)


def plot_errors(results: Mapping[str, SimulationResult], path: str | os.PathLike, *,
                summaries: Mapping[str, Mapping[str, Any]] | None = None) -> Path:
    """TCP position error over time and the MSE per controller (paper Fig. 3).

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
    fig, (ax, bx) = plt.subplots(2, 1, figsize=(9, 7.5), gridspec_kw={"height_ratios": [3, 2]})
    true_mse, est_mse = [], []
    for name in names:
        res = results[name]
        e = np.linalg.norm(metrics.tracking_error(res), axis=1)
        ax.plot(res.time, 1e3 * e, color=controller_color(name, names), lw=1.0, label=f"{sig.label(name)} (true TCP)")
        has_est = all(n in res for n in sig.EST_POSITION)
        if has_est:
            ee = np.linalg.norm(metrics.tracking_error(res, estimated=True), axis=1)
            ax.plot(res.time, 1e3 * ee, color=controller_color(name, names), lw=0.8, ls=":",
                    label=f"{sig.label(name)} (estimate x̂)")
        s = (summaries or {}).get(name)
        if s is not None:
            true_mse.append(s.get("mse"))
            est_mse.append(s.get("mse_estimated"))
        else:
            true_mse.append(float(np.mean(e ** 2)))
            est_mse.append(float(np.mean(ee ** 2)) if has_est else None)
    skip = max((float(s.get("skip_time_s") or 0.0) for s in (summaries or {}).values()), default=0.0)
    if skip > 0.0:
        ax.axvline(skip, color="k", lw=0.8, ls="--", label=f"MSE from t = {skip:g} s")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("|p − r| [mm]")
    ax.set_title("TCP position error")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, ncol=2, loc="upper right")
    x = np.arange(len(names))
    vals_t = np.array([v if v is not None else np.nan for v in true_mse], dtype=float)
    vals_e = np.array([v if v is not None else np.nan for v in est_mse], dtype=float)
    bars = [bx.bar(x - 0.2, vals_t, 0.4, label="true TCP", color=[controller_color(n, names) for n in names]),
            bx.bar(x + 0.2, vals_e, 0.4, label="estimate x̂", color=[controller_color(n, names) for n in names],
                   alpha=0.45, hatch="//")]
    for group in bars:
        bx.bar_label(group, fmt="%.2e", fontsize=7)
    finite = np.concatenate([vals_t, vals_e])
    finite = finite[np.isfinite(finite) & (finite > 0)]
    if finite.size and finite.max() / finite.min() > 50:
        bx.set_yscale("log")
    bx.set_xticks(x, [sig.label(n) for n in names])
    bx.set_ylabel("MSE [m²]")
    bx.set_title("mean squared position error")
    bx.grid(True, axis="y", alpha=0.3)
    bx.legend(fontsize=8)
    return save_figure(fig, path)


def _time_plot(results: Mapping[str, SimulationResult], columns: Sequence[str], ylabels: Sequence[str],
               bounds: Sequence[list[tuple[float, str, str]]], title: str, path: str | os.PathLike) -> Path:
    names = controller_order(list(results))
    fig, axes = plt.subplots(len(columns), 1, figsize=(9, 3.2 * len(columns)), sharex=True)
    for ax, column, ylabel, lines in zip(np.atleast_1d(axes), columns, ylabels, bounds):
        for name in names:
            res = results[name]
            if column in res:
                ax.plot(res.time, res.column(column), color=controller_color(name, names), lw=1.0,
                        label=sig.label(name))
        for value, text, style in lines:
            ax.axhline(value, color="k" if style == "-" else "tab:gray", ls=style, lw=0.9, label=text)
            ax.axhline(-value, color="k" if style == "-" else "tab:gray", ls=style, lw=0.9)
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8, loc="upper right", ncol=2)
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


def plot_speed(results: Mapping[str, SimulationResult], design: ControllerDesign,
               path: str | os.PathLike) -> Path:
    """True TCP velocity components with the bound of X and the tightened bound of X̄.

    Parameters
    ----------
    results : mapping of str to SimulationResult
        The runs by controller name, with the plant's true velocity columns.
    design : ControllerDesign
        Supplies X and X̄ (bounds = their support functions along ±vx, ±vy; for the runs'
        loop delay).
    path : path-like
        Where the PNG goes.

    Returns
    -------
    Path
        ``path``, written.
    """
    design = guarantees.design_for_delay_of(design, results.values())
    bounds = []
    for axis, name in ((2, "vx"), (3, "vy")):
        lines = []
        for set_name, text, style in (("X", "X", "-"), ("Xbar", "X̄", "--")):
            e = np.eye(4)[axis]
            hi, lo = support_value(design.sets[set_name], e), support_value(design.sets[set_name], -e)
            if hi is not None and lo is not None:
                lines.append((max(hi, lo), f"{text}: |{name}| ≤ {max(hi, lo):.3g} m/s", style))
        bounds.append(lines)
    return _time_plot(results, (sig.TRUE_VX, sig.TRUE_VY), ["vx [m/s]", "vy [m/s]"], bounds,
                      "true TCP velocity", path)
