"""The zoom of the path figures: where the paths lie on top of each other, drawn larger beside the whole view.

:func:`zoom_window` finds the square, :func:`draw_zoom` draws it (the path figure of a run,
:func:`analysis.figures.plots.plot_paths`, and that of a campaign's worst sample).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
from matplotlib.patches import Rectangle
from matplotlib.ticker import MaxNLocator

from orchestrator.results import SimulationResult

from .. import metrics
from .. import signals as sig
from ..samples import reference_at

__all__ = ["ZOOM_FROM", "ZOOM_LARGEST", "draw_zoom", "zoom_window"]

#: The settled part of a run, where :func:`zoom_window` looks (the reference's envelope ramps up before) [s].
ZOOM_FROM = 0.5
#: The widest zoom, as a share of the workspace's extent (a wider one would show little more than the whole view).
ZOOM_LARGEST = 0.1


def zoom_window(results: Mapping[str, SimulationResult], largest: float = np.inf) -> tuple[float, float, float] | None:
    """Where the paths lie closest together: a square around the row of the largest median error.

    Over the settled rows (t ≥ :data:`ZOOM_FROM`, all rows of a shorter run) of the rows
    every run has, the row where the median over the runs of |p − r| is largest; the window
    is centred between the reference and the runs' median TCP there, its half-width 1.6
    times that error (at least 3 mm), so that the runs near the median separate from each
    other and from the reference while an outlier (RMPC's 95 mm) stays outside.

    Parameters
    ----------
    results : mapping of str to SimulationResult
        The runs.
    largest : float
        The largest useful half-width [m]: a wider window is no zoom (None).

    Returns
    -------
    (float, float, float) or None
        Centre x, y and half-width [m]; None without a finite row or when wider than ``largest``.
    """
    rows = min((len(r) for r in results.values()), default=0)
    if rows == 0:
        return None
    first = next(iter(results.values()))
    settled = first.time[:rows] >= first.time[0] + ZOOM_FROM
    keep = settled if np.any(settled) else np.ones(rows, dtype=bool)
    errors = np.array([np.linalg.norm(metrics.tracking_error(r)[:rows], axis=1) for r in results.values()])
    median = np.where(keep, np.median(errors, axis=0), -np.inf)
    median[~np.isfinite(median)] = -np.inf
    k = int(np.argmax(median))
    if not np.isfinite(median[k]):
        return None
    tcp = np.median([[r.column(sig.TRUE_X)[k], r.column(sig.TRUE_Y)[k]] for r in results.values()], axis=0)
    reference = reference_at(first, first.time[k:k + 1])[0]
    centre = 0.5 * (tcp + reference) if np.all(np.isfinite(reference)) else tcp
    half = max(3e-3, 1.6 * float(median[k]))
    return (float(centre[0]), float(centre[1]), half) if half <= largest else None


def draw_zoom(zoom: Any, ax: Any, window: tuple[float, float, float], draw: Callable[[Any], None], why: str) -> None:
    """A zoomed view of ``ax``'s data in the axes ``zoom``, and a rectangle marking it on ``ax``.

    Parameters
    ----------
    zoom, ax : matplotlib Axes
        The zoom's axes and the whole view's.
    window : (float, float, float)
        Centre x, y and half-width [m] (:func:`zoom_window`).
    draw : callable
        ``draw(zoom)`` draws the data into the zoom's axes.
    why : str
        The end of the zoom's title.
    """
    cx, cy, half = window
    draw(zoom)
    zoom.set_xlim(cx - half, cx + half)
    zoom.set_ylim(cy - half, cy + half)
    zoom.set_aspect("equal", adjustable="box")
    zoom.ticklabel_format(useOffset=False)
    for axis in (zoom.xaxis, zoom.yaxis):  # long labels of a small window: few enough not to overlap
        axis.set_major_locator(MaxNLocator(nbins=4))
    zoom.grid(True, alpha=0.3)
    zoom.set_title(f"zoom: {2e3 * half:.0f} mm × {2e3 * half:.0f} mm {why}", fontsize=10)
    zoom.tick_params(labelsize=8)
    for spine in zoom.spines.values():
        spine.set_edgecolor("tab:red")
    ax.add_patch(Rectangle((cx - half, cy - half), 2 * half, 2 * half, fill=False, edgecolor="tab:red", lw=1.2))
    ax.annotate("zoom", (cx + half, cy + half), xytext=(3, 3), textcoords="offset points", color="tab:red",
                fontsize=8)
