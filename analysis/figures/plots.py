"""The figures of a run's paths and of the design's sets (the paper's Figs. 2a and 2b), as PNG files.

The time plots (errors, torques, speeds) are :mod:`analysis.figures.time_plots`; this module also
holds what every figure shares: :func:`save_figure`, :func:`legend_outside`,
:func:`controller_order` and the drawing of the sets (:func:`draw_set`,
:func:`workspace_polygon`). Every line of a controller variant has its style of
:mod:`analysis.figures.styles`; every legend is outside the data.

Every ``plot_*`` function draws with matplotlib's Agg backend, saves one PNG (written to a
temporary name in the target folder, then moved into place with ``os.replace``) and
returns its path. ``results`` maps a controller name (``rmpct``, ``rmpc``, ``ctc``, ...) to
its :class:`~orchestrator.results.SimulationResult`.

Sets are drawn as 2-D sections or projections of their H-representations
(:mod:`analysis.figures.set_views`). Slices used: X and X̄ in the XY plane at v = 0 (the position
part; X is a polygon × speed box, so this is also the projection); X, X̄ in the x–vx plane at (y, vy) = (y_c, 0) and in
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

from fmus.design.sets.polytope import Polytope  # noqa: E402
from fmus.runtime.design_data import ControllerDesign  # noqa: E402
from orchestrator.files import write_atomic  # noqa: E402
from orchestrator.results import SimulationResult  # noqa: E402

from .. import guarantees  # noqa: E402
from .. import signals as sig  # noqa: E402
from .set_views import projection_2d, section_2d, support_value, vertices_2d  # noqa: E402
from .styles import SET_STYLES, variant_style  # noqa: E402
from .zoom import ZOOM_LARGEST, draw_zoom, zoom_window  # noqa: E402

__all__ = ["DPI", "PathTube", "controller_order", "draw_path_view", "draw_set", "legend_outside", "plot_paths",
           "plot_sets", "projection_2d", "save_figure", "section_2d", "workspace_polygon", "xbar_label"]

DPI = 120


def controller_order(names: Sequence[str]) -> list[str]:
    """``names`` with the shipped controllers first, in report order (:data:`analysis.signals.CONTROLLERS`)."""
    return [n for n in sig.CONTROLLERS if n in names] + [n for n in names if n not in sig.CONTROLLERS]


def _scaled(vertices: np.ndarray | None, factors: tuple[float, float]) -> np.ndarray | None:
    """2-D vertices with each coordinate multiplied by its factor (m → mm: 1e3)."""
    return None if vertices is None else np.asarray(vertices) * np.asarray(factors)


def draw_set(ax: Any, vertices: np.ndarray | None, label: str | None, style: str, fill: bool = False) -> None:
    """Draw a 2-D set (its vertices) in its style of :data:`analysis.figures.styles.SET_STYLES`.

    Parameters
    ----------
    ax : matplotlib Axes
        Where.
    vertices : np.ndarray or None
        Shape (k, 2); nothing is drawn for None (an empty or unbounded view).
    label : str or None
        The legend entry.
    style : str
        The set's name in :data:`~analysis.figures.styles.SET_STYLES`.
    fill : bool
        Filled (translucent) instead of an outline.
    """
    if vertices is None:
        return
    color, ls = SET_STYLES[style]
    ax.add_patch(PolygonPatch(vertices, closed=True, fill=fill, alpha=0.25 if fill else 1.0,
                              facecolor=color if fill else "none", edgecolor=color, ls=ls, lw=1.4,
                              label=label))
    ax.autoscale_view()


def legend_outside(ax: Any, where: str = "right", **options: Any) -> Any:
    """The legend of ``ax`` outside its data: to the right of the axes, or below them.

    Parameters
    ----------
    ax : matplotlib Axes
        Whose handles.
    where : str
        ``"right"`` (top-aligned beside the axes) or ``"below"``.
    **options
        Further ``Axes.legend`` options (``ncol``, ``handles``, ...).

    Returns
    -------
    matplotlib Legend
    """
    anchor = {"right": ("upper left", (1.01, 1.0)), "below": ("upper center", (0.5, -0.14))}[where]
    return ax.legend(loc=anchor[0], bbox_to_anchor=anchor[1], borderaxespad=0.0,
                     **{"fontsize": 8, "frameon": False, **options})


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


def workspace_polygon(design: ControllerDesign) -> np.ndarray | None:
    """The workspace X in the XY plane: the design's polygon, else X's section at v = 0.

    Parameters
    ----------
    design : ControllerDesign
        The design.

    Returns
    -------
    np.ndarray or None
        Vertices, shape (k, 2) [m].
    """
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


class PathTube:
    """Φ_K's (x, y) projection (``shape``) around sampled nominal positions x̄*(t) (``centres``).

    Parameters
    ----------
    results : mapping of str to SimulationResult
        The runs; the tube is that of the first MPC run in ``names``' order (none without one).
    names : sequence of str
        The runs' names in drawing order.
    design : ControllerDesign
        The design for the runs' loop delay.
    samples : int
        How many nominal positions, evenly spaced in the rows.
    """

    def __init__(self, results: Mapping[str, SimulationResult], names: Sequence[str], design: ControllerDesign,
                 samples: int) -> None:
        self.shape: np.ndarray | None = None
        self.centres: list[np.ndarray] = []
        self.label: str | None = None
        tube_of = next((n for n in names if sig.is_mpc(results[n])), None)
        if tube_of is None:
            return
        res = results[tube_of]
        self.shape = projection_2d(guarantees.design_for_run(design, res).sets["Phi"], (0, 1))
        if self.shape is None or not len(res):
            return
        centres = np.column_stack([res.column(sig.XBAR_X), res.column(sig.XBAR_Y)])
        idx = np.unique(np.linspace(0, len(res) - 1, min(samples, len(res))).astype(int))
        self.centres = [c for c in centres[idx] if np.all(np.isfinite(c))]
        self.label = rf"tube $\bar{{x}}^*(t) \oplus \Phi_K$ ({sig.label(tube_of)})"


def xbar_label(design: ControllerDesign) -> str:
    """X̄'s legend entry: the tightening of the design (``design.guarantee``), for the true state or the estimate."""
    if design.guarantee == "true_state":
        return r"$\bar{X} = X \ominus (\Phi_K \oplus V)$"
    return r"$\bar{X} = X \ominus \Phi_K$"


def draw_path_view(ax: Any, results: Mapping[str, SimulationResult], names: Sequence[str],
                   design: ControllerDesign, tube: PathTube | None, lw: float = 1.0,
                   labels: Mapping[str, str] | None = None) -> None:
    """X, X̄ (XY plane at v = 0), the tube, the reference and each run's true TCP path in its style.

    Parameters
    ----------
    ax : matplotlib Axes
        Where.
    results : mapping of str to SimulationResult
        The runs (the reference is the first's).
    names : sequence of str
        The runs drawn, in order (variant names: their styles).
    design : ControllerDesign
        Supplies X and X̄ (for the runs' loop delay).
    tube : PathTube or None
        The tube drawn (None: none).
    lw : float
        The paths' line width.
    labels : mapping of str to str, optional
        A run's legend entry (default: its label and "(true TCP)").
    """
    draw_set(ax, workspace_polygon(design), "X (workspace)", "X")
    draw_set(ax, section_2d(design.sets["Xbar"], (0, 1), np.zeros(4)), xbar_label(design), "Xbar")
    for k, centre in enumerate(tube.centres if tube is not None else ()):
        ax.add_patch(PolygonPatch(tube.shape + centre, closed=True, facecolor="tab:purple", edgecolor="none",
                                  alpha=0.25, label=tube.label if k == 0 else None))
    if not names:
        return
    ref = results[names[0]]
    ax.plot(ref.column(sig.REF_X), ref.column(sig.REF_Y), color="k", ls=(0, (4, 2)), lw=lw, label="reference r(t)")
    for name in names:
        res = results[name]
        label = (labels or {}).get(name, f"{sig.label(name)} (true TCP)")
        ax.plot(res.column(sig.TRUE_X), res.column(sig.TRUE_Y), **variant_style(name).line(lw=lw, label=label))


def plot_paths(results: Mapping[str, SimulationResult], design: ControllerDesign,
               path: str | os.PathLike, tube_samples: int = 80) -> Path:
    """XY paths of the true TCP against the reference, X, X̄ and the tube (paper Fig. 2a), with a zoom.

    The zoom (right) shows the square of :func:`analysis.figures.zoom.zoom_window`, where the paths
    lie on top of each other at the scale of the workspace (none when that square would be
    wider than :data:`~analysis.figures.zoom.ZOOM_LARGEST` of the workspace); a rectangle marks it on
    the whole view. The legend is below the zoom, outside both.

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
    names = controller_order(list(results))
    fig = plt.figure(figsize=(12.5, 6.8))
    grid = fig.add_gridspec(2, 2, width_ratios=(1.45, 1.0), height_ratios=(1.0, 0.62))
    ax = fig.add_subplot(grid[:, 0])
    tube = PathTube(results, names, design, tube_samples)
    draw_path_view(ax, results, names, design, tube)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title("TCP paths in the operational workspace (sets at v = 0)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.autoscale_view()
    ax.grid(True, alpha=0.3)
    workspace = workspace_polygon(design)
    extent = float(np.max(np.ptp(workspace, axis=0))) if workspace is not None else 0.0
    window = zoom_window(results, ZOOM_LARGEST * extent) if names and extent > 0.0 else None
    if window is not None:
        draw_zoom(fig.add_subplot(grid[0, 1]), ax, window, lambda zoom: draw_path_view(
            zoom, results, names, design, None, lw=1.6), "where the paths overlap")
    legend_slot = fig.add_subplot(grid[1, 1])
    legend_slot.axis("off")
    legend_slot.legend(*ax.get_legend_handles_labels(), loc="upper left", fontsize=8, frameon=False)
    return save_figure(fig, path)


def plot_sets(design: ControllerDesign, path: str | os.PathLike) -> Path:
    """Invariant sets per axis and the input sets (paper Fig. 2b).

    Rows: x–vx and y–vy planes with X, X̄ and two sections of Ω (slices: module docstring),
    Φ_K around 0 (zoomed, its own axes); right column: U and Ū in the (ax, ay) plane and
    Φ_K's (x, y) projection. The legends are below their axes (a panel of one set has its
    name in the title instead).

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
    fig, axes = plt.subplots(2, 3, figsize=(14, 9.5))
    for row, (axis, name) in enumerate(((0, "x"), (1, "y"))):
        other = 1 - axis
        dims = (axis, axis + 2)
        point = np.zeros(4)
        point[other] = theta_c[other]
        ax = axes[row, 0]
        draw_set(ax, section_2d(S["X"], dims, point), "X", "X")
        draw_set(ax, section_2d(S["Xbar"], dims, point), r"$\bar{X}$", "Xbar")
        half = 0.0
        lo, hi = support_value(S["Xbar"], -np.eye(4)[axis]), support_value(S["Xbar"], np.eye(4)[axis])
        if lo is not None and hi is not None:
            half = 0.5 * (hi + lo)
        for k, (shift, style) in enumerate(((0.0, "Omega"), (0.5 * half, "Omega2"))):
            theta = theta_c.copy()
            theta[axis] += shift
            z = np.concatenate([np.zeros(4), theta])
            z[other] = theta[other]
            draw_set(ax, section_2d(S["Omega"], dims, z),
                     rf"$\Omega$ at $\theta$ = ({theta[0]:.3g}, {theta[1]:.3g}) m", style, fill=(k == 0))
        ax.set_xlabel(f"{name} [m]")
        ax.set_ylabel(f"v{name} [m/s]")
        ax.set_title(f"{name}–v{name} plane (at {'yx'[axis]} = {theta_c[other]:.3g} m, v{'yx'[axis]} = 0)")
        ax = axes[row, 1]  # the tube's position widths are millimetres: ticks in mm stay legible
        draw_set(ax, _scaled(section_2d(S["Phi"], dims, np.zeros(4)), (1e3, 1.0)), None, "Phi", fill=True)
        ax.set_xlabel(f"{name} − {name}̄ [mm]")
        ax.set_ylabel(f"v{name} − v{name}̄ [m/s]")
        ax.set_title(rf"$\Phi_K$ in the {name}–v{name} plane (other axis at 0)")
    ax = axes[0, 2]
    draw_set(ax, vertices_2d(S["U"].H, S["U"].h) if S["U"].H.shape[1] == 2 else None, "U", "U")
    draw_set(ax, section_2d(S["Ubar"], (0, 1), np.zeros(2)), r"$\bar{U} = U \ominus K\Phi_K$", "Ubar")
    ax.set_xlabel(r"$a_x$ [m/s²]")
    ax.set_ylabel(r"$a_y$ [m/s²]")
    ax.set_title("input sets")
    ax.set_aspect("equal", adjustable="datalim")
    ax = axes[1, 2]
    draw_set(ax, _scaled(projection_2d(S["Phi"], (0, 1)), (1e3, 1e3)), None, "Phi", fill=True)
    ax.set_xlabel("x − x̄ [mm]")
    ax.set_ylabel("y − ȳ [mm]")
    ax.set_title(r"tube cross-section: $\Phi_K$ projected on (x, y)")
    for ax in axes.ravel():
        ax.grid(True, alpha=0.3)
        ax.autoscale_view()
        if ax.get_legend_handles_labels()[0]:
            legend_outside(ax, "below", ncol=2, fontsize=7.5)
    fig.suptitle("Sets of the offline design")
    return save_figure(fig, path)
