"""Tests of the robot-specific offline design (fmus.design.pipeline.run, robot_sets, config).

The default design runs once per session (~6 s); the error cases stop early or use coarse
sampling.
"""

import itertools
import json

import control
import numpy as np
import pytest

from fmus.builder.design_step import main_design, write_design_json
from fmus.design.config import DesignError, design_config_sha256, load_design_config
from fmus.design.pipeline.run import format_summary, run_design
from fmus.design.sets.invariant_sets import is_robust_positively_invariant
from fmus.design.sets.lp import maximize_linear
from fmus.design.sets.polytope import Polytope
from fmus.design.sets.tracking_set import augmented_dynamics, is_invariant_for_tracking
from fmus.runtime.design_data import (
    MATRIX_NAMES,
    SCHEMA,
    SET_NAMES,
    DesignFileError,
    compensated,
    load_design,
)
from fmus.runtime.reference import SinusoidalReference

COARSE = {"sampling.disturbance_grid": [3, 3], "sampling.disturbance_velocity_grid": 3}


@pytest.fixture(scope="module")
def design(default_design):
    return default_design


def plane(Phi: Polytope, index: list[int]) -> Polytope:
    """The rows of a decoupled 4-D polytope that act on the coordinates ``index`` only."""
    other = [i for i in range(4) if i not in index]
    rows = np.all(Phi.H[:, other] == 0.0, axis=1)
    return Polytope(Phi.H[rows][:, index], Phi.h[rows])


def test_discretisation_matches_c2d(design):
    continuous = control.ss(np.block([[np.zeros((2, 2)), np.eye(2)], [np.zeros((2, 4))]]),
                            np.vstack([np.zeros((2, 2)), np.eye(2)]), np.eye(4), np.zeros((4, 2)))
    discrete = control.c2d(continuous, design.config.Ts, method="zoh")
    np.testing.assert_allclose(design.A, discrete.A, atol=1e-12, rtol=0)
    np.testing.assert_allclose(design.B, discrete.B, atol=1e-12, rtol=0)
    assert design.info["c2d_mismatch"] <= 1e-12


def test_gain_is_stable_decoupled_and_matches_the_design_brief(design):
    K = design.K
    assert np.max(np.abs(np.linalg.eigvals(design.A + design.B @ K))) < 1.0
    assert K[0, 1] == pytest.approx(0.0, abs=1e-9) and K[0, 3] == pytest.approx(0.0, abs=1e-9)
    assert K[1, 0] == pytest.approx(0.0, abs=1e-9) and K[1, 2] == pytest.approx(0.0, abs=1e-9)
    # u = K x with K = -dlqr(A, B, Q_K, R_K); the default Q_K, R_K are the stage weights
    K_lqr, _, _ = control.dlqr(design.A, design.B, np.diag(design.config.Q_K or design.config.Q),
                               np.diag(design.config.R_K or design.config.R))
    np.testing.assert_allclose(K, -K_lqr, rtol=1e-9)
    # a known example: Q_K = diag(1e4, 1), R_K = 1e-2 per axis gives K ≈ [-795.6, -40.7]
    K_example, _, _ = control.dlqr(design.A, design.B, np.diag([1e4, 1e4, 1.0, 1.0]), np.diag([1e-2, 1e-2]))
    np.testing.assert_allclose(-K_example[0, [0, 2]], [-795.6, -40.7], atol=0.1)
    P_dare, _, _ = control.dare(design.A, design.B, design.Q, design.R)
    np.testing.assert_allclose(design.P, P_dare)


def _tubes(design):
    """(label, W half-widths, Φ, Φ's zonotope, X̄, Ū, Ω) of the design without delay and of each loop delay."""
    tubes = [("no delay", design.disturbance.half_widths, design.Phi, design.Phi_zonotope, design.Xbar,
              design.Ubar, design.Omega)]
    for d in design.delays:
        t = d.tube
        tubes.append((f"delay {d.delay * 1000:g} ms", d.sampled.disturbance.half_widths, t["Phi"],
                      t["rpi"].zonotope, t["Xbar"], t["Ubar"], t["omega"].polytope))
    return tubes


@pytest.mark.parametrize("which", [0, 1])
def test_phi_is_robust_positively_invariant(design, which):
    assert len(design.delays) == 1  # the default design: no delay and 2 ms
    label, w, Phi, zonotope, _, _, _ = _tubes(design)[which]
    A_K = design.A + design.B @ design.K
    W_vertices = np.array(list(itertools.product(*[(-v, v) for v in w])))
    tol = 1e-12 * float(np.max(np.abs(Phi.h)))
    px = plane(Phi, [0, 2]).vertices_2d()
    py = plane(Phi, [1, 3]).vertices_2d()
    n = max(len(px), len(py))
    vertices = np.column_stack([px[np.arange(n) % len(px), 0], py[np.arange(n) % len(py), 0],
                                px[np.arange(n) % len(px), 1], py[np.arange(n) % len(py), 1]])
    rng = np.random.default_rng(0)
    G = zonotope.generators
    random_points = (G @ rng.uniform(-1.0, 1.0, (G.shape[1], 500))).T
    points = np.vstack([vertices, random_points])
    assert Phi.contains_all(points, tol=tol), label
    for w_vertex in W_vertices:
        assert Phi.contains_all(points @ A_K.T + w_vertex, tol=tol), label
    invariant, margin = is_robust_positively_invariant(A_K, w, Phi, tol=1e-12)
    assert invariant, (label, margin)


@pytest.mark.parametrize("which", [0, 1])
def test_omega_is_admissible_and_invariant(design, which):
    label, _, _, _, Xbar, Ubar, Omega = _tubes(design)[which]
    A_aug = augmented_dynamics(design.A, design.B, design.K, design.M_x, design.M_u)
    input_map = np.hstack([design.K, design.M_u - design.K @ design.M_x])
    rows = [(np.hstack([row, np.zeros(2)]), h) for row, h in zip(Xbar.H, Xbar.h)]
    rows += [(row @ input_map, h) for row, h in zip(Ubar.H, Ubar.h)]
    for row, bound in rows:
        status, value, _ = maximize_linear(row, Omega.H, Omega.h)
        assert status == "optimal" and value <= bound + 1e-9 * max(1.0, abs(bound)), label
    invariant, margin = is_invariant_for_tracking(A_aug, Omega, tol=1e-9)
    assert invariant, (label, margin)


def test_the_delay_design_tightens_for_what_it_samples(design):
    """The 2 ms loop's W and V are sampled on the real plant; its sets are tighter than without delay."""
    (delay,) = design.delays
    assert delay.delay == 0.002
    W0, Wd = design.disturbance.half_widths, delay.sampled.disturbance.half_widths
    V0, Vd = design.estimation.half_widths, delay.sampled.V_half_widths
    assert np.all(Vd >= np.array([V0[0] + 0.002 * V0[2], V0[1] + 0.002 * V0[3], V0[2], V0[3]]) - 1e-15)
    # five held torques per sample of W (0 and the maximisers of 4 directions over U)
    assert delay.sampled.disturbance.n_samples == 5 * design.disturbance.n_samples
    # measured: the delayed loop's W is larger in every component (x by 40 %, vx by 6 %), and so its tube
    assert np.all(Wd > W0)
    assert np.all(delay.tube["rpi"].zonotope.interval_hull_half_widths()
                  > design.Phi_zonotope.interval_hull_half_widths())
    assert not delay.tube["Xbar"].is_empty() and not delay.tube["Ubar"].is_empty()
    reference = SinusoidalReference()
    samples = np.array([reference.sample(t) for t in np.linspace(0.0, 2.0, 401)])
    assert delay.tube["Xbar"].contains_all(samples[:, :4], tol=0.0)
    assert delay.tube["Ubar"].contains_all(samples[:, 4:], tol=0.0)
    print(f"loop delay 2 ms: W {Wd} (no delay {W0}); V {Vd} (no delay {V0})")


def test_reference_fits_the_tightened_sets(design):
    assert not design.Xbar.is_empty() and not design.Ubar.is_empty()
    reference = SinusoidalReference()
    samples = np.array([reference.sample(t) for t in np.linspace(0.0, 2.0, 401)])
    assert design.Xbar.contains_all(samples[:, :4], tol=0.0)
    assert design.Ubar.contains_all(samples[:, 4:], tol=0.0)
    theta = samples[:, :2]
    steady = np.hstack([theta, np.zeros_like(theta), theta])  # (x_s(θ), θ) with x_s = [θ; 0]
    assert design.Omega.contains_all(steady, tol=0.0)
    assert np.all(np.array(design.info["Xbar_speed_bounds"]) > np.max(np.abs(samples[:, 2:4]), axis=0))


def test_design_json_round_trip(design, tmp_path):
    path = write_design_json(design, tmp_path / "out" / "design.json")
    assert [p.name for p in path.parent.iterdir()] == ["design.json"]  # no temporary file left
    raw = json.loads(path.read_text())
    for key in ("schema", "Ts", "horizon", *MATRIX_NAMES, "lambda", "tau_max", "sets", "identified", "real",
                "workspace", "working_mode", "assembly_mode", "convention", "info"):
        assert key in raw, key
    assert raw["schema"] == SCHEMA and sorted(raw["sets"]) == sorted(SET_NAMES)
    assert raw["config_sha256"] == design_config_sha256(design.config) and raw["config_source"] == "default"
    loaded = load_design(path)
    assert (loaded.config_sha256, loaded.config_source) == (raw["config_sha256"], "default")
    assert loaded.robot_parameters("real").as_dict() == design.config.real.as_dict()
    assert loaded.robot_parameters("identified") == design.config.identified
    for key in MATRIX_NAMES:
        np.testing.assert_array_equal(getattr(loaded, key), getattr(design, key))
    for name, polytope in design.sets.items():
        np.testing.assert_array_equal(loaded.sets[name].H, polytope.H)
        np.testing.assert_array_equal(loaded.sets[name].h, polytope.h)
    assert loaded.identified == design.config.identified.as_dict()
    assert raw["working_mode"] == [1, -1] and raw["assembly_mode"] == 1
    assert raw["info"]["mRPI"]["s"] == design.rpi.s
    assert raw["loop_delay"] == 0.0 and [d["loop_delay"] for d in raw["delay_designs"]] == [0.002]
    delayed = loaded.for_delay(0.002)
    assert delayed.loop_delay == 0.002 and delayed is loaded.for_delay(0.002) and loaded.for_delay(0.0) is loaded
    for name, polytope in design.delays[0].sets.items():
        np.testing.assert_array_equal(delayed.sets[name].H, polytope.H)
        np.testing.assert_array_equal(delayed.sets[name].h, polytope.h)
    assert delayed.sets["X"] is loaded.sets["X"] and delayed.sets["U"] is loaded.sets["U"]
    assert delayed.loop_delays == loaded.loop_delays == [0.0, 0.002]
    # the compensated variant for either delay, from either side
    variant, variant_delayed = compensated(loaded), compensated(delayed)
    assert variant.for_delay(0.002) is variant_delayed and variant_delayed.for_delay(0.0) is variant
    for name in ("Phi", "Xbar", "Ubar", "Omega"):
        np.testing.assert_array_equal(variant_delayed.sets[name].h,
                                      design.delays[0].tube["compensated"].sets[name].h)
    with pytest.raises(DesignFileError, match=r"loop delay 3 ms .* made for 0 ms, 2 ms"):
        loaded.for_delay(0.003)
    summary = format_summary(design)
    assert "Omega" in summary and "Ubar" in summary and "timings" in summary


def test_tau_max_too_small_empties_u():
    with pytest.raises(DesignError, match=r"U is empty for tau_max = 10 N\.m.*raise tau_max above"):
        run_design(load_design_config(overrides={"limits.tau_max": 10.0}))


def test_polygon_reaching_a_singularity_is_rejected():
    polygon = [[-0.3, 0.7], [0.3, 0.7], [0.3, 1.45], [-0.3, 1.45]]
    with pytest.raises(DesignError, match="singularit"):
        run_design(load_design_config(overrides={"workspace.polygon": polygon}))


def test_too_large_w_does_not_fit():
    config = load_design_config(overrides={"sets.w_margin": 100.0, **COARSE})
    with pytest.raises(DesignError, match=r"Phi_K \+ V does not fit in X.*speed_max"):
        run_design(config)
    paper = load_design_config(overrides={"sets.w_margin": 100.0, "sets.guarantee": "estimate", **COARSE})
    with pytest.raises(DesignError, match=r"Phi_K does not fit in X.*speed_max"):
        run_design(paper)


def test_the_true_state_guarantee_tightens_x_by_phi_and_v():
    """X̄ = X ⊖ (Φ ⊕ V) by default and X ⊖ Φ for the paper's tightening: the support of each row of X̄
    is X's less that of Φ ⊕ V (or Φ), and the speed bounds follow."""
    from fmus.design.pipeline.stages import tightened_state_set, tightening_zonotope
    from fmus.design.sets.zonotope import Zonotope

    X = Polytope.box(np.array([-0.3, 0.7, -3.0, -3.0]), np.array([0.3, 1.2, 3.0, 3.0]))
    phi = Zonotope(np.zeros(4), np.diag([0.01, 0.01, 0.5, 0.5]))
    v = np.array([0.002, 0.01, 0.03, 0.09])
    true_state, estimate = tightened_state_set(X, phi, v), tightened_state_set(X, phi)
    for j, bound in enumerate([0.3, 1.2, 3.0, 3.0]):
        e = np.eye(4)[j]
        assert true_state.support(e) == pytest.approx(bound - phi.support(e) - v[j], abs=1e-12)
        assert estimate.support(e) == pytest.approx(bound - phi.support(e), abs=1e-12)
    assert tightening_zonotope(phi, v).support(np.ones(4)) == pytest.approx(phi.support(np.ones(4)) + v.sum())
    assert load_design_config().guarantee == "true_state"
    with pytest.raises(DesignError, match="'sets.guarantee' must be one of true_state, estimate"):
        load_design_config(overrides={"sets.guarantee": "true"})


def test_config_errors_name_the_key(tmp_path):
    with pytest.raises(DesignError, match="'limits.tau_mx'"):
        load_design_config(overrides={"limits.tau_mx": 1.0})
    with pytest.raises(DesignError, match="'robot.real.L3'"):
        load_design_config(overrides={"robot": {"real": {"L3": 1.0}}})
    with pytest.raises(DesignError, match="'cost.Q'"):
        load_design_config(overrides={"cost.Q": [1.0, 2.0]})
    with pytest.raises(DesignError, match="counter-clockwise"):
        load_design_config(overrides={"workspace.polygon": [[0.3, 0.7], [-0.3, 0.7], [0.0, 1.0]]})
    user = tmp_path / "user.toml"
    user.write_text("[limits]\ntau_max = 150.0\n[robot.real]\ng = 9.81\n")
    config = load_design_config(user)
    assert config.tau_max == 150.0 and config.real.g == 9.81 and config.identified.g == 0.0


@pytest.mark.parametrize("content", [None, "[limits]\ntau_max = 100.0\nbogus = 1\n", "[limits]\ntau_max = 5.0\n"])
def test_cli_fails_with_one_line_and_no_file(tmp_path, capsys, content):
    config = tmp_path / "config.toml"
    if content is not None:
        config.write_text(content)
    out = tmp_path / "design.json"
    assert main_design(["--config", str(config), "--out", str(out)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("error: ") and "Traceback" not in "".join(err)
    assert not out.exists() and list(tmp_path.iterdir()) == ([config] if content else [])
