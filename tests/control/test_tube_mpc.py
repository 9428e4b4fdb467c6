"""The run-time tube MPC: equal to the cvxpy statement, and recursively feasible."""

import cvxpy as cp
import numpy as np
import pytest
import quadprog

from fmus.design.mpc_problem import tube_mpc_problem
from fmus.runtime.control.disturbance import DisturbanceEstimate
from fmus.runtime.control.tube_mpc import (
    STATUS_FALLBACK_LQR,
    STATUS_FALLBACK_SHIFTED,
    STATUS_OPTIMAL,
    TubeMpcController,
)
from fmus.runtime.design_data import compensated, load_design
from fmus.runtime.reference import SinusoidalReference

# the QP is ill-conditioned (cond(H) ~ 1e8) and Phi has nearly parallel facets: Clarabel needs
# tight tolerances, almost no static regularisation and iterative refinement to reach 1e-10
CLARABEL_TIGHT = dict(solver=cp.CLARABEL, tol_gap_abs=1e-13, tol_gap_rel=1e-13, tol_feas=1e-13,
                      tol_ktratio=1e-11, max_iter=800, static_regularization_constant=1e-12,
                      iterative_refinement_reltol=1e-15, iterative_refinement_abstol=1e-15,
                      iterative_refinement_max_iter=40)


@pytest.fixture(scope="module")
def design(project_fmus):
    return load_design(project_fmus / "design.json")


#: (id, preview, compensated): RMPC-T, RMPC and the disturbance-compensated RMPC-T.
VARIANTS = [("RmpcT", True, False), ("Rmpc", False, False), ("RmpcTDC", True, True)]
IDS = [v[0] for v in VARIANTS]


def variant(design, compensated_variant):
    """The design a variant's controller uses."""
    return compensated(design) if compensated_variant else design


def preview_at(reference, t, horizon=3, Ts=0.01):
    return np.array([reference.sample(t + j * Ts) for j in range(horizon + 1)]).T


def random_cases(design, rng, n):
    """Estimated states near a reference point, scattered over the tube and beyond."""
    reference = SinusoidalReference()
    half = np.array([0.02, 0.02, 0.5, 0.5])  # about the size of the tube Phi_K
    for _ in range(n):
        t = rng.uniform(0, 2.0)
        ref = preview_at(reference, t)
        x_hat = ref[:4, 0] + rng.uniform(-1, 1, 4) * half
        yield x_hat, ref


@pytest.mark.parametrize("name, preview, compensated_variant", VARIANTS, ids=IDS)
def test_runtime_qp_equals_cvxpy_statement(design, name, preview, compensated_variant):
    design = variant(design, compensated_variant)
    rng = np.random.default_rng(11)
    statement = tube_mpc_problem(design, preview=preview)
    compared = 0
    worst = {"u": 0.0, "x": 0.0, "theta": 0.0, "cost": 0.0}
    for x_hat, ref in random_cases(design, rng, 80):
        controller = TubeMpcController(design, preview=preview)  # cold start each case
        step = controller.make_step(x_hat, ref)
        expected = statement.solve(x_hat, ref, **CLARABEL_TIGHT)
        if step.status != STATUS_OPTIMAL:
            assert expected["status"] not in (cp.OPTIMAL,), "DAQP failed on a problem cvxpy solved"
            continue
        # Clarabel at these tolerances may call a solution "inaccurate" (seen with clarabel 0.11):
        # it is compared all the same, to the same 1e-6
        assert expected["status"] in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE), expected["status"]
        compared += 1
        for key, ours, theirs in (("u", step.u_bar0, expected["u_bar0"]), ("x", step.x_bar0, expected["x_bar0"]),
                                  ("theta", step.theta0, expected["theta0"])):
            worst[key] = max(worst[key], float(np.max(np.abs(ours - theirs) / (1 + np.abs(theirs)))))
        worst["cost"] = max(worst["cost"], abs(step.cost - expected["cost"]) / (1 + abs(expected["cost"])))
    assert compared >= 40, f"only {compared} feasible cases"
    assert max(worst.values()) < 1e-6, worst


@pytest.mark.parametrize("name, preview, compensated_variant", VARIANTS, ids=IDS)
def test_daqp_solution_equals_quadprog_on_the_condensed_qp(design, name, preview, compensated_variant):
    """A second exact active-set solver (quadprog, Goldfarb-Idnani) on the same matrices.

    Phi has nearly parallel facets, so a feasibility tolerance moves the minimiser by orders of
    magnitude more than itself: DAQP runs with primal_tol = 1e-12 (at 1e-9 the solutions
    differed by up to 7e-5 for the same cost to 3e-8).
    """
    design = variant(design, compensated_variant)
    rng = np.random.default_rng(12)
    worst, worst_cost, compared = 0.0, 0.0, 0
    for x_hat, ref in random_cases(design, rng, 60):
        controller = TubeMpcController(design, preview=preview)
        step = controller.make_step(x_hat, ref)
        if step.status != STATUS_OPTIMAL:
            continue
        qp = controller.qp
        f = qp.linear_cost(qp.preview_vector(ref))
        z = quadprog.solve_qp(qp.H, -f, -qp.A_c.T, -qp.upper_bounds(x_hat))[0]
        x0, u, theta = qp.split(z)
        worst = max(worst, np.max(np.abs(u[0] - step.u_bar0)), np.max(np.abs(x0 - step.x_bar0)))
        p = qp.preview_vector(ref)
        cost = qp.cost(z, p)
        # the cost is a difference of terms of the size of p'C p (T |r|², ~1e6 with the paper's
        # weights, ~1e8 with the compensated variant's T): the latter's rounding is relative to that
        scale = 1.0 + abs(cost) + (abs(float(p @ qp.C @ p)) if compensated_variant else 0.0)
        worst_cost = max(worst_cost, abs(cost - step.cost) / scale)
        compared += 1
    assert compared >= 30 and worst < 1e-8 and worst_cost < 1e-9, (compared, worst, worst_cost)


@pytest.mark.parametrize("name, preview, compensated_variant", VARIANTS, ids=IDS)
def test_recursive_feasibility_under_worst_case_disturbances(design, name, preview, compensated_variant):
    """W's vertices switching every 25 steps: every QP feasible, x̂ ∈ X, u ∈ U, and the shift
    step x̂(k+1) − (A x̄*(0|k) + B ū*(0|k)) in the variant's tube (the hypothesis of the proof)."""
    design = variant(design, compensated_variant)
    rng = np.random.default_rng(5)
    W = design.sets["W"]
    w_half = np.array([W.h[W.H[:, i] > 0.5].min() for i in range(4)])  # W is a box
    reference = SinusoidalReference(ramp_time=0.5)
    controller = TubeMpcController(design, preview=preview)
    x_hat = np.array([*reference.sample(0.0)[:2], 0.0, 0.0])
    X, U, Phi = design.sets["X"], design.sets["U"], design.sets["Phi"]
    vertex = rng.choice([-1.0, 1.0], size=4)
    worst = -np.inf
    shifted = None
    for k in range(2000):
        step = controller.make_step(x_hat, preview_at(reference, 0.01 * k))
        assert step.status == STATUS_OPTIMAL, f"QP infeasible at step {k}"
        if shifted is not None:
            assert Phi.contains(x_hat - shifted, tol=1e-9), f"shift step outside the tube at step {k}"
        shifted = design.A @ np.array(step.x_bar0) + design.B @ np.array(step.u_bar0)
        assert U.contains(step.u, tol=1e-9), f"u = {step.u} outside U at step {k}"
        if k % 25 == 0:  # switch between vertices of W, the worst case for the tube
            vertex = rng.choice([-1.0, 1.0], size=4)
        x_hat = design.A @ x_hat + design.B @ step.u + vertex * w_half
        worst = max(worst, X.violation(x_hat))
        assert X.contains(x_hat, tol=1e-9), f"state left X at step {k}: {x_hat}"
    print(f"largest X row value over 2000 steps: {worst:.3g} (negative = inside)")


@pytest.mark.parametrize("name, preview, compensated_variant", VARIANTS, ids=IDS)
def test_infeasible_qps_fall_back_to_lqr_then_to_the_shifted_plan(design, name, preview, compensated_variant):
    """An estimate no tube can reach (vx far beyond Xbar ⊕ Phi) makes the QP infeasible."""
    design = variant(design, compensated_variant)
    reference = SinusoidalReference()
    ref = preview_at(reference, 0.3)
    unreachable = np.array([*ref[:2, 0], 10.0, 0.0])
    controller = TubeMpcController(design, preview=preview)

    first = controller.make_step(unreachable, ref)  # no plan yet: LQR towards [r(0); 0]
    assert first.status == STATUS_FALLBACK_LQR and controller.fallback_count == 1
    target = np.array([*ref[:2, 0], 0.0, 0.0])
    assert np.allclose(first.u, design.K @ (unreachable - target), rtol=1e-12, atol=0.0)
    assert np.isnan(first.cost)

    x_hat = ref[:4, 0].copy()
    solved = controller.make_step(x_hat, ref)  # feasible again: the model is set up afresh
    assert solved.status == STATUS_OPTIMAL and np.isfinite(solved.cost)
    plan_u = controller._previous[1].copy()
    shifted = controller.make_step(unreachable, preview_at(reference, 0.31))
    assert shifted.status == STATUS_FALLBACK_SHIFTED and controller.fallback_count == 2
    expected_x0 = design.A @ np.array(solved.x_bar0) + design.B @ np.array(solved.u_bar0)
    assert np.allclose(shifted.x_bar0, expected_x0, rtol=1e-12, atol=1e-15)
    assert np.allclose(shifted.u_bar0, plan_u[1], rtol=0, atol=0)
    assert np.allclose(shifted.u, plan_u[1] + design.K @ (unreachable - expected_x0), rtol=1e-12)

    recovered = controller.make_step(x_hat, ref)
    assert recovered.status == STATUS_OPTIMAL
    assert np.allclose(recovered.u_bar0, solved.u_bar0, rtol=1e-9, atol=1e-9)


def test_disturbance_estimate_is_the_last_residual_as_an_input_clipped_to_its_bound(design):
    A, B = design.A, design.B
    estimate = DisturbanceEstimate(A, B, (2.0, 0.5))
    x = np.array([0.0, 0.9, 0.1, -0.2])
    assert estimate.estimate(x) == (0.0, 0.0)  # no last step yet
    u = np.array([3.0, -1.0])
    estimate.record(x, u)
    d = np.array([1.5, 0.3])  # inside the bound: recovered exactly from x+ = A x + B (u + d)
    assert np.allclose(estimate.estimate(A @ x + B @ (u + d)), d, rtol=0, atol=1e-9)
    big = np.array([5.0, -4.0])  # outside: clipped per axis
    assert np.allclose(estimate.estimate(A @ x + B @ (u + big)), (2.0, -0.5), rtol=0, atol=1e-12)
    state = estimate.get_state()
    fresh = DisturbanceEstimate(A, B, (2.0, 0.5))
    fresh.set_state(state)
    assert fresh.estimate(A @ x + B @ (u + d)) == estimate.estimate(A @ x + B @ (u + d))
    estimate.reset()
    assert estimate.estimate(x) == (0.0, 0.0)
    with pytest.raises(ValueError, match="positive"):
        DisturbanceEstimate(A, B, (2.0, 0.0))


def test_compensated_controller_subtracts_the_estimate_and_resets_it_after_a_fallback(design):
    dc = compensated(design)
    assert dc.variant == "compensated" and dc.disturbance_bound == (2.0, 2.0)
    assert not np.array_equal(dc.K, design.K) and not np.array_equal(dc.sets["Omega"].H, design.sets["Omega"].H)
    assert np.array_equal(dc.sets["W"].H, design.sets["W"].H)  # the plant's disturbance set is shared
    reference = SinusoidalReference()
    controller = TubeMpcController(dc, preview=True)
    ref = preview_at(reference, 0.2)
    x_hat = ref[:4, 0].copy()
    first = controller.make_step(x_hat, ref)
    assert first.status == STATUS_OPTIMAL and first.disturbance == (0.0, 0.0)
    push = np.array([0.4, -0.3])  # a disturbance of 0.4 / -0.3 m/s² over the step
    nxt = dc.A @ x_hat + dc.B @ (np.array(first.u) + push)
    second = controller.make_step(nxt, preview_at(reference, 0.21))
    assert np.allclose(second.disturbance, push, atol=1e-9)
    nominal = np.array(second.u_bar0) + dc.K @ (nxt - np.array(second.x_bar0))
    assert np.allclose(second.u, nominal - push, atol=1e-9)
    unreachable = np.array([*ref[:2, 0], 10.0, 0.0])
    fallback = controller.make_step(unreachable, preview_at(reference, 0.22))
    assert fallback.status == STATUS_FALLBACK_SHIFTED and fallback.disturbance == (0.0, 0.0)
    after = controller.make_step(x_hat, ref)
    assert after.status == STATUS_OPTIMAL and after.disturbance == (0.0, 0.0)  # reset: no last step
