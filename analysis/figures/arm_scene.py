"""The scene of the arm animation: one panel per variant, drawn once, its moving parts updated per frame.

A :class:`ArmPanel` draws, for one run, what stays (the workspace X and the tightened X̄ in
the XY plane, :func:`analysis.figures.plots.draw_set`; the whole reference; the base joints) and
creates the parts that move as *animated* artists (matplotlib leaves them out of a full
draw): the proximal links a_i → b_i and the distal links b_i → c from the recorded joint
angles (``plant.q1``, ``plant.q2``) through the project's kinematics
(:func:`fmus.runtime.robot.kinematics.elbow_positions`, :func:`forward_kinematics`) with
the robot's real geometry; the TCP and its trail in the variant's style; a marker where a
sensor fault was detected; and, beside the arm, the millimetre view around the true TCP
with the estimate x̂ and the reference r (millimetres apart: at the scale of the arm they
would hide under the TCP). :meth:`ArmPanel.update` moves
them to a row, :meth:`ArmPanel.artists` lists them for blitting (:mod:`analysis.figures.animation`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from matplotlib.lines import Line2D

from fmus.runtime.control.stop import STOP_BRAKING, STOP_HOLDING
from fmus.runtime.robot.kinematics import TCP_UP, KinematicsError, elbow_positions, forward_kinematics
from fmus.runtime.robot.parameters import RobotParameters
from orchestrator.results import SimulationResult

from .. import signals as sig
from ..samples import reference_at, stack_columns
from .plots import draw_set, workspace_polygon
from .set_views import section_2d
from .styles import SET_STYLES, variant_style

__all__ = ["ArmPanel", "LINK_COLORS", "arm_limits", "legend_handles", "near_scale_mm", "scene_colours"]

#: Colours of the proximal and the distal links.
LINK_COLORS = ("0.25", "0.55")
_FAULT = "tab:red"
_STOP_TEXT = {STOP_BRAKING: "braking", STOP_HOLDING: "holding"}


def _column(result: SimulationResult, name: str, fill: float) -> np.ndarray:
    return result.column(name) if name in result else np.full(len(result), fill)


def near_scale_mm(result: SimulationResult) -> float:
    """The half-width of the view around the true TCP [mm]: the largest |r − p| and |x̂ − p|, rounded up.

    Over the rows where the controller tracks (``controller.stopping`` = 0, every row of a
    run without the column): after a controlled stop the reference runs away from the
    robot at rest, and its offset leaves the view.

    Parameters
    ----------
    result : SimulationResult
        The run.

    Returns
    -------
    float
        Between 1 and 200 mm, on a 1-2-5 step.
    """
    tracking = _column(result, sig.STOPPING, 0.0) == 0.0
    truth = stack_columns(result, sig.TRUE_POSITION)[tracking]
    offsets = [reference_at(result, result.time)[tracking] - truth]
    if all(n in result for n in sig.EST_POSITION):
        offsets.append(stack_columns(result, sig.EST_POSITION)[tracking] - truth)
    largest = max((float(np.nanmax(np.hypot(*o.T), initial=0.0)) for o in offsets), default=0.0)
    for step in (1, 2, 5, 10, 20, 50, 100, 200):
        if 1e3 * largest * 1.1 <= step:
            return float(step)
    return 200.0


def scene_colours(variants: Sequence[str]) -> list[str]:
    """The colours the scene draws with (paper, ink, links, sets, marks, the variants'), for an exact palette.

    Parameters
    ----------
    variants : sequence of str
        The variants drawn.

    Returns
    -------
    list of str
        Matplotlib colours.
    """
    return ["white", "black", *LINK_COLORS, "0.3", "0.35", "0.8", SET_STYLES["X"][0], SET_STYLES["Xbar"][0], _FAULT,
            *(variant_style(n).color for n in variants)]


def legend_handles() -> list[Line2D]:
    """Proxy artists for the scene's legend (the moving artists are not in the axes' legend).

    Returns
    -------
    list of Line2D
        The TCP's entry in gray: each panel's TCP and trail have its variant's colour.
    """
    return [Line2D([], [], color="black", lw=1.4, label="X (workspace)"),
            Line2D([], [], color="tab:gray", ls="--", lw=1.4, label="X̄ (tightened)"),
            Line2D([], [], color="k", ls=(0, (4, 2)), lw=0.8, label="reference r(t)"),
            Line2D([], [], color=LINK_COLORS[0], lw=4, label="proximal links"),
            Line2D([], [], color=LINK_COLORS[1], lw=2.5, label="distal links"),
            Line2D([], [], marker="o", color="0.5", lw=1.2, label="true TCP and trail (variant's colour)"),
            Line2D([], [], marker="x", ls="none", color="k", mew=1.6, label="estimate x̂"),
            Line2D([], [], marker="o", ls="none", color="k", mfc="none", label="reference r (beside: r − p)"),
            Line2D([], [], marker="X", ls="none", color=_FAULT, ms=9, label="sensor fault detected")]


class ArmPanel:
    """The arm of one run: the XY view, the millimetre view around the TCP and the events.

    Parameters
    ----------
    axes : (Axes, Axes, Axes)
        The XY view [m], the view around the true TCP [mm], and the place of the events (the
        fault, the controlled stop).
    name : str
        The variant (its label and style).
    result : SimulationResult
        The run: ``plant.q1/q2``, the true and estimated TCP, the reference; the fault and
        stop columns when recorded.
    geometry : RobotParameters
        The real robot's geometry (base joints, link lengths).
    design : Any
        The design (:class:`~fmus.runtime.design_data.ControllerDesign`): X, X̄ and
        the assembly mode.
    limits : ((float, float), (float, float))
        The XY view's x and y limits [m] (the same for every panel).
    """

    def __init__(self, axes: tuple[Any, Any, Any], name: str, result: SimulationResult, geometry: RobotParameters,
                 design: Any, limits: tuple[tuple[float, float], tuple[float, float]]) -> None:
        arm_ax, near_ax, info_ax = axes
        self.result, self.geometry = result, geometry
        self.assembly = int(design.raw.get("assembly_mode", TCP_UP))
        self.q = stack_columns(result, (sig.Q1, sig.Q2))
        self.truth = stack_columns(result, sig.TRUE_POSITION)
        self.estimate = stack_columns(result, sig.EST_POSITION) if all(n in result for n in sig.EST_POSITION) \
            else np.full_like(self.truth, np.nan)
        self.reference = reference_at(result, result.time)
        self.fault_time = _column(result, sig.FAULT_TIME, -1.0)
        self.stopping = _column(result, sig.STOPPING, 0.0)
        self.stop_time = _column(result, sig.STOP_TIME, -1.0)
        self.injected = _column(result, sig.FAULT_INJECTED_TIME, -1.0)
        style = variant_style(name)
        draw_set(arm_ax, workspace_polygon(design), None, "X")
        draw_set(arm_ax, section_2d(design.sets["Xbar"], (0, 1), np.zeros(4)), None, "Xbar")
        arm_ax.plot(self.reference[:, 0], self.reference[:, 1], color="k", ls=(0, (4, 2)), lw=0.8)
        arm_ax.plot([geometry.a1x, geometry.a2x], [geometry.a1y, geometry.a2y], "s", color="k", ms=8)
        arm_ax.set_xlim(*limits[0])
        arm_ax.set_ylim(*limits[1])
        arm_ax.set_aspect("equal", adjustable="box")
        arm_ax.set_title(sig.label(name), color=style.color, fontweight="bold")
        arm_ax.set_xlabel("x [m]")
        arm_ax.set_ylabel("y [m]")
        arm_ax.grid(True, alpha=0.25)
        self.scale = near_scale_mm(result)
        near_ax.set_xlim(-self.scale, self.scale)
        near_ax.set_ylim(-self.scale, self.scale)
        near_ax.set_aspect("equal", adjustable="box")
        near_ax.axhline(0.0, color="0.8", lw=0.6)
        near_ax.axvline(0.0, color="0.8", lw=0.6)
        near_ax.plot([0.0], [0.0], "o", color=style.color, ms=7)
        near_ax.set_title("around the true TCP [mm]", fontsize=8)
        near_ax.tick_params(labelsize=7)
        animated = {"animated": True}
        self.proximal = arm_ax.plot([], [], color=LINK_COLORS[0], lw=4, solid_capstyle="round", **animated)[0]
        self.distal = arm_ax.plot([], [], color=LINK_COLORS[1], lw=2.5, marker="o", markevery=[0, 2], ms=5,
                                  mfc="0.3", mec="0.3", solid_capstyle="round", **animated)[0]
        self.trail = arm_ax.plot([], [], **style.line(lw=1.2, **animated))[0]
        self.tcp = arm_ax.plot([], [], "o", color=style.color, ms=7, mec="k", mew=0.6, **animated)[0]
        self.fault_mark = arm_ax.plot([], [], "X", color=_FAULT, ms=11, mec="white", mew=0.8, **animated)[0]
        self.near_ref = near_ax.plot([], [], color="k", lw=0.7, marker="o", markevery=[1], mfc="none", ms=7,
                                     **animated)[0]
        self.near_est = near_ax.plot([], [], "x", color="k", ms=8, mew=1.8, **animated)[0]
        info_ax.axis("off")
        self.status = info_ax.text(0.5, 0.9, "", transform=info_ax.transAxes, fontsize=7.5, va="top", ha="center",
                                   color=_FAULT, linespacing=1.5, animated=True)
        self.shown_status = ""

    def artists(self) -> list[Any]:
        """The moving artists, in drawing order."""
        return [self.trail, self.proximal, self.distal, self.tcp, self.near_ref, self.near_est] + (
            [self.fault_mark] if self.fault_mark.get_visible() else [])

    def _arm(self, k: int) -> tuple[list[tuple[float, float]], tuple[float, float]] | None:
        """Base, elbow and TCP points of row ``k`` from the joint angles (None: the loop does not close)."""
        q1, q2 = (float(v) for v in self.q[k])
        p = self.geometry
        try:
            b1, b2 = elbow_positions(p, q1, q2)
            c = forward_kinematics(p, q1, q2, self.assembly)
        except (KinematicsError, ValueError):
            return None
        return [(p.a1x, p.a1y), b1, (p.a2x, p.a2y), b2], c

    def status_text(self, k: int, t: float) -> str:
        """The events up to row ``k`` at time ``t``: the fault injected and detected, the controlled stop.

        Parameters
        ----------
        k : int
            The row.
        t : float
            The frame's time [s].

        Returns
        -------
        str
            One line per event ('' before the first).
        """
        lines = []
        if 0.0 <= self.injected[k] <= t + 1e-9:
            lines.append(f"sensor fault injected at {self.injected[k]:.2f} s")
        if self.fault_time[k] >= 0.0:
            lines.append(f"sensor fault detected at {self.fault_time[k]:.2f} s")
        stopping = int(round(float(self.stopping[k]))) if np.isfinite(self.stopping[k]) else 0
        if stopping in _STOP_TEXT:
            since = f" from {self.stop_time[k]:.2f} s" if self.stop_time[k] >= 0.0 else ""
            lines.append(f"controlled stop{since}: {_STOP_TEXT[stopping]}")
        return "\n".join(lines)

    def update(self, k: int, t: float) -> bool:
        """Move the artists to row ``k`` (shown at time ``t``: the frame's, for a run that ended before).

        The event text (:meth:`status_text`) changes a few times a run: the caller draws it
        into its background then, not on every frame (text costs milliseconds a draw).

        Parameters
        ----------
        k : int
            The row.
        t : float
            The frame's time [s].

        Returns
        -------
        bool
            Whether the event text changed.
        """
        arm = self._arm(k)
        if arm is None:
            self.proximal.set_data([], [])
            self.distal.set_data([], [])
        else:
            (a1, b1, a2, b2), c = arm
            self.proximal.set_data([a1[0], b1[0], np.nan, a2[0], b2[0]], [a1[1], b1[1], np.nan, a2[1], b2[1]])
            self.distal.set_data([b1[0], c[0], b2[0]], [b1[1], c[1], b2[1]])
        self.trail.set_data(self.truth[:k + 1, 0], self.truth[:k + 1, 1])
        self.tcp.set_data(self.truth[k:k + 1, 0], self.truth[k:k + 1, 1])
        detected = self.fault_time[k]
        self.fault_mark.set_visible(bool(detected >= 0.0))
        if detected >= 0.0:
            row = min(int(np.searchsorted(self.result.time, detected - 1e-9)), len(self.truth) - 1)
            self.fault_mark.set_data(self.truth[row:row + 1, 0], self.truth[row:row + 1, 1])
        ref, est = 1e3 * (self.reference[k] - self.truth[k]), 1e3 * (self.estimate[k] - self.truth[k])
        self.near_ref.set_data([0.0, ref[0]], [0.0, ref[1]])
        self.near_est.set_data([est[0]], [est[1]])
        text = self.status_text(k, t)
        if text == self.shown_status:
            return False
        self.status.set_text(text)
        self.shown_status = text
        return True


def arm_limits(panels_data: Mapping[str, tuple[SimulationResult, RobotParameters]],
               workspace: np.ndarray | None) -> tuple[tuple[float, float], tuple[float, float]]:
    """XY limits holding every base, elbow and TCP of every run, and the workspace, with a margin.

    Parameters
    ----------
    panels_data : mapping of str to (SimulationResult, RobotParameters)
        Each run and its geometry.
    workspace : np.ndarray or None
        The workspace polygon's vertices.

    Returns
    -------
    ((float, float), (float, float))
        ``(x limits, y limits)`` [m].
    """
    points = [] if workspace is None else [np.asarray(workspace, dtype=float)]
    for result, p in panels_data.values():
        q = stack_columns(result, (sig.Q1, sig.Q2))
        rows = np.unique(np.linspace(0, len(q) - 1, min(len(q), 200)).astype(int))
        for q1, q2 in q[rows]:
            if not (np.isfinite(q1) and np.isfinite(q2)):
                continue
            b1, b2 = elbow_positions(p, float(q1), float(q2))
            points.append(np.array([(p.a1x, p.a1y), (p.a2x, p.a2y), b1, b2]))
        points.append(stack_columns(result, sig.TRUE_POSITION))
    cloud = np.vstack(points)
    cloud = cloud[np.all(np.isfinite(cloud), axis=1)]
    low, high = cloud.min(axis=0), cloud.max(axis=0)
    margin = 0.06 * float(np.max(high - low))
    return (float(low[0] - margin), float(high[0] + margin)), (float(low[1] - margin), float(high[1] + margin))
