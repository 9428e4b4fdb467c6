"""Summaries of a Monte-Carlo campaign, from its rows (``campaign.csv``) alone.

:func:`summarise_campaign` (the campaign's ``summary.json``), :func:`format_campaign_table`
(what ``sweep`` prints), :func:`plot_mse_distribution` and :func:`worst_sample`. A row is a
mapping of the campaign file's columns (strings as read, or the values as evaluated): the
fixed columns of :mod:`orchestrator.campaigns.result_file` and the metrics of
:class:`robot_cosim.campaigns.samples.SampleMetrics`.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from . import signals as sig
from .figures.styles import variant_style

__all__ = ["CAMPAIGN_TABLE_NOTES", "QUANTILES", "fault_figures", "format_campaign_table", "format_fault_table",
           "plot_mse_distribution", "summarise_campaign", "worst_sample"]


def _num(value: Any) -> float | None:
    if value is None or value == "":
        return None
    try:
        x = float(value)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) else None


def _truthy(value: Any) -> bool:
    return str(value) in ("1", "True", "true", "1.0")


def _positive(row: Mapping[str, Any], key: str) -> bool:
    x = _num(row.get(key))
    return x is not None and x > 0


QUANTILES = (0.0, 0.05, 0.25, 0.5, 0.75, 0.95, 1.0)


def _quantiles(values: Iterable[float | None]) -> dict[str, float] | None:
    x = np.array([v for v in values if v is not None], dtype=float)
    if not x.size:
        return None
    out = {f"p{int(round(100 * q))}": float(np.quantile(x, q)) for q in QUANTILES}
    out["mean"] = float(np.mean(x))
    return out


def _violating(row: Mapping[str, Any]) -> bool:
    return _positive(row, "violations.state_outside_X") or _positive(row, "violations.torque_over_limit")


def _infeasible(row: Mapping[str, Any]) -> bool:
    return _positive(row, "infeasible_steps") or _positive(row, "qp_failures")


def _badness(row: Mapping[str, Any]) -> tuple:
    counts = sum(_num(row.get(k)) or 0.0 for k in ("violations.state_outside_X", "violations.torque_over_limit",
                                                    "infeasible_steps", "tube_violations"))
    return (row.get("status") != "ok", counts, _num(row.get("mse")) or 0.0)


def worst_sample(rows: Sequence[Mapping[str, Any]], controller: str) -> Mapping[str, Any] | None:
    """The worst row of ``controller``.

    A failed run first, then the most violations (outside X, over τ_max, infeasible, outside
    the tube), then the largest MSE.

    Parameters
    ----------
    rows : sequence of mapping
        Campaign rows (any variants).
    controller : str
        The variant whose rows are ranked.

    Returns
    -------
    mapping or None
        That row; ``None`` if the controller has no row.
    """
    mine = [r for r in rows if r.get("variant") == controller]
    return max(mine, key=_badness) if mine else None


def _outside_design(row: Mapping[str, Any]) -> bool:
    return not _truthy(row.get("within_design"))


def _bad(row: Mapping[str, Any]) -> bool:
    return _violating(row) or _infeasible(row) or row.get("status") != "ok"


def _mass_ratios(rows: Sequence[Mapping[str, Any]], predicate) -> list[float]:
    values = (_num(r.get("plant_mass_ratio")) for r in rows if predicate(r))
    return [v for v in values if v is not None]


def _first_mass_ratio(rows: Sequence[Mapping[str, Any]], predicate) -> float | None:
    values = _mass_ratios(rows, predicate)
    return min(values) if values else None


def _rate(rows: Sequence[Mapping[str, Any]], predicate) -> float | None:
    return sum(1 for r in rows if predicate(r)) / len(rows) if rows else None


def fault_figures(rows: Sequence[Mapping[str, Any]]) -> dict[str, Any] | None:
    """The sensor-fault figures of one controller's rows (None if the rows have no fault columns).

    ``injected`` (samples whose injected fault acted during the run), ``detected``,
    ``false_alarms`` (detected with nothing injected, or before the injected fault acted),
    ``missed`` (injected, never detected) and ``missed_by_kind``, ``not_at_rest`` (detected,
    but the true TCP was not at rest at the end), ``outside_X`` (samples with the true state
    outside X at some row), and the quantiles of
    ``detection_delay_s``, ``time_to_rest_s``, ``stopping_distance_m`` and
    ``max_excursion_m`` over the detected samples (the delay over those that are no false alarm).

    Parameters
    ----------
    rows : sequence of mapping
        Campaign rows of one controller.

    Returns
    -------
    dict or None
    """
    if not any("fault.detected" in r for r in rows):
        return None
    def was_injected(r: Mapping[str, Any]) -> bool:  # the fault acted (one timed after the run's end did not)
        return _num(r.get("fault.injected_time_s")) is not None

    def false_alarm(r: Mapping[str, Any]) -> bool:  # nothing injected, or detected before it acted
        delay = _num(r.get("fault.detection_delay_s"))
        return not was_injected(r) or (delay is not None and delay < -1e-9)

    injected = [r for r in rows if was_injected(r)]
    detected = [r for r in rows if _truthy(r.get("fault.detected"))]
    missed = [r for r in injected if not _truthy(r.get("fault.detected"))]
    by_kind: dict[str, int] = {}
    for r in missed:
        by_kind[str(r.get("fault_injected"))] = by_kind.get(str(r.get("fault_injected")), 0) + 1
    return {
        "injected": len(injected), "detected": len(detected),
        "false_alarms": sum(1 for r in detected if false_alarm(r)),
        "missed": len(missed), "missed_by_kind": by_kind,
        "not_at_rest": sum(1 for r in detected if _num(r.get("fault.time_to_rest_s")) is None),
        "outside_X": sum(1 for r in rows if _positive(r, "violations.state_outside_X")),
        "detection_delay_s": _quantiles(_num(r.get("fault.detection_delay_s")) for r in detected
                                        if not false_alarm(r)),
        **{key: _quantiles(_num(r.get(f"fault.{key}")) for r in detected)
           for key in ("time_to_rest_s", "stopping_distance_m", "max_excursion_m")},
    }


def summarise_campaign(rows: Sequence[Mapping[str, Any]], settings: Mapping[str, Any] | None = None
                       ) -> dict[str, Any]:
    """The campaign summary per controller.

    Per controller: ``samples``, ``completed`` / ``failed`` (co-simulation stopped early),
    ``violation_rate`` (share of samples with a row of the true state outside X or a torque
    over τ_max), ``feasibility_rate`` (share with every QP solved; MPC only),
    ``tube_violation_rate`` (x̂ outside x̄* ⊕ Φ_K at some row: the QP's own constraint),
    ``shift_step_failure_rate`` / ``shift_step_failures`` / ``shift_step_gauge_max`` (samples
    with, count of, and the largest gauge of shift steps outside the tube: the hypothesis
    of recursive feasibility), ``true_tube_violation_rate``
    (x outside x̄* ⊕ Φ_K ⊕ V), ``within_design_rate`` (realised w ∈ W and x − x̂ ∈ V at
    every step), the totals of the counted rows, ``mse`` and ``mse_estimated`` quantiles
    over the completed samples [m²], ``worst_sample`` and, to locate where the guarantees
    stop holding, ``mass_ratio_first_*``: the smallest ``plant_mass_ratio`` of a sample
    outside the design / with a violation or an infeasible QP / failed, and
    ``mass_ratio_last_clean`` the largest with none of those; ``faults``: the sensor-fault
    figures (:func:`fault_figures`).

    Parameters
    ----------
    rows : sequence of mapping
        The rows as read back from ``campaign.csv`` (strings) or as evaluated.
    settings : mapping, optional
        Stored as the summary's ``settings`` (what the campaign was run with).

    Returns
    -------
    dict
        ``{"schema", "controllers": {variant: figures}, "settings"}``.
    """
    controllers = list(dict.fromkeys(r.get("variant") for r in rows))
    per: dict[str, Any] = {}
    for name in controllers:
        mine = [r for r in rows if r.get("variant") == name]
        ok = [r for r in mine if r.get("status") == "ok"]
        mpc = any(_truthy(r.get("mpc")) for r in mine)
        worst = worst_sample(mine, name)

        clean = _mass_ratios(mine, lambda r: not _bad(r))
        per[name] = {
            "samples": len(mine),
            "completed": len(ok),
            "failed": len(mine) - len(ok),
            "violation_rate": _rate(mine, _violating),
            "feasibility_rate": _rate(mine, lambda r: not _infeasible(r)) if mpc else None,
            "tube_violation_rate": _rate(mine, lambda r: _positive(r, "tube_violations")) if mpc else None,
            "shift_step_failure_rate": _rate(mine, lambda r: _positive(r, "shift_step_failures")) if mpc else None,
            "shift_step_failures": int(sum(_num(r.get("shift_step_failures")) or 0 for r in mine)) if mpc else None,
            "shift_step_gauge_max": max((_num(r.get("shift_step_gauge_max")) or 0.0 for r in mine), default=None)
            if mpc else None,
            "true_tube_violation_rate": _rate(mine, lambda r: _positive(r, "true_tube_violations")) if mpc else None,
            "within_design_rate": _rate(mine, lambda r: not _outside_design(r)),
            "reference_admissible_rate": _rate(mine, lambda r: _truthy(r.get("reference_admissible"))),
            "rows_outside_X": int(sum(_num(r.get("violations.state_outside_X")) or 0 for r in mine)),
            "rows_over_tau_max": int(sum(_num(r.get("violations.torque_over_limit")) or 0 for r in mine)),
            "infeasible_steps": int(sum(_num(r.get("infeasible_steps")) or 0 for r in mine)),
            "tube_violation_rows": int(sum(_num(r.get("tube_violations")) or 0 for r in mine)),
            "saturation_steps": int(sum(_num(r.get("saturation_steps")) or 0 for r in mine)),
            "w_gauge_max": max((_num(r.get("w_gauge_max")) or 0.0 for r in mine), default=None),
            "v_gauge_max": max((_num(r.get("v_gauge_max")) or 0.0 for r in mine), default=None),
            "mse": _quantiles(_num(r.get("mse")) for r in ok),
            "mse_estimated": _quantiles(_num(r.get("mse_estimated")) for r in ok),
            "mse_estimated_settled": _quantiles(_num(r.get("mse_estimated_settled")) for r in ok),
            "worst_sample": None if worst is None else {
                "sample_id": int(worst["sample_id"]), "status": worst.get("status"),
                "mse": _num(worst.get("mse")), "error": worst.get("error") or None},
            "mass_ratio_first_outside_design": _first_mass_ratio(mine, _outside_design),
            "mass_ratio_first_violation_or_infeasible":
                _first_mass_ratio(mine, lambda r: _violating(r) or _infeasible(r)),
            "mass_ratio_first_failed": _first_mass_ratio(mine, lambda r: r.get("status") != "ok"),
            "mass_ratio_last_clean": max(clean) if clean else None,
            "faults": fault_figures(mine),
        }
    return {"schema": "rmpct-5r.campaign-summary/1", "controllers": per, "settings": dict(settings or {})}


def _pct(x: float | None) -> str:
    return "-" if x is None else f"{100 * x:.1f} %"


def _sci(x: float | None) -> str:
    return "-" if x is None else f"{x:.3g}"


#: What the campaign table's percentages and MSEs are, printed under it.
CAMPAIGN_TABLE_NOTES = (
    "violations: % of the samples with a row where the true state is outside X or a torque is over τ_max.",
    "feasible: % of the samples whose every QP was solved (MPC only; - for the others).",
    "shift step in tube: % of the samples whose every shift step stays in the tube Φ_K "
    "(the hypothesis of recursive feasibility; MPC only).",
    "in design: % of the samples whose realised disturbance w stays in W and estimation error x − x̂ in V "
    "at every step: the design's hypotheses, outside which its guarantees do not apply.",
    "MSE p5 … max: quantiles of the true-TCP MSE over the completed samples [m²]; "
    "MSE x̂ t≥0.5 s p50: the median of the estimate's MSE over the settled part.",
)


def format_campaign_table(summary: Mapping[str, Any]) -> str:
    """A plain-text table of :func:`summarise_campaign`'s per-controller figures, with what its columns mean.

    Parameters
    ----------
    summary : mapping
        :func:`summarise_campaign`'s result.

    Returns
    -------
    str
        The table, :data:`CAMPAIGN_TABLE_NOTES` under it and, when a fault was injected or
        detected, :func:`format_fault_table`'s table.
    """
    head = ["controller", "samples", "failed", "violations", "feasible", "shift step in tube", "in design",
            "MSE p5", "MSE p50", "MSE p95", "MSE max", "MSE x̂ t≥0.5 s p50"]
    lines = []
    for name, s in summary["controllers"].items():
        mse, settled = s["mse"] or {}, s.get("mse_estimated_settled") or {}
        shift = s.get("shift_step_failure_rate")
        lines.append([sig.label(name), str(s["samples"]), str(s["failed"]), _pct(s["violation_rate"]),
                      _pct(s["feasibility_rate"]), _pct(None if shift is None else 1 - shift),
                      _pct(s["within_design_rate"]), _sci(mse.get("p5")), _sci(mse.get("p50")),
                      _sci(mse.get("p95")), _sci(mse.get("p100")), _sci(settled.get("p50"))])
    widths = [max(len(h), *(len(line[i]) for line in lines)) if lines else len(h) for i, h in enumerate(head)]
    fmt = "  ".join(f"{{:<{w}}}" if i == 0 else f"{{:>{w}}}" for i, w in enumerate(widths))
    out = [fmt.format(*head), fmt.format(*("-" * w for w in widths))]
    out += [fmt.format(*line) for line in lines]
    faults = format_fault_table(summary)
    return "\n".join(out + [""] + list(CAMPAIGN_TABLE_NOTES)) + ("\n\n" + faults if faults else "")


def _spread(q: Mapping[str, float] | None, scale: float = 1.0, digits: int = 0) -> str:
    if not q:
        return "-"
    return "/".join(f"{scale * q[k]:.{digits}f}" for k in ("p50", "p95", "p100"))


def format_fault_table(summary: Mapping[str, Any]) -> str:
    """A plain-text table of the sensor-fault figures per controller.

    Parameters
    ----------
    summary : mapping
        :func:`summarise_campaign`'s result.

    Returns
    -------
    str
        ``''`` if no sample of any controller had a fault injected or detected (a table of
        zeros says nothing).
    """
    head = ["controller", "injected", "detected", "false alarms", "missed", "outside X", "not at rest",
            "delay ms p50/p95/max", "to rest ms p50/p95/max", "stop mm p50/p95/max"]
    lines = []
    for name, s in summary["controllers"].items():
        f = s.get("faults")
        if not f or not (f["injected"] or f["detected"]):
            continue
        missed = str(f["missed"]) + (" (" + ", ".join(f"{k} {v}" for k, v in sorted(f["missed_by_kind"].items()))
                                      + ")" if f["missed"] else "")
        lines.append([sig.label(name), str(f["injected"]), str(f["detected"]), str(f["false_alarms"]), missed,
                      str(f["outside_X"]), str(f["not_at_rest"]), _spread(f["detection_delay_s"], 1e3),
                      _spread(f["time_to_rest_s"], 1e3), _spread(f["stopping_distance_m"], 1e3)])
    if not lines:
        return ""
    widths = [max(len(h), *(len(line[i]) for line in lines)) for i, h in enumerate(head)]
    fmt = "  ".join(f"{{:<{w}}}" if i == 0 else f"{{:>{w}}}" for i, w in enumerate(widths))
    return "\n".join([fmt.format(*head), fmt.format(*("-" * w for w in widths))]
                     + [fmt.format(*line) for line in lines])


def plot_mse_distribution(rows: Sequence[Mapping[str, Any]], path: str | os.PathLike) -> Path:
    """Histogram (log-spaced bins) of the true-TCP MSE of the completed samples per controller.

    Each controller's histogram in its style (:mod:`analysis.figures.styles`), a dotted line at its
    median; the legend right of the axes.

    Parameters
    ----------
    rows : sequence of mapping
        Campaign rows; failed samples and non-positive MSEs are left out.
    path : path-like
        The PNG file, written atomically.

    Returns
    -------
    Path
        The figure's path.
    """
    from .figures import plots
    plt = plots.plt

    controllers = list(dict.fromkeys(r.get("variant") for r in rows))
    data = {c: np.array([v for v in (_num(r.get("mse")) for r in rows
                                     if r.get("variant") == c and r.get("status") == "ok")
                         if v is not None and v > 0]) for c in controllers}
    values = np.concatenate([v for v in data.values() if v.size]) if any(v.size for v in data.values()) else np.zeros(0)
    fig, ax = plt.subplots(figsize=(10.5, 4.5))
    if values.size:
        lo, hi = float(values.min()), float(values.max())
        bins = np.geomspace(lo / 1.05, hi * 1.05, 40) if hi > lo else np.array([lo / 1.1, hi * 1.1])
        for c in controllers:
            if data[c].size:
                style = variant_style(c)
                ax.hist(data[c], bins=bins, histtype="step", lw=1.5, **style.line(
                    label=f"{sig.label(c)} (n = {data[c].size}, median {np.median(data[c]):.2e})"))
                ax.axvline(np.median(data[c]), color=style.color, ls=":", lw=0.8)
        ax.set_xscale("log")
        plots.legend_outside(ax)
    else:
        ax.text(0.5, 0.5, "no completed sample", ha="center", va="center", transform=ax.transAxes)
    ax.set_xlabel("MSE of the true TCP [m²]")
    ax.set_ylabel("samples")
    ax.set_title("Monte-Carlo campaign: MSE distribution per controller")
    ax.grid(True, alpha=0.3)
    return plots.save_figure(fig, path)
