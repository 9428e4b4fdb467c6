"""The controllers' guarantees on the REAL plant, on the paper's scenario (full 6 s).

One co-simulation per controller (module scope), through the FMUs exactly as
``python -m orchestrator run`` makes it; every figure comes from
:func:`analysis.metrics.summarise_run` (the metric code of ``orchestrator run``) or from
the design's sets applied to the recorded signals.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from analysis import signals as sig
from analysis.metrics import summarise_run
from orchestrator.master import simulate
from robot_cosim.campaign import SampleMetrics, gauge, guarantee_checks, phi_plus_v
from robot_cosim.cli import main as orchestrator_main

from .conftest import paper_scenario

MPC = ("rmpct", "rmpc")
CONTROLLERS = (*MPC, "ctc-nff")
TUBE_TOL = 1e-9  # the tolerance of summarise_run's tube and constraint counts


@pytest.fixture(scope="module")
def runs(project_fmus, design):
    """controller -> (result, summary) on the paper scenario (6 s)."""
    scenario = paper_scenario(project_fmus)
    assert scenario.stop_time - scenario.start_time >= 3.0
    out = {}
    for variant in CONTROLLERS:
        result = simulate(scenario, variant=variant)
        out[variant] = (result, summarise_run(result, design, controller=variant, settings={}))
    return out


def _stack(result, names):
    return np.column_stack([result.column(n) for n in names])


@pytest.mark.parametrize("controller", MPC)
def test_true_state_stays_in_X(runs, design, controller):
    result, summary = runs[controller]
    X = design.sets["X"]
    excess = np.max(_stack(result, sig.TRUE_STATE) @ X.H.T - X.h, axis=1)
    assert len(result) == 600
    assert np.all(excess <= TUBE_TOL), f"{controller}: true state outside X by up to {excess.max():.3g}"
    assert summary["violations"]["state_outside_X"] == 0
    print(f"{controller}: closest approach of the true state to X's boundary {-excess.max():.3g}")


@pytest.mark.parametrize("controller", CONTROLLERS)
def test_torque_within_tau_max_at_every_step(runs, design, controller):
    result, summary = runs[controller]
    tau = np.abs(_stack(result, sig.TAUS))
    assert tau.max() <= design.tau_max + 1e-9, f"{controller}: max |tau| = {tau.max():.6g} N.m"
    assert summary["violations"]["torque_over_limit"] == 0


@pytest.mark.parametrize("controller", MPC)
def test_estimated_state_stays_in_the_tube(runs, design, controller):
    """x̂ − x̄*(0) ∈ Φ_K by Φ_K's H-representation, at every step."""
    result, summary = runs[controller]
    dev = _stack(result, sig.EST_STATE) - _stack(result, sig.XBAR_STATE)
    Phi = design.sets["Phi"]
    excess = np.max(dev @ Phi.H.T - Phi.h, axis=1)
    used = gauge(Phi, dev)
    assert np.all(excess <= TUBE_TOL), (f"{controller}: x̂ leaves the tube by up to {excess.max():.3g} "
                                        f"(at t = {result.time[np.argmax(excess)]:.2f} s)")
    assert summary["tube_violations"] == 0
    print(f"{controller}: largest gauge of x̂ − x̄* in Φ_K: {used.max():.3f}")


@pytest.mark.parametrize("controller", MPC)
def test_true_state_stays_in_the_tube_plus_estimation_error(runs, design, controller):
    """x − x̄*(0) ∈ Φ_K ⊕ V (support functions), and x − x̂ ∈ V, at every step."""
    result, _ = runs[controller]
    dev = _stack(result, sig.TRUE_STATE) - _stack(result, sig.XBAR_STATE)
    bound = phi_plus_v(design)
    excess = np.max(dev @ bound.H.T - bound.h, axis=1)
    v = _stack(result, sig.TRUE_STATE) - _stack(result, sig.EST_STATE)
    v_gauge = gauge(design.sets["V"], v)
    checks = guarantee_checks(result, design)
    assert np.all(excess <= TUBE_TOL), f"{controller}: x − x̄* leaves Φ_K ⊕ V by up to {excess.max():.3g}"
    assert v_gauge.max() <= 1.0 + 1e-9, f"{controller}: |x − x̂| exceeds V (gauge {v_gauge.max():.4f})"
    assert checks["true_tube_violations"] == 0
    # the design's hypothesis behind the tube: every realised one-step disturbance is in W
    assert checks["w_gauge_max"] <= 1.0, f"{controller}: realised w outside W (gauge {checks['w_gauge_max']:.3f})"
    print(f"{controller}: gauges along the run: w in W {checks['w_gauge_max']:.3f}, "
          f"x − x̂ in V {v_gauge.max():.3f}")


@pytest.mark.parametrize("controller", MPC)
def test_every_qp_is_feasible(runs, controller):
    result, summary = runs[controller]
    status = result.column(sig.QP_STATUS)
    bad = np.flatnonzero(np.round(status) != sig.QP_SOLVED)
    assert bad.size == 0, (f"{controller}: {bad.size} QPs not solved, first at t = {result.time[bad[0]]:.2f} s "
                           f"(status {status[bad[0]]:g})")
    assert summary["qp_failures"] == 0 and summary["infeasible_steps"] == 0


def test_rmpct_tracks_better_than_rmpc_and_ctc_without_feedforward(runs):
    """Measured (6 s): true-TCP MSE RMPC-T 4.3e-5, RMPC 4.7e-3, CTC-nff 5.7e-5 m²; of x̂
    5.0e-7, 4.6e-3, 4.7e-6 m². The true-TCP MSE of RMPC-T and of the tuned CTC sit on
    the estimation-bias floor (≈ 4e-5 m², DESIGN §8), so that margin is smaller; the MSE
    of x̂ shows the controllers' own difference."""
    mse = {name: runs[name][1]["mse"] for name in CONTROLLERS}
    est = {name: runs[name][1]["mse_estimated"] for name in CONTROLLERS}
    text = (", ".join(f"{name} {value:.3g}" for name, value in mse.items()) + " m² (true TCP); "
            + ", ".join(f"{name} {value:.3g}" for name, value in est.items()) + " m² (x̂)")
    assert mse["rmpct"] < 0.5 * mse["rmpc"], f"MSE: {text}"
    assert est["rmpct"] < 0.5 * est["rmpc"], f"MSE: {text}"
    assert mse["rmpct"] < 0.85 * mse["ctc-nff"], f"MSE: {text}"
    assert est["rmpct"] < 0.5 * est["ctc-nff"], f"MSE: {text}"
    print(f"MSE on the paper scenario: {text}; RMPC-T reduction (true TCP) vs RMPC "
          f"{100 * (1 - mse['rmpct'] / mse['rmpc']):.1f} %, vs CTC without feedforward "
          f"{100 * (1 - mse['rmpct'] / mse['ctc-nff']):.1f} %")


def test_same_metric_code_as_orchestrator_run_and_the_campaign(runs, project_fmus, design, tmp_path, capsys):
    """``orchestrator run`` and the campaign's per-sample metrics give the same figures."""
    code = orchestrator_main(["run", "--controller", "rmpct", "--no-build", "--fmu-dir", str(project_fmus),
                              "--out", str(tmp_path / "run")])
    capsys.readouterr()
    assert code == 0
    written = json.loads((tmp_path / "run" / "rmpct" / "summary.json").read_text())
    result, summary = runs["rmpct"]
    for key in ("mse", "mse_estimated", "max_error", "tube_violations", "infeasible_steps", "qp_failures"):
        assert written[key] == pytest.approx(summary[key], rel=1e-12, abs=0), key
    assert written["violations"] == summary["violations"]
    scenario = paper_scenario(project_fmus).with_variant("rmpct")
    row = SampleMetrics(str(project_fmus / "design.json"))(
        result, {"variant": "rmpct", "parameters": {}, "scenario": scenario})
    assert row["mse"] == summary["mse"] and row["violations.state_outside_X"] == 0
    assert row["within_design"] and row["reference_admissible"]
