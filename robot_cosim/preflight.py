"""Checks made before a co-simulation starts: is the scenario's reference admissible.

The tube MPC can only promise its guarantees for a reference whose state stays in the
tightened set X̄, whose acceleration stays in Ū and whose positions are admissible steady
states ((x_s(θ), θ) ∈ Ω). The check is made on what the reference *does*, whatever FMU
produces it: :mod:`.reference_samples` runs the component that drives the controller's
preview inputs alone and records every preview point it publishes, and
:func:`admissibility_violation` holds every point to the sets of a variant's design.

:func:`check_reference` does it per variant: an MPC variant with a violation is refused
(:class:`InadmissibleReferenceError`, naming the variant, its design, the set, the time, the
excess and the likely fix); a variant without an MPC (the CTCs: no guarantee to keep) gets a
warning instead, but is refused like every variant when the reference leaves the workspace X
itself. A reference that cannot be sampled on its own (its outputs depend on inputs, its
FMU fails) is reported *unchecked*, never passed silently.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from fmus.runtime.design_data import COMPENSATED, ControllerDesign, HalfSpaces
from orchestrator.scenario import Scenario

from .errors import RobotCosimError
from .reference_samples import ReferenceSamples, sample_reference

__all__ = ["ADMITTED", "UNCHECKED", "WARNED", "InadmissibleReferenceError", "ReferenceCheck", "Violation",
           "admissibility_violation", "check_reference"]

#: The outcomes of :func:`check_reference` (a refusal raises).
ADMITTED, WARNED, UNCHECKED = "admitted", "warning", "unchecked"
#: Tolerance on every row of a set.
TOL = 1e-9


class InadmissibleReferenceError(RobotCosimError, ValueError):
    """The scenario's reference leaves the admissible set of a variant's design."""


@dataclass(frozen=True)
class Violation:
    """The first preview point outside a set.

    Attributes
    ----------
    time : float
        The time the point is for [s].
    what : str
        The quantity checked (``state (x, y, vx, vy)``, ...).
    set_name : str
        The set's name in words.
    values : tuple of float
        The quantity's values.
    excess : float
        The largest ``H z − h`` of the point.
    fix : str
        The likely fix, from the kind of row violated (position, speed or acceleration).
    workspace : bool
        Whether the violated set is the workspace X itself (refused for every variant).
    """

    time: float
    what: str
    set_name: str
    values: tuple[float, ...]
    excess: float
    fix: str
    workspace: bool = False

    def describe(self) -> str:
        """One line: where and by how much, and the fix."""
        values = ", ".join(f"{v:.4g}" for v in self.values)
        return (f"at t = {self.time:.3f} s its {self.what} = ({values}) leaves {self.set_name} by "
                f"{self.excess:.3g}; {self.fix}")


@dataclass(frozen=True)
class ReferenceCheck:
    """The outcome of :func:`check_reference` for one variant.

    Attributes
    ----------
    variant : str or None
        The variant checked.
    status : str
        :data:`ADMITTED`, :data:`WARNED` (a variant without an MPC whose reference leaves the
        MPC's sets) or :data:`UNCHECKED` (the reference could not be sampled).
    points : int
        Preview points checked.
    message : str
        One line for a warning or an unchecked reference ("" when admitted).
    """

    variant: str | None
    status: str
    points: int
    message: str = ""

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready fields (for a run's summary)."""
        return {"status": self.status, "points": self.points, "message": self.message}


def _row_excess(hs: HalfSpaces, z: np.ndarray) -> np.ndarray:
    """(n, rows) of ``H z − h``."""
    with np.errstate(invalid="ignore"):
        return z @ hs.H.T - hs.h


def _fix(kind: str, row: np.ndarray, workspace: bool) -> str:
    if kind == "acceleration":
        return "its acceleration is too high: slow it down or smooth it (a lower frequency or amplitude, a " \
               "longer start-up ramp)"
    if kind == "state" and np.any(np.abs(row[2:4]) > 0.0):
        return "it is too fast there: slow it down (a lower frequency or amplitude)"
    where = "it is outside the workspace there" if workspace else "it comes too close to the workspace edge there"
    return f"{where}: move it inward (its centre) or reduce its amplitude"


#: The sets :func:`admissibility_violation` can hold a reference to.
SETS = ("X", "Xbar", "Ubar", "Omega")


def _first_of_each_time(samples: ReferenceSamples) -> np.ndarray | None:
    """The positions (in publishing order) of each time's first point, if every later point of a time repeats it.

    A reference publishes the point for one time at several steps (the preview is a window
    that slides by one point a step); checking the first of equal points decides for all of
    them. ``None`` (check every point) when no time repeats, or a repeat differs from the
    first point of its time in any bit.
    """
    _, first, inverse = np.unique(samples.times, return_index=True, return_inverse=True)
    points = samples.points
    if len(first) == len(samples.times) or points.dtype != np.float64:
        return None
    bits = np.ascontiguousarray(points).view(np.uint64)
    if not np.array_equal(bits, bits[first[inverse.ravel()]]):
        return None
    return np.sort(first)


def admissibility_violation(samples: ReferenceSamples, design: ControllerDesign, tol: float = TOL,
                            sets: tuple[str, ...] = SETS) -> Violation | None:
    """The first preview point (in time) outside X, X̄, Ū or Ω's steady states.

    Parameters
    ----------
    samples : ReferenceSamples
        The points.
    design : ControllerDesign
        Supplies X, X̄, Ū and Ω.
    tol : float
        Tolerance on every row.
    sets : tuple of str
        The sets checked, some of :data:`SETS`.

    Returns
    -------
    Violation or None
        The earliest violation, X before the others at the same point; ``None`` if every
        point is admissible.
    """
    if not len(samples.points):
        return None
    kept = _first_of_each_time(samples)  # the repeats of a point decide as their first
    times, p = (samples.times, samples.points) if kept is None else (samples.times[kept], samples.points[kept])
    state, accel = p[:, :4], p[:, 4:6]
    steady = np.column_stack([p[:, 0], p[:, 1], np.zeros(len(p)), np.zeros(len(p)), p[:, 0], p[:, 1]])
    every = {
        "X": ("state (x, y, vx, vy)", "state", state, design.sets["X"], "the workspace X", True),
        "Xbar": ("state (x, y, vx, vy)", "state", state, design.sets["Xbar"], "the tightened state set X̄", False),
        "Ubar": ("acceleration (ax, ay)", "acceleration", accel, design.sets["Ubar"], "the tightened input set Ū",
                 False),
        "Omega": ("steady state at (x, y)", "position", steady, design.sets["Omega"],
                  "the invariant set for tracking Ω (λ-contracted steady states)", False),
    }
    checks = [every[name] for name in SETS if name in sets]
    order = np.argsort(times, kind="stable")
    best: tuple[int, int] | None = None  # (position in time order, check)
    excesses = []
    for c, (_, _, z, hs, _, _) in enumerate(checks):
        rows = _row_excess(hs, z)
        worst = np.max(rows, axis=1)
        excesses.append(rows)
        bad = ~(worst <= tol)
        if np.any(bad[order]):
            first = int(np.argmax(bad[order]))
            if best is None or first < best[0]:
                best = (first, c)
    if best is None:
        return None
    i, c = int(order[best[0]]), best[1]
    what, kind, z, hs, name, workspace = checks[c]
    rows = excesses[c][i]
    row = int(np.nanargmax(np.where(np.isfinite(rows), rows, np.inf)))
    excess = float(rows[row]) if math.isfinite(rows[row]) else math.inf
    values = tuple(float(v) for v in (z[i][:2] if kind == "position" else z[i]))
    return Violation(float(times[i]), what, name, values, excess, _fix(kind, hs.H[row], workspace), workspace)


def _design_words(design: ControllerDesign) -> str:
    sets = "the disturbance-compensated RMPC-T's sets" if design.variant == COMPENSATED else "RMPC-T's and RMPC's sets"
    return f"{sets}, loop delay {design.loop_delay * 1000:g} ms"


def check_reference(scenario: Scenario, design: ControllerDesign, *, mpc: bool = True,
                    tol: float = TOL) -> ReferenceCheck:
    """Check the reference of one variant against its design's sets.

    Parameters
    ----------
    scenario : Scenario
        One variant of the system (``scenario.variant`` names it in messages).
    design : ControllerDesign
        The variant's design (its loop delay's, the compensated one for RMPC-T+DC).
    mpc : bool
        Whether the variant's controller is an MPC that keeps the sets' guarantees; a
        variant without one is warned of a violation of X̄, Ū or Ω, not refused.
    tol : float
        Tolerance on every row.

    Returns
    -------
    ReferenceCheck
        Admitted, warned or unchecked (with the number of preview points checked).

    Raises
    ------
    InadmissibleReferenceError
        For an MPC variant whose reference leaves a set, or any variant whose reference
        leaves the workspace X: naming the variant, its design, the time, the set, the
        excess and the likely fix.
    """
    label = f"variant {scenario.variant}" if scenario.variant else "the run"
    samples = sample_reference(scenario, design)
    if samples is None:
        return ReferenceCheck(scenario.variant, ADMITTED, 0)
    if isinstance(samples, str):
        return ReferenceCheck(scenario.variant, UNCHECKED, 0,
                              f"{label}: the reference is unchecked against the design's sets: {samples}")
    violation = admissibility_violation(samples, design, tol, sets=("X",)) or \
        admissibility_violation(samples, design, tol, sets=SETS[1:])
    if violation is None:
        return ReferenceCheck(scenario.variant, ADMITTED, len(samples.times))
    text = f"{label}: the reference of component '{samples.source}' {violation.describe()}"
    if mpc or violation.workspace:
        raise InadmissibleReferenceError(f"{text} (design: {_design_words(design)})")
    return ReferenceCheck(scenario.variant, WARNED, len(samples.times),
                          f"{text} (the MPCs' design: {_design_words(design)}); its controller keeps no "
                          "guarantee to break")
