"""The design's hypotheses checked along a recorded run: gauges in the sets the proofs rest on.

Every check is made on the controller's samples (:mod:`analysis.samples`): x̂_k below is the
state the controller acted on at sample k (the estimate carried over the loop delay to the
application instant; the estimate itself without delay) and x_k the true state at that
instant.

- :func:`shift_step_gauges`: x̂(k+1) − (A x̄*(0|k) + B ū*(0|k)) ∈ Φ, the step recursive
  feasibility rests on (the shifted plan is a feasible start of the next QP);
- :func:`guarantee_checks`: the realised one-step disturbance w_k = x̂_{k+1} − A x̂_k − B u_k
  in W (the tube's invariance needs it), the estimation error x_k − x̂_k in V (the bound on
  the true state needs it), and the true state in x̄* ⊕ Φ ⊕ V;
- :func:`design_for_run`: the sets a run's controller used (the design for its loop delay;
  the compensated RMPC-T has its own Φ, X̄, Ū, Ω).

x̂ − x̄*(0) ∈ Φ itself is a constraint of the QP: it holds whenever the QP is feasible, so
it is no check of the tube; these are.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Any

import numpy as np

from fmus.design.sets.polytope import Polytope
from fmus.runtime.control.stop import STOP_HOLDING
from fmus.runtime.control.tube_mpc import STATUS_FALLBACK_LQR
from fmus.runtime.design_data import COMPENSATED, ControllerDesign, HalfSpaces, compensated
from orchestrator.results import SimulationResult

from . import signals as sig
from .samples import application_rows, controlled_state, sample_rows, stack_columns

__all__ = ["DESIGN_SIZES", "design_for_delay_of", "design_for_run", "design_sizes", "gauge", "guarantee_checks",
           "phi_plus_v", "shift_step_gauges", "true_tube_violations"]


def gauge(hs: HalfSpaces, z: np.ndarray) -> np.ndarray:
    """Minkowski gauge of each row of ``z`` with respect to ``{H z ≤ h}`` (≤ 1: inside).

    Parameters
    ----------
    hs : HalfSpaces
        A set containing the origin in its interior (h > 0).
    z : ndarray
        Points, one per row.

    Returns
    -------
    ndarray
        One gauge per row.
    """
    if not np.all(hs.h > 0):
        raise ValueError("the gauge needs a set with the origin in its interior (h > 0)")
    z = np.atleast_2d(z)
    if not len(z):
        return np.zeros(0)
    with np.errstate(invalid="ignore"):
        g = np.max((z @ hs.H.T) / hs.h, axis=1)
    return np.where(np.isfinite(g), np.maximum(g, 0.0), np.inf)


def design_for_run(design: ControllerDesign, names: Any) -> ControllerDesign:
    """The design a run's controller used: for its loop delay, the compensated variant's if it has its columns.

    Parameters
    ----------
    design : ControllerDesign
        The design file's (paper) design.
    names : container of str
        The run's column names (anything supporting ``in``); a :class:`SimulationResult`
        with ``controller.loop_delay`` also selects the design for that delay.

    Returns
    -------
    ControllerDesign
        :meth:`~fmus.runtime.design_data.ControllerDesign.for_delay` of the run's
        loop delay, and of that :func:`fmus.runtime.design_data.compensated` for a
        run of the disturbance-compensated RMPC-T (:func:`analysis.signals.is_compensated`).

    Raises
    ------
    DesignFileError
        If the design file has no design for the run's loop delay.
    """
    if isinstance(names, SimulationResult):
        design = design_for_delay_of(design, [names])
    return compensated(design) if sig.is_compensated(names) else design


def design_for_delay_of(design: ControllerDesign, results: Any) -> ControllerDesign:
    """The paper design for the loop delay of a set of runs (they share their master and timing).

    Parameters
    ----------
    design : ControllerDesign
        The design file's design.
    results : iterable of SimulationResult
        The runs; the first with ``controller.loop_delay`` decides.

    Returns
    -------
    ControllerDesign
        ``design.for_delay(d)``, or ``design`` for runs without the column.
    """
    for result in results:
        if sig.LOOP_DELAY in result and len(result):
            return design.for_delay(float(result.column(sig.LOOP_DELAY)[-1]))
    return design


def planned_rows(result: SimulationResult) -> np.ndarray:
    """Rows on which the controller acted on its MPC plan: all but those of a standstill hold.

    Parameters
    ----------
    result : SimulationResult
        A run.

    Returns
    -------
    np.ndarray
        One bool per row (``controller.stopping`` != holding; all True without the column).
    """
    if sig.STOPPING not in result:
        return np.ones(len(result), dtype=bool)
    return np.round(result.column(sig.STOPPING)) != STOP_HOLDING


def shift_step_gauges(result: SimulationResult, design: ControllerDesign) -> np.ndarray | None:
    """The gauges w.r.t. Φ of the shift step x̂(k+1) − (A x̄*(0|k) + B ū*(0|k)), one per sample.

    Recursive feasibility rests on this membership: the shifted nominal plan is a feasible
    start for the next QP when the next state the controller acts on lies in its tube. A
    gauge ≤ 1 means inside. Samples on which the controller had no plan (the LQR fallback)
    or solved no next QP (the standstill hold after a controlled stop, :func:`planned_rows`)
    are left out (NaN).

    Parameters
    ----------
    result : SimulationResult
        An MPC run (its nominal state ``xbar_*`` and input ``ubar_*``).
    design : ControllerDesign
        The design the run's controller used (A, B, Φ).

    Returns
    -------
    np.ndarray or None
        One gauge per sample but the last; ``None`` for a run without the MPC's nominal plan.
    """
    if not (sig.is_mpc(result) and all(n in result for n in (*sig.XBAR_STATE, *sig.UBAR, *sig.EST_STATE))):
        return None
    rows = sample_rows(result)
    x_hat = controlled_state(result, rows)
    x_bar, u_bar = (stack_columns(result, names)[rows] for names in (sig.XBAR_STATE, sig.UBAR))
    shifted = x_bar[:-1] @ design.A.T + u_bar[:-1] @ design.B.T
    g = gauge(design.sets["Phi"], x_hat[1:] - shifted)
    had_plan = np.round(result.column(sig.QP_STATUS)[rows][:-1]) != STATUS_FALLBACK_LQR
    planned = planned_rows(result)[rows]
    return np.where(had_plan & planned[:-1] & planned[1:], g, np.nan)


def phi_plus_v(design: ControllerDesign) -> HalfSpaces:
    """An H-representation of an outer bound of Φ_K ⊕ V: Φ_K's rows with h_Φ + h_V(row).

    ``h_V`` is V's support function (one LP per row), computed once per process for each
    content of the two sets (the variants of one design share it), as
    :func:`analysis.figures.set_views.projection_2d` caches its projections. Φ_K's rows are its
    facets, so this is the tightest bound with those normals.
    """
    Phi, V = design.sets["Phi"], design.sets["V"]
    rows, V_H, V_h = (np.ascontiguousarray(a, dtype=float) for a in (Phi.H, V.H, V.h))
    h_v = _support_along(rows.shape, rows.tobytes(), V_H.shape, V_H.tobytes(), V_h.tobytes())
    return HalfSpaces(Phi.H, Phi.h + h_v)


@lru_cache(maxsize=16)
def _support_along(rows_shape: tuple[int, int], rows_bytes: bytes, H_shape: tuple[int, int], H_bytes: bytes,
                   h_bytes: bytes) -> np.ndarray:
    """The support of the set with these bytes of rows and right-hand side along each of the rows given."""
    box = Polytope(np.frombuffer(H_bytes).reshape(H_shape), np.frombuffer(h_bytes))
    h_v = np.array([box.support(row) for row in np.frombuffer(rows_bytes).reshape(rows_shape)])
    h_v.flags.writeable = False  # shared by every caller
    return h_v


def true_tube_violations(result: SimulationResult, design: ControllerDesign, tol: float = 1e-9) -> int | None:
    """Samples whose TRUE state at the application instant violates x̄*(0) ⊕ Φ_K ⊕ V (plan in use).

    Parameters
    ----------
    result : SimulationResult
        An MPC run.
    design : ControllerDesign
        Supplies Φ_K (the compensated variant's for its runs) and V (the predicted state's
        error for a loop with delay).
    tol : float
        Tolerance on the gauge.

    Returns
    -------
    int or None
        The count; ``None`` for a run without the MPC's nominal state.
    """
    if not sig.is_mpc(result) or not all(n in result for n in sig.XBAR_STATE):
        return None
    rows = sample_rows(result)
    applied = application_rows(result, rows)
    rows, applied = rows[applied >= 0], applied[applied >= 0]
    dev = stack_columns(result, sig.TRUE_STATE)[applied] - stack_columns(result, sig.XBAR_STATE)[rows]
    hs = phi_plus_v(design_for_run(design, result))
    with np.errstate(invalid="ignore"):
        v = np.max(dev @ hs.H.T - hs.h, axis=1)
    return int(np.count_nonzero(~(v <= tol) & planned_rows(result)[rows]))


def guarantee_checks(result: SimulationResult, design: ControllerDesign) -> dict[str, Any]:
    """The design's hypotheses along one run, on the controller's samples.

    Parameters
    ----------
    result : SimulationResult
        The run.
    design : ControllerDesign
        The design file's design; A, B, W and V come from its design for the run's loop
        delay (:func:`design_for_run`).

    Returns
    -------
    dict
        ``w_gauge_max`` / ``w_outside_W`` (largest gauge and count of the realised
        w_k = x̂_{k+1} − A x̂_k − B u_k w.r.t. W over consecutive samples; x̂ the state the
        controller acted on, u its ``u_x, u_y``), ``v_gauge_max`` / ``v_outside_V`` (the same
        for the error x_k − x̂_k w.r.t. V, x_k the true state at the application instant),
        ``control_samples`` (how many), ``within_design`` (both gauges ≤ 1 + 1e-9) and
        ``true_tube_violations``.
    """
    design = design_for_run(design, result)
    rows = sample_rows(result)
    xh = controlled_state(result, rows)
    u = stack_columns(result, (sig.U_X, sig.U_Y))[rows]
    w = xh[1:] - xh[:-1] @ design.A.T - u[:-1] @ design.B.T
    applied = application_rows(result, rows)
    x = stack_columns(result, sig.TRUE_STATE)[applied[applied >= 0]]
    gw = gauge(design.sets["W"], w)
    gv = gauge(design.sets["V"], x - xh[applied >= 0])
    w_max = float(np.max(gw)) if gw.size else 0.0
    v_max = float(np.max(gv)) if gv.size else 0.0
    return {
        "w_gauge_max": w_max,
        "w_outside_W": int(np.count_nonzero(gw > 1.0 + 1e-9)),
        "v_gauge_max": v_max,
        "v_outside_V": int(np.count_nonzero(gv > 1.0 + 1e-9)),
        "control_samples": int(len(rows)),
        "within_design": bool(w_max <= 1.0 + 1e-9 and v_max <= 1.0 + 1e-9),
        "true_tube_violations": true_tube_violations(result, design),
    }


#: The sizes :func:`design_sizes` reports: key in the design's ``info``, what it is, its unit.
DESIGN_SIZES = (
    ("U_inner_box", "U inner box |u|", "m/s²"),
    ("Ubar_inner_box", "Ū inner box |u|", "m/s²"),
    ("Xbar_speed_bounds", "X̄ speed bounds |vx|, |vy|", "m/s"),
    ("Phi_half_widths", "Φ half-widths x, y, vx, vy", "m, m/s"),
    ("W_half_widths", "W half-widths x, y, vx, vy", "m, m/s"),
    ("V_half_widths", "V half-widths x, y, vx, vy", "m, m/s"),
)


def design_sizes(design: ControllerDesign) -> dict[str, list[float]]:
    """The sizes of a design's sets a reader compares designs by (:data:`DESIGN_SIZES`).

    Parameters
    ----------
    design : ControllerDesign
        A design or one of its views (a loop delay's, the compensated RMPC-T's: its own Φ,
        X̄ and Ū; U, W and V are the design's).

    Returns
    -------
    dict of str to list of float
        By the keys of :data:`DESIGN_SIZES` the design file has.
    """
    info = dict(design.raw.get("info") or {})
    if design.variant == COMPENSATED:
        info.update((design.raw.get("compensated") or {}).get("info") or {})
    return {key: [float(v) for v in info[key]] for key, _, _ in DESIGN_SIZES if isinstance(info.get(key), list)}
