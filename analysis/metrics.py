"""Performance and constraint metrics of one closed-loop run, and their comparison.

:func:`summarise_run` turns a recorded run (:class:`orchestrator.results.SimulationResult`
with the columns of :mod:`analysis.signals`) into a JSON-ready ``dict``. Schema
``rmpct-5r.summary/1`` (units in brackets; ``null`` where a figure does not apply):

=========================  ==========================================================
key                        meaning
=========================  ==========================================================
``schema``                 ``"rmpct-5r.summary/1"``
``controller``             controller name as given (``rmpct``, ``rmpc``, ``ctc``, ...)
``mpc``                    true if the run has the MPC diagnostics columns
``steps``                  number of rows (communication points) in the run
``duration_s``             last minus first time [s]
``skip_time_s``            rows with t < skip_time are left out of the error figures [s]
``rows_evaluated``         rows with t ≥ skip_time and a reference for their time
``mse``                    mean over evaluated rows of |p − r|², p = TRUE TCP
                           (``plant.x/y``), r = the reference at the row's time (the row
                           whose ``reference.preview_time`` is it: the reference leads its
                           preview by the loop delay) [m²]
``mse_estimated``          the same over the controller's samples with p = x̂, the state the
                           controller acted on (its ``x_pred``: the estimate itself without
                           delay), and r at the sample's ``application_time``
                           (:mod:`analysis.samples`) [m²]; null without estimator columns
``mse_estimated_settled``  the same over the samples applied at t ≥ ``settle_time_s`` [m²]
``settle_time_s``          max(skip_time, :data:`SETTLE_TIME`) [s]
``rms_error``              sqrt(mse) [m]
``rms_error_estimated``    sqrt(mse_estimated) [m]
``max_error``              max |p − r| over evaluated rows (true TCP) [m]
``mse_x``, ``mse_y``       per-axis mean squared errors (true TCP) [m²]
``violations``             dict, counted over ALL rows (constraints hold from t = 0):
  ``state_outside_X``      rows whose true state [x, y, vx, vy] violates X by > 1e-9
                           (a row with a non-finite value counts as outside)
  ``state_outside_X_max``  largest violation max(H z − h), 0 if none [m or m/s,
                           as the rows of X are scaled]
  ``torque_over_limit``    rows with |tau1| or |tau2| > tau_max + 1e-9
  ``estimate_outside_X``   rows whose x̂ violates X by > 1e-9; null without x̂
``infeasible_steps``       final value of ``controller.infeasible_steps`` (0 if absent)
``qp_failures``            samples with ``qp_status != 1`` (MPC only, else null; not the samples
                           of a standstill hold, which solve no QP: nor are the solve times)
``saturation_steps``       final value of the running ``controller.saturation_count``
``tube_violations``        samples with x̂ − x̄*(0) ∉ Φ_K (H-rep, 1e-9 tolerance; MPC only; not
                           those of a standstill hold): a QP constraint, 0 when feasible
``shift_step_failures``    steps with x̂(k+1) − (A x̄*(0|k) + B ū*(0|k)) ∉ Φ (gauge > 1 + 1e-9):
                           the hypothesis recursive feasibility rests on (MPC only;
                           steps without a plan are not counted)
``shift_step_gauge_max``   the largest of those gauges (≤ 1: inside) (MPC only)
``hypotheses``             the other hypotheses of the guarantees along the run
                           (:func:`analysis.guarantees.guarantee_checks`): ``w_outside_W``,
                           ``w_gauge_max``, ``v_outside_V``, ``v_gauge_max``,
                           ``control_samples``, ``within_design`` (MPC only, else null)
``design_variant``         ``paper`` or ``compensated``: whose Φ, X̄, Ū, Ω were used
``solve_time_median_s``    median of ``controller.solve_time`` (MPC) or
                           ``controller.compute_time`` (otherwise), over the samples [s]
``solve_time_p99_s``       99th percentile of the same (linear interpolation) [s]
``solve_time_source``      the column the two figures above come from
``compute_time_median_s``  median of ``controller.compute_time`` over the samples [s]
``max_abs_tau``            max over rows and joints of |tau_i| [N.m]
``max_speed``              max over rows of the true TCP speed sqrt(vx² + vy²) [m/s]
``max_abs_vx``, ``max_abs_vy``  max |vx|, |vy| of the true TCP [m/s]
``fault``                  sensor fault and controlled stop (:func:`analysis.faults.fault_summary`);
                           null without the estimator's fault columns
``settings``               the ``settings`` argument, passed through
=========================  ==========================================================

Non-finite numbers are written to JSON as ``null`` by :func:`write_summary_json`. (The module
is a little over 400 lines because the table above is the reference of ``summary.json``.)
:func:`compare` makes the rows of the comparison table, with RMPC-T's MSE reduction
``100·(1 − mse_rmpct / mse_other)`` [%] against every other controller.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from fmus.runtime.design_data import ControllerDesign, HalfSpaces
from orchestrator.files import write_atomic
from orchestrator.results import SimulationResult

from . import signals as sig
from .errors import AnalysisError
from .faults import fault_summary
from .guarantees import design_for_run, guarantee_checks, planned_rows, shift_step_gauges
from .samples import controlled_state, reference_at, sample_rows, stack_columns

__all__ = ["SCHEMA", "SETTLE_TIME", "TOL", "SummaryError", "compare", "read_summary_json", "row_violations",
           "summarise_run", "tracking_error", "write_summary_json"]

SCHEMA = "rmpct-5r.summary/1"
TOL = 1e-9
#: Start of the settled part of a run [s] (the reference's start-up ramp is 0.5 s).
SETTLE_TIME = 0.5


class SummaryError(AnalysisError, ValueError):
    """A result cannot be summarised, or a summary file is malformed."""


def _require(result: SimulationResult, names: tuple[str, ...] | list[str]) -> None:
    missing = [n for n in names if n not in result]
    if missing:
        raise SummaryError(f"the result lacks the column(s) {', '.join(missing)}")


def row_violations(hs: HalfSpaces, z: np.ndarray) -> np.ndarray:
    """max(H z_k − h) per row of ``z`` (shape (rows, n)); +inf for a row with a non-finite entry."""
    if len(z) == 0:
        return np.zeros(0)
    with np.errstate(invalid="ignore"):
        v = np.max(z @ hs.H.T - hs.h, axis=1)
    return np.where(np.isfinite(v), v, np.inf)


def _count_outside(v: np.ndarray) -> int:
    return int(np.count_nonzero(v > TOL))


def _max_violation(v: np.ndarray) -> float:
    finite = v[np.isfinite(v)]
    return float(max(0.0, float(np.max(finite)))) if finite.size else 0.0


def _final_count(result: SimulationResult, name: str) -> int:
    if name not in result or len(result) == 0:
        return 0
    last = result.column(name)[-1]
    return int(round(float(last))) if math.isfinite(last) else 0


def _stat(x: np.ndarray, fn: str) -> float | None:
    x = x[np.isfinite(x)]
    if not x.size:
        return None
    return float(np.median(x)) if fn == "median" else float(np.percentile(x, 99))


def tracking_error(result: SimulationResult, *, estimated: bool = False) -> np.ndarray:
    """Position error p − r per row, shape (rows, 2) [m].

    Parameters
    ----------
    result : SimulationResult
        A recorded run.
    estimated : bool
        Use x̂ (``estimator.x_hat/y_hat``) instead of the true TCP (``plant.x/y``).

    Returns
    -------
    np.ndarray
        ``[x − r_x, y − r_y]`` per row, r the reference at the row's time
        (:func:`analysis.samples.reference_at`: NaN before the first preview for it).
    """
    position = sig.EST_POSITION if estimated else sig.TRUE_POSITION
    _require(result, (*position, *sig.REF_POSITION))
    return stack_columns(result, position) - reference_at(result, result.time)


def summarise_run(result: SimulationResult, design: ControllerDesign, *, controller: str,
                  settings: Mapping[str, Any], skip_time: float = 0.0,
                  checks: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """Summary of one run (schema in the module docstring).

    Parameters
    ----------
    result : SimulationResult
        The recorded run; needs at least :data:`analysis.signals.REQUIRED`.
    design : ControllerDesign
        The design file's design (X, Phi and tau_max come from it; for a run of the
        compensated RMPC-T its own sets are used, :func:`analysis.guarantees.design_for_run`).
    controller : str
        Name recorded in the summary.
    settings : mapping
        Run settings, passed through into ``summary["settings"]``.
    skip_time : float
        Rows with ``t < skip_time`` are left out of the error figures (not out of the
        constraint, timing and count figures).
    checks : mapping, optional
        :func:`analysis.guarantees.guarantee_checks` of this run and design, when the caller
        has them already (a campaign's row holds them too); computed here otherwise.

    Returns
    -------
    dict
        The summary.

    Raises
    ------
    SummaryError
        If a required column is missing or no row has ``t >= skip_time``.
    """
    _require(result, sig.REQUIRED)
    design = design_for_run(design, result)
    if len(result) == 0:
        raise SummaryError("the result has no rows")
    t = result.time
    keep = t >= skip_time - 1e-12 * max(1.0, abs(skip_time))
    if not np.any(keep):
        raise SummaryError(f"no row has t >= skip_time = {skip_time} s (last t = {t[-1]} s)")
    mpc = sig.is_mpc(result)
    has_est = all(n in result for n in sig.EST_STATE)

    e_all = tracking_error(result)
    keep &= np.all(np.isfinite(reference_at(result, t)), axis=1)  # a lead: no reference for the first rows
    if not np.any(keep):
        raise SummaryError("no row has a reference for its own time")
    e = e_all[keep]
    sq = np.sum(e ** 2, axis=1)
    mse = float(np.mean(sq))
    rows = sample_rows(result)
    mse_est = mse_est_settled = None
    if has_est:  # the state each control sample acted on against the reference at its application instant
        applied = result.column(sig.APPLICATION_TIME)[rows] if sig.APPLICATION_TIME in result else t[rows]
        sq_est = np.sum((controlled_state(result, rows)[:, :2] - reference_at(result, applied)) ** 2, axis=1)
        evaluated = (applied >= skip_time - 1e-12 * max(1.0, abs(skip_time))) & np.isfinite(sq_est)
        settled = evaluated & (applied >= max(skip_time, SETTLE_TIME) - 1e-12)
        mse_est = float(np.mean(sq_est[evaluated])) if np.any(evaluated) else None
        mse_est_settled = float(np.mean(sq_est[settled])) if np.any(settled) else None

    X = design.sets["X"]
    v_true = row_violations(X, stack_columns(result, sig.TRUE_STATE))
    taus = np.abs(stack_columns(result, sig.TAUS))
    with np.errstate(invalid="ignore"):
        over = np.any(~(taus <= design.tau_max + TOL), axis=1)
    violations = {
        "state_outside_X": _count_outside(v_true),
        "state_outside_X_max": _max_violation(v_true),
        "torque_over_limit": int(np.count_nonzero(over)),
        "estimate_outside_X": _count_outside(row_violations(X, stack_columns(result, sig.EST_STATE)))
        if has_est else None,
    }

    qp_failures = tube_violations = shift_failures = shift_gauge_max = None
    shift = shift_step_gauges(result, design)
    if shift is not None:
        checked = shift[~np.isnan(shift)]
        shift_failures = int(np.count_nonzero(~(checked <= 1.0 + TOL)))
        shift_gauge_max = float(np.max(checked)) if checked.size else None
    planned = rows[planned_rows(result)[rows]]  # the samples of a standstill hold solve no QP
    if mpc:
        status = result.column(sig.QP_STATUS)[planned]
        qp_failures = int(np.count_nonzero(~(np.round(status) == sig.QP_SOLVED)))
        if has_est and all(n in result for n in sig.XBAR_STATE):
            dev = controlled_state(result, planned) - stack_columns(result, sig.XBAR_STATE)[planned]
            tube_violations = _count_outside(row_violations(design.sets["Phi"], dev))
    timing = sig.SOLVE_TIME if mpc and sig.SOLVE_TIME in result else sig.COMPUTE_TIME
    times = result.column(timing)[planned] if timing in result else np.zeros(0)
    compute = result.column(sig.COMPUTE_TIME)[rows] if sig.COMPUTE_TIME in result else np.zeros(0)
    vel = stack_columns(result, (sig.TRUE_VX, sig.TRUE_VY))

    def finite_max(x: np.ndarray) -> float | None:
        x = x[np.isfinite(x)]
        return float(np.max(x)) if x.size else None

    return {
        "schema": SCHEMA,
        "controller": str(controller),
        "mpc": bool(mpc),
        "steps": int(len(result)),
        "duration_s": float(t[-1] - t[0]),
        "skip_time_s": float(skip_time),
        "rows_evaluated": int(np.count_nonzero(keep)),
        "mse": mse,
        "mse_estimated": mse_est,
        "mse_estimated_settled": mse_est_settled,
        "settle_time_s": max(float(skip_time), SETTLE_TIME),
        "rms_error": math.sqrt(mse) if math.isfinite(mse) else float("nan"),
        "rms_error_estimated": math.sqrt(mse_est) if mse_est is not None and math.isfinite(mse_est) else mse_est,
        "max_error": float(np.max(np.sqrt(sq))),
        "mse_x": float(np.mean(e[:, 0] ** 2)),
        "mse_y": float(np.mean(e[:, 1] ** 2)),
        "violations": violations,
        "infeasible_steps": _final_count(result, sig.INFEASIBLE_STEPS),
        "qp_failures": qp_failures,
        "saturation_steps": _final_count(result, sig.SATURATION_COUNT),
        "tube_violations": tube_violations,
        "shift_step_failures": shift_failures,
        "shift_step_gauge_max": shift_gauge_max,
        "hypotheses": _hypotheses(result, design, checks) if mpc and has_est else None,
        "design_variant": design.variant,
        "solve_time_median_s": _stat(times, "median"),
        "solve_time_p99_s": _stat(times, "p99"),
        "solve_time_source": timing if timing in result else None,
        "compute_time_median_s": _stat(compute, "median"),
        "max_abs_tau": finite_max(taus.ravel()),
        "max_speed": finite_max(np.hypot(vel[:, 0], vel[:, 1])),
        "max_abs_vx": finite_max(np.abs(vel[:, 0])),
        "max_abs_vy": finite_max(np.abs(vel[:, 1])),
        "fault": fault_summary(result),
        "settings": dict(settings or {}),
    }


def _hypotheses(result: SimulationResult, design: ControllerDesign, checks: Mapping[str, Any] | None) -> dict[str, Any]:
    checks = guarantee_checks(result, design) if checks is None else checks
    return {k: checks[k] for k in ("w_outside_W", "w_gauge_max", "v_outside_V", "v_gauge_max", "control_samples",
                                   "within_design")}


def _ordered(names: list[str], reference: str) -> list[str]:
    known = [n for n in (reference, *sig.CONTROLLERS) if n in names]
    known = list(dict.fromkeys(known))
    return known + [n for n in names if n not in known]


def _reduction(ref: Any, other: Any) -> float | None:
    if not isinstance(ref, (int, float)) or not isinstance(other, (int, float)):
        return None
    if not (math.isfinite(ref) and math.isfinite(other)) or other <= 0.0:
        return None
    return 100.0 * (1.0 - ref / other)


def _scaled(value: Any, factor: float) -> float | None:
    return float(value) * factor if isinstance(value, (int, float)) else None


def compare(summaries: Mapping[str, Mapping[str, Any]], reference: str = sig.REFERENCE_CONTROLLER
            ) -> list[dict[str, Any]]:
    """Rows of the comparison table, one per controller.

    Parameters
    ----------
    summaries : mapping of str to dict
        Controller name → summary (as :func:`summarise_run` returns).
    reference : str
        The controller whose MSE reduction is reported (RMPC-T).

    Returns
    -------
    list of dict
        Ordered reference first, then ``rmpc``, ``ctc``, then the others as given. Keys:
        ``controller``, ``label``, ``mse``, ``mse_estimated`` [m²], ``rms_error_mm``,
        ``max_error_mm`` [mm], ``state_outside_X``, ``torque_over_limit``,
        ``tube_violations``, ``shift_step_failures``, ``mse_estimated_settled``, ``infeasible_steps``,
        ``solve_time_median_us``,
        ``solve_time_p99_us`` [µs], ``mse_reduction_pct`` and
        ``mse_estimated_reduction_pct`` = ``100·(1 − mse_ref / mse_other)`` [%] (None on the
        reference's own row, when the reference is absent, or when a value is missing or
        the other MSE is 0).
    """
    ref = summaries.get(reference)
    rows = []
    for name in _ordered(list(summaries), reference):
        s = summaries[name]
        viol = s.get("violations") or {}
        is_other = ref is not None and name != reference
        rows.append({
            "controller": name,
            "label": sig.label(name),
            "mse": s.get("mse"),
            "mse_estimated": s.get("mse_estimated"),
            "mse_estimated_settled": s.get("mse_estimated_settled"),
            "rms_error_mm": _scaled(s.get("rms_error"), 1e3),
            "max_error_mm": _scaled(s.get("max_error"), 1e3),
            "state_outside_X": viol.get("state_outside_X"),
            "torque_over_limit": viol.get("torque_over_limit"),
            "tube_violations": s.get("tube_violations"),
            "shift_step_failures": s.get("shift_step_failures"),
            "infeasible_steps": s.get("infeasible_steps"),
            "solve_time_median_us": _scaled(s.get("solve_time_median_s"), 1e6),
            "solve_time_p99_us": _scaled(s.get("solve_time_p99_s"), 1e6),
            "mse_reduction_pct": _reduction(ref.get("mse"), s.get("mse")) if is_other else None,
            "mse_estimated_reduction_pct":
                _reduction(ref.get("mse_estimated"), s.get("mse_estimated")) if is_other else None,
        })
    return rows


def _json_ready(value: Any) -> Any:
    if isinstance(value, Mapping):
        return {str(k): _json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [_json_ready(v) for v in value]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, Path):
        return str(value)
    return value


def write_summary_json(summary: Mapping[str, Any], path: str | os.PathLike) -> Path:
    """Write ``summary`` to ``path`` atomically (temporary file + ``os.replace``).

    Parameters
    ----------
    summary : mapping
        A summary; numpy scalars and arrays are converted, non-finite floats become null.
    path : path-like
        Target file.

    Returns
    -------
    Path
        ``path``.
    """
    return write_atomic(path, json.dumps(_json_ready(summary), indent=2, allow_nan=False) + "\n")


def read_summary_json(path: str | os.PathLike) -> dict[str, Any]:
    """Read a summary written by :func:`write_summary_json`.

    Parameters
    ----------
    path : path-like
        The file.

    Returns
    -------
    dict
        The summary as written (a non-finite figure reads as ``None``).

    Raises
    ------
    SummaryError
        If the file is missing, not JSON, not an object, or has no ``mse``.
    """
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise SummaryError(f"{path} does not exist") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise SummaryError(f"{path} is not valid JSON: {exc}") from None
    if not isinstance(data, dict) or "mse" not in data:
        raise SummaryError(f"{path} is not a run summary (a JSON object with 'mse')")
    return data
