"""The figure of the controlled stops: speed and travel of the true TCP after a detected fault."""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from orchestrator.results import SimulationResult

from .. import signals as sig
from ..faults import REST_SPEED
from ..samples import stack_columns
from . import plots
from .styles import variant_style

__all__ = ["plot_stops"]


def plot_stops(results: Mapping[str, SimulationResult], summaries: Mapping[str, Mapping[str, Any]],
               path: str | os.PathLike, before: float = 0.1, after: float = 0.6) -> Path | None:
    """True TCP speed (log scale) and distance from the detection point, aligned at each run's detection.

    Parameters
    ----------
    results : mapping of str to SimulationResult
        The runs by controller name, with the plant's true state.
    summaries : mapping of str to dict
        Their summaries (:func:`analysis.metrics.summarise_run`): the detection time is
        ``summary["fault"]["detection_time_s"]``.
    path : path-like
        The PNG file.
    before, after : float
        The window around the detection [s].

    Returns
    -------
    Path or None
        ``path``, written; None (nothing written) if no run detected a fault.
    """
    plt = plots.plt
    names = [n for n in plots.controller_order(list(results))
             if (summaries.get(n) or {}).get("fault") and summaries[n]["fault"].get("detection_time_s") is not None]
    if not names:
        return None
    fig, (ax_speed, ax_travel) = plt.subplots(2, 1, figsize=(10.5, 6.4), sharex=True)
    for name in names:
        res, detected = results[name], summaries[name]["fault"]["detection_time_s"]
        t = res.time - detected
        window = (t >= -before) & (t <= after)
        velocity = stack_columns(res, (sig.TRUE_VX, sig.TRUE_VY))[window]
        position = stack_columns(res, sig.TRUE_POSITION)
        start = position[int(np.searchsorted(res.time, detected - 1e-9))]
        travel = np.hypot(*(position[window] - start).T)
        style = variant_style(name)
        ax_speed.semilogy(t[window], np.maximum(np.hypot(*velocity.T), 1e-7),
                          **style.line(lw=1.0, label=f"{sig.label(name)} (detected at {detected:.2f} s)"))
        ax_travel.plot(t[window], 1e3 * travel, **style.line(lw=1.0, label=sig.label(name)))
    ax_speed.axhline(REST_SPEED, color="k", ls="--", lw=0.9, label="at rest: 1 mm/s")
    for ax in (ax_speed, ax_travel):
        ax.axvline(0.0, color="tab:red", lw=0.8)
        ax.grid(True, alpha=0.3)
        plots.legend_outside(ax)
    ax_speed.set_ylabel("true TCP speed [m/s]")
    ax_travel.set_ylabel("distance from the TCP\nat detection [mm]")
    ax_travel.set_xlabel("time since the fault was detected [s]")
    ax_speed.set_title("controlled stop after a sensor fault")
    return plots.save_figure(fig, path)
