"""The controllers' guarantees on the REAL plant, on the paper's scenario (full 6 s), under both masters.

One co-simulation per controller and master (module scope), through the FMUs exactly as
``python -m orchestrator run [--master jacobi]`` makes it: our Gauss-Seidel master at 10 ms
(no loop delay), and the Jacobi-ready configuration (1 ms steps, the controller computing
1 ms after each estimate and acting 1 ms later on the state it predicted over the 2 ms, with
the design for that delay). Every figure comes from :func:`analysis.metrics.summarise_run`
(the metric code of ``orchestrator run``) or from the design's sets applied to the recorded
signals on the controller's samples, found here by the time grid alone.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from analysis import signals as sig
from analysis.guarantees import design_for_run, gauge, guarantee_checks, phi_plus_v, shift_step_gauges
from analysis.metrics import summarise_run
from orchestrator.master import simulate
from robot_cosim.campaigns.samples import SampleMetrics
from robot_cosim.cli import main as orchestrator_main

from .conftest import paper_scenario

MPC = ("rmpct", "rmpc", "rmpct-dc")
CONTROLLERS = (*MPC, "ctc", "ctc-nff")
TUBE_TOL = 1e-9  # the tolerance of summarise_run's tube and constraint counts


@pytest.fixture(scope="module", params=["gauss-seidel", "jacobi"])
def master(request):
    """The master: ours (Gauss-Seidel at 10 ms) or Jacobi (the Jacobi-ready configuration)."""
    return request.param


@pytest.fixture(scope="module")
def runs(project_fmus, design, master):
    """controller -> (result, summary) on the paper scenario (6 s)."""
    scenario = paper_scenario(project_fmus, master=master)
    assert scenario.stop_time - scenario.start_time >= 3.0
    assert scenario.step_size == (0.001 if master == "jacobi" else 0.01)
    out = {}
    for variant in CONTROLLERS:
        result = simulate(scenario, variant=variant)
        out[variant] = (result, summarise_run(result, design, controller=variant, settings={}))
    return out


def _stack(result, names):
    return np.column_stack([result.column(n) for n in names])


def _samples(result):
    """The controller's sample rows and the rows of their application instants, from the time grid.

    Gauss-Seidel at 10 ms: every row, acting at once. Jacobi at 1 ms: the estimator reads at rows
    1, 11, 21, ... (``sample_offset`` 1 ms), the controller computes on rows 2, 12, 22, ... (1 ms
    after each estimate) and its torque acts one row later.
    """
    step = result.time[1] - result.time[0]
    if abs(step - 0.01) < 1e-12:
        rows = np.arange(len(result))
        return rows, rows
    rows = np.arange(2, len(result) - 1, 10)
    return rows, rows + 1


def _acted_on(result, rows):
    """The state the controller acted on: its prediction (the estimate itself without delay)."""
    predicted = _stack(result, sig.PRED_STATE)[rows]
    if np.all(result.column(sig.LOOP_DELAY) == 0.0):
        np.testing.assert_array_equal(predicted, _stack(result, sig.EST_STATE)[rows])
    return predicted


@pytest.mark.parametrize("controller", MPC)
def test_true_state_stays_in_X(runs, design, controller):
    result, summary = runs[controller]
    X = design_for_run(design, result).sets["X"]
    excess = np.max(_stack(result, sig.TRUE_STATE) @ X.H.T - X.h, axis=1)
    assert len(result) in (600, 6000)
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
def test_shift_step_stays_in_the_tube(runs, design, controller):
    """x̂(k+1) − (A x̄*(0|k) + B ū*(0|k)) ∈ Φ at every step: what recursive feasibility rests on.

    (x̂ − x̄*(0) ∈ Φ itself is a constraint of the QP: it holds whenever the QP is feasible,
    so it cannot catch a tube built for the wrong disturbance; this membership can.)
    """
    result, summary = runs[controller]
    used = design_for_run(design, result)
    rows, _ = _samples(result)
    x_hat = _acted_on(result, rows)
    x_bar, u_bar = (_stack(result, names)[rows] for names in (sig.XBAR_STATE, sig.UBAR))
    shift = x_hat[1:] - (x_bar[:-1] @ used.A.T + u_bar[:-1] @ used.B.T)
    g = gauge(used.sets["Phi"], shift)
    assert np.all(g <= 1.0 + TUBE_TOL), (f"{controller}: the shift step leaves the tube (gauge {g.max():.4f} "
                                         f"at t = {result.time[rows[1 + np.argmax(g)]]:.3f} s)")
    np.testing.assert_allclose(shift_step_gauges(result, used), g, rtol=0, atol=0)
    assert summary["shift_step_failures"] == 0 and summary["shift_step_gauge_max"] == pytest.approx(g.max())
    assert summary["tube_violations"] == 0  # the QP's own constraint, for completeness
    print(f"{controller}: largest gauge of the shift step in its tube: {g.max():.3f} (loop delay "
          f"{used.loop_delay * 1000:g} ms)")


@pytest.mark.parametrize("controller", MPC)
def test_true_state_stays_in_the_tube_plus_estimation_error(runs, design, controller):
    """x − x̄*(0) ∈ Φ_K ⊕ V (support functions), and x − x̂ ∈ V, at every sample's application instant.

    x is the true state at the instant the sample's torque starts to act, x̂ the state the
    controller acted on; with a loop delay V is the design's bound of the prediction's error.
    """
    result, _ = runs[controller]
    used = design_for_run(design, result)
    rows, applied = _samples(result)
    true = _stack(result, sig.TRUE_STATE)[applied]
    dev = true - _stack(result, sig.XBAR_STATE)[rows]
    bound = phi_plus_v(used)
    excess = np.max(dev @ bound.H.T - bound.h, axis=1)
    x_hat = _acted_on(result, rows)
    v_gauge = gauge(used.sets["V"], true - x_hat)
    w = x_hat[1:] - x_hat[:-1] @ used.A.T - _stack(result, (sig.U_X, sig.U_Y))[rows][:-1] @ used.B.T
    checks = guarantee_checks(result, design)
    assert np.all(excess <= TUBE_TOL), f"{controller}: x − x̄* leaves Φ_K ⊕ V by up to {excess.max():.3g}"
    assert v_gauge.max() <= 1.0 + 1e-9, f"{controller}: |x − x̂| exceeds V (gauge {v_gauge.max():.4f})"
    assert checks["true_tube_violations"] == 0 and checks["control_samples"] == 600
    # the design's hypothesis behind the tube: every realised one-step disturbance is in W
    assert gauge(used.sets["W"], w).max() == pytest.approx(checks["w_gauge_max"], rel=1e-12)
    assert checks["w_gauge_max"] <= 1.0, f"{controller}: realised w outside W (gauge {checks['w_gauge_max']:.3f})"
    assert checks["v_gauge_max"] == pytest.approx(v_gauge.max(), rel=1e-12)
    print(f"{controller}: gauges along the run: w in W {checks['w_gauge_max']:.3f}, "
          f"x − x̂ in V {v_gauge.max():.3f}")


@pytest.mark.parametrize("controller", MPC)
def test_every_qp_is_feasible(runs, controller):
    result, summary = runs[controller]
    status = result.column(sig.QP_STATUS)[_samples(result)[0]]
    bad = np.flatnonzero(np.round(status) != sig.QP_SOLVED)
    assert bad.size == 0, (f"{controller}: {bad.size} QPs not solved, first at t = {result.time[bad[0]]:.2f} s "
                           f"(status {status[bad[0]]:g})")
    assert summary["qp_failures"] == 0 and summary["infeasible_steps"] == 0


def test_rmpct_tracks_better_than_rmpc_and_ctc_without_feedforward(runs):
    """Measured (6 s): true-TCP MSE RMPC-T 4.3e-5, RMPC 4.7e-3, CTC-nff 5.7e-5 m²; of x̂
    5.0e-7, 4.6e-3, 4.7e-6 m². The true-TCP MSE of RMPC-T and of the tuned CTC sit on
    the estimation-bias floor (≈ 4e-5 m²: the identified geometry's bias), so that margin is smaller; the MSE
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


def test_same_metric_code_as_orchestrator_run_and_the_campaign(runs, project_fmus, design, tmp_path, capsys,
                                                              master):
    """``orchestrator run`` and the campaign's per-sample metrics give the same figures."""
    code = orchestrator_main(["run", "--controller", "rmpct", "--no-build", "--fmu-dir", str(project_fmus),
                              "--master", master, "--out", str(tmp_path / "run")])
    capsys.readouterr()
    assert code == 0
    written = json.loads((tmp_path / "run" / "rmpct" / "summary.json").read_text())
    result, summary = runs["rmpct"]
    for key in ("mse", "mse_estimated", "max_error", "tube_violations", "infeasible_steps", "qp_failures"):
        assert written[key] == pytest.approx(summary[key], rel=1e-12, abs=0), key
    assert written["violations"] == summary["violations"]
    scenario = paper_scenario(project_fmus, master=master).with_variant("rmpct")
    row = SampleMetrics(str(project_fmus / "design.json"))(
        result, {"variant": "rmpct", "parameters": {}, "scenario": scenario})
    assert row["mse"] == summary["mse"] and row["violations.state_outside_X"] == 0
    assert row["within_design"] and row["reference_admissible"]


@pytest.fixture(scope="module")
def transient_runs(project_fmus, design, master):
    """The compensated RMPC-T and the tuned CTC on the transient scenario (6 s)."""
    from robot_cosim.system import SCENARIO_DIR, read_scenario

    scenario = read_scenario(SCENARIO_DIR / "transient.toml", project_fmus, master=master)
    out = {}
    for variant in ("rmpct-dc", "ctc"):
        result = simulate(scenario, variant=variant)
        out[variant] = summarise_run(result, design, controller=variant, settings={})
    return out


def test_compensated_rmpct_beats_the_tuned_ctc_on_the_estimate_and_on_the_true_tcp(runs, transient_runs):
    """Settled (t ≥ 0.5 s) MSE of x̂ at most a tenth of the tuned CTC's, true-TCP MSE at most
    the CTC's, on the paper and on the transient scenario; 0 violations, 0 infeasible QPs."""
    for name, summaries in (("paper", {k: runs[k][1] for k in ("rmpct-dc", "ctc")}), ("transient", transient_runs)):
        dc, ctc = summaries["rmpct-dc"], summaries["ctc"]
        text = (f"{name}: settled x̂ MSE {dc['mse_estimated_settled']:.3g} vs CTC {ctc['mse_estimated_settled']:.3g}, "
                f"true MSE {dc['mse']:.4g} vs {ctc['mse']:.4g} m²")
        assert dc["mse_estimated_settled"] <= 0.1 * ctc["mse_estimated_settled"], text
        assert dc["mse"] <= ctc["mse"], text
        assert dc["violations"]["state_outside_X"] == 0 and dc["violations"]["torque_over_limit"] == 0, text
        assert dc["qp_failures"] == 0 and dc["shift_step_failures"] == 0, text
        assert dc["design_variant"] == "compensated" and ctc["design_variant"] == "paper"
        print(text)


@pytest.mark.parametrize("controller", ["rmpct", "rmpct-dc"])
def test_a_summary_from_given_checks_is_the_summary_that_computes_them(runs, design, controller):
    """A campaign hands summarise_run the guarantee checks it computed for its row: the same summary."""
    result, summary = runs[controller]
    given = summarise_run(result, design, controller=controller, settings={},
                          checks=guarantee_checks(result, design))
    assert json.dumps(given, sort_keys=True) == json.dumps(summary, sort_keys=True)
