"""Metrics of a run on synthetic results whose expected numbers are computed by hand."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from analysis import signals as sig
from analysis.metrics import SCHEMA, SummaryError, compare, read_summary_json, summarise_run, write_summary_json
from fmus.runtime.design_data import design_from_dict

from . import SPEED_MAX, TAU_MAX, replace_column, synthetic_design_dict, synthetic_result


@pytest.fixture(scope="module")
def design():
    return design_from_dict(synthetic_design_dict())


def summary(result, design, **kwargs):
    kwargs.setdefault("controller", "rmpct")
    kwargs.setdefault("settings", {"scenario": "sine"})
    return summarise_run(result, design, **kwargs)


def test_constant_offset_gives_hand_computed_errors(design):
    s = summary(synthetic_result(offset=(0.003, 0.0), est_offset=(0.0, 0.001)), design)
    assert s["schema"] == SCHEMA and s["controller"] == "rmpct" and s["mpc"] is True
    assert s["mse"] == pytest.approx(9e-6, rel=1e-9)
    assert s["mse_x"] == pytest.approx(9e-6, rel=1e-9)
    assert s["mse_y"] == pytest.approx(0.0, abs=1e-18)
    assert s["rms_error"] == pytest.approx(3e-3, rel=1e-9)
    assert s["max_error"] == pytest.approx(3e-3, rel=1e-9)
    assert s["mse_estimated"] == pytest.approx(1e-6, rel=1e-9)
    assert s["steps"] == 201 and s["rows_evaluated"] == 201
    assert s["duration_s"] == pytest.approx(2.0)
    assert s["settings"] == {"scenario": "sine"}
    assert s["violations"] == {"state_outside_X": 0, "state_outside_X_max": 0.0,
                               "torque_over_limit": 0, "estimate_outside_X": 0}
    assert (s["infeasible_steps"], s["qp_failures"], s["saturation_steps"], s["tube_violations"]) == (0, 0, 0, 0)
    assert s["max_abs_tau"] == pytest.approx(5.0, rel=1e-3)
    assert s["max_speed"] == pytest.approx(0.1 * 2 * math.pi, rel=1e-9)


def test_diagonal_offset_mixes_axes(design):
    s = summary(synthetic_result(offset=(0.003, -0.004)), design)
    assert s["mse"] == pytest.approx(25e-6, rel=1e-9)
    assert s["max_error"] == pytest.approx(5e-3, rel=1e-9)
    assert (s["mse_x"], s["mse_y"]) == (pytest.approx(9e-6), pytest.approx(16e-6))


def test_skip_time_leaves_out_the_start(design):
    base = synthetic_result(offset=(0.0, 0.0))
    t = base.time
    x = base.column(sig.REF_X) + np.where(t < 1.0 - 1e-12, 0.01, 0.002)  # 10 mm before 1 s, 2 mm from 1 s
    run = replace_column(base, sig.TRUE_X, x)
    late = summary(run, design, skip_time=1.0)
    assert late["rows_evaluated"] == 101 and late["skip_time_s"] == 1.0
    assert late["mse"] == pytest.approx(4e-6, rel=1e-9)
    whole = summary(run, design)
    assert whole["mse"] == pytest.approx((100 * 1e-4 + 101 * 4e-6) / 201, rel=1e-9)
    with pytest.raises(SummaryError, match="skip_time"):
        summary(run, design, skip_time=5.0)


def test_torque_over_limit_is_counted(design):
    base = synthetic_result()
    tau = base.column(sig.TAU1).copy()
    tau[10] = TAU_MAX + 0.5
    tau[20] = -(TAU_MAX + 1e-3)
    tau[30] = TAU_MAX            # on the limit: fine
    tau[40] = TAU_MAX + 1e-12    # within the 1e-9 tolerance: fine
    s = summary(replace_column(base, sig.TAU1, tau), design)
    assert s["violations"]["torque_over_limit"] == 2
    assert s["max_abs_tau"] == pytest.approx(TAU_MAX + 0.5)


def test_state_outside_X_is_counted(design):
    base = synthetic_result()
    vx = base.column(sig.TRUE_VX).copy()
    vx[5], vx[6] = SPEED_MAX + 0.5, -(SPEED_MAX + 0.25)
    run = replace_column(base, sig.TRUE_VX, vx)
    x = run.column(sig.TRUE_X).copy()
    x[7] = 0.31  # X: x <= 0.3
    run = replace_column(run, sig.TRUE_X, x)
    s = summary(run, design)
    assert s["violations"]["state_outside_X"] == 3
    assert s["violations"]["state_outside_X_max"] == pytest.approx(0.5)
    assert s["violations"]["estimate_outside_X"] == 0  # the estimate was not touched
    y = run.column(sig.TRUE_Y).copy()
    y[8] = float("nan")  # an unknown state is not known to be inside
    assert summary(replace_column(run, sig.TRUE_Y, y), design)["violations"]["state_outside_X"] == 4


def test_mpc_diagnostics(design):
    run = synthetic_result()
    status = np.ones(len(run))
    status[[3, 4]] = [-1, -2]
    run = replace_column(run, sig.QP_STATUS, status)
    run = replace_column(run, sig.INFEASIBLE_STEPS, np.r_[np.zeros(3), np.full(len(run) - 3, 2.0)])
    run = replace_column(run, sig.SATURATION_COUNT, np.r_[np.zeros(50), np.full(len(run) - 50, 7.0)])
    xbar = run.column(sig.XBAR_X).copy()
    xbar[9] -= 0.02  # x̂ − x̄ = 0.02 > Φ's 0.01
    xbar[10] -= 0.0099  # inside Φ
    run = replace_column(run, sig.XBAR_X, xbar)
    times = np.arange(1, len(run) + 1) * 1e-6
    run = replace_column(run, sig.SOLVE_TIME, times)
    s = summary(run, design)
    assert s["qp_failures"] == 2
    assert s["infeasible_steps"] == 2
    assert s["saturation_steps"] == 7
    assert s["tube_violations"] == 1
    assert s["solve_time_source"] == sig.SOLVE_TIME
    assert s["solve_time_median_s"] == pytest.approx(101e-6)
    assert s["solve_time_p99_s"] == pytest.approx(1e-6 + 0.99 * 200e-6)
    assert s["compute_time_median_s"] == pytest.approx(40e-6)


def test_ctc_has_no_mpc_figures(design):
    s = summary(synthetic_result(mpc=False), design, controller="ctc")
    assert s["mpc"] is False
    assert s["qp_failures"] is None and s["tube_violations"] is None
    assert s["infeasible_steps"] == 0
    assert s["solve_time_source"] == sig.COMPUTE_TIME
    assert s["solve_time_median_s"] == pytest.approx(40e-6)


def test_missing_columns_are_reported(design):
    run = synthetic_result()
    keep = [n for n in run.names if n != sig.TRUE_Y]
    from orchestrator.results import SimulationResult
    cut = SimulationResult(run.time, keep, np.column_stack([run.column(n) for n in keep]))
    with pytest.raises(SummaryError, match="plant.y"):
        summary(cut, design)


def test_compare_percentages():
    summaries = {"ctc": {"mse": 1.25e-4, "mse_estimated": 2e-5, "rms_error": 0.011},
                 "rmpct": {"mse": 1e-4, "mse_estimated": 1e-5, "rms_error": 0.01,
                           "solve_time_median_s": 8e-6, "violations": {"state_outside_X": 0}},
                 "rmpc": {"mse": 2e-4, "mse_estimated": None}}
    rows = compare(summaries)
    assert [r["controller"] for r in rows] == ["rmpct", "rmpc", "ctc"]
    by = {r["controller"]: r for r in rows}
    assert by["rmpct"]["mse_reduction_pct"] is None
    assert by["rmpc"]["mse_reduction_pct"] == pytest.approx(50.0)
    assert by["rmpc"]["mse_estimated_reduction_pct"] is None
    assert by["ctc"]["mse_reduction_pct"] == pytest.approx(20.0)
    assert by["ctc"]["mse_estimated_reduction_pct"] == pytest.approx(50.0)
    assert by["rmpct"]["rms_error_mm"] == pytest.approx(10.0)
    assert by["rmpct"]["solve_time_median_us"] == pytest.approx(8.0)
    assert by["rmpct"]["state_outside_X"] == 0
    without = compare({"ctc": summaries["ctc"]})
    assert without[0]["mse_reduction_pct"] is None


def test_summary_json_round_trip(design, tmp_path):
    s = summary(synthetic_result(), design)
    s["extra"] = np.float64("nan")
    path = write_summary_json(s, tmp_path / "summary.json")
    assert [p.name for p in tmp_path.iterdir()] == ["summary.json"]  # no temp file left
    back = read_summary_json(path)
    assert back["extra"] is None
    assert back["mse"] == s["mse"] and back["violations"] == s["violations"]
    json.loads(path.read_text())  # strict JSON (no NaN)
    (tmp_path / "bad.json").write_text("{not json")
    with pytest.raises(SummaryError, match="not valid JSON"):
        read_summary_json(tmp_path / "bad.json")
    (tmp_path / "other.json").write_text("[1, 2]")
    with pytest.raises(SummaryError, match="not a run summary"):
        read_summary_json(tmp_path / "other.json")
