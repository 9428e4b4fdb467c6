"""The run-time tube MPC: equal to the cvxpy statement, and recursively feasible."""

import cvxpy as cp
import numpy as np
import pytest
import quadprog

from fmus.design.mpc_problem import tube_mpc_problem
from fmus.runtime.control.design_data import load_design
from fmus.runtime.control.tube_mpc import (
    STATUS_FALLBACK_LQR,
    STATUS_FALLBACK_SHIFTED,
    STATUS_OPTIMAL,
    TubeMpcController,
)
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


def preview_at(reference, t, h=3, Ts=0.01):
    return np.array([reference.sample(t + j * Ts) for j in range(h + 1)]).T


def random_cases(design, rng, n):
    """Estimated states near a reference point, scattered over the tube and beyond."""
    reference = SinusoidalReference()
    half = np.array([0.02, 0.02, 0.5, 0.5])  # about the size of the tube Phi_K
    for _ in range(n):
        t = rng.uniform(0, 2.0)
        ref = preview_at(reference, t)
        x_hat = ref[:4, 0] + rng.uniform(-1, 1, 4) * half
        yield x_hat, ref


@pytest.mark.parametrize("preview", [True, False], ids=["RmpcT", "Rmpc"])
def test_runtime_qp_equals_cvxpy_statement(design, preview):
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
        assert expected["status"] == cp.OPTIMAL
        compared += 1
        for key, ours, theirs in (("u", step.u_bar0, expected["u_bar0"]), ("x", step.x_bar0, expected["x_bar0"]),
                                  ("theta", step.theta0, expected["theta0"])):
            worst[key] = max(worst[key], float(np.max(np.abs(ours - theirs) / (1 + np.abs(theirs)))))
        worst["cost"] = max(worst["cost"], abs(step.cost - expected["cost"]) / (1 + abs(expected["cost"])))
    assert compared >= 40, f"only {compared} feasible cases"
    assert max(worst.values()) < 1e-6, worst


@pytest.mark.parametrize("preview", [True, False], ids=["RmpcT", "Rmpc"])
def test_daqp_solution_equals_quadprog_on_the_condensed_qp(design, preview):
    """A second exact active-set solver (quadprog, Goldfarb-Idnani) on the same matrices.

    Phi has nearly parallel facets, so a feasibility tolerance moves the minimiser by orders of
    magnitude more than itself: DAQP runs with primal_tol = 1e-12 (at 1e-9 the solutions
    differed by up to 7e-5 for the same cost to 3e-8).
    """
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
        cost = qp.cost(z, qp.preview_vector(ref))
        worst_cost = max(worst_cost, abs(cost - step.cost) / (1 + abs(cost)))
        compared += 1
    assert compared >= 30 and worst < 1e-8 and worst_cost < 1e-9, (compared, worst, worst_cost)


@pytest.mark.parametrize("preview", [True, False], ids=["RmpcT", "Rmpc"])
def test_recursive_feasibility_under_worst_case_disturbances(design, preview):
    rng = np.random.default_rng(5)
    W = design.sets["W"]
    w_half = np.array([W.h[W.H[:, i] > 0.5].min() for i in range(4)])  # W is a box
    reference = SinusoidalReference(ramp_time=0.5)
    controller = TubeMpcController(design, preview=preview)
    x_hat = np.array([*reference.sample(0.0)[:2], 0.0, 0.0])
    X, U, Phi = design.sets["X"], design.sets["U"], design.sets["Phi"]
    vertex = rng.choice([-1.0, 1.0], size=4)
    worst = -np.inf
    for k in range(2000):
        step = controller.make_step(x_hat, preview_at(reference, 0.01 * k))
        assert step.status == STATUS_OPTIMAL, f"QP infeasible at step {k}"
        assert Phi.contains(x_hat - step.x_bar0, tol=1e-9)
        assert U.contains(step.u, tol=1e-9), f"u = {step.u} outside U at step {k}"
        if k % 25 == 0:  # switch between vertices of W, the worst case for the tube
            vertex = rng.choice([-1.0, 1.0], size=4)
        x_hat = design.A @ x_hat + design.B @ step.u + vertex * w_half
        worst = max(worst, X.violation(x_hat))
        assert X.contains(x_hat, tol=1e-9), f"state left X at step {k}: {x_hat}"
    print(f"largest X row value over 2000 steps: {worst:.3g} (negative = inside)")


@pytest.mark.parametrize("preview", [True, False], ids=["RmpcT", "Rmpc"])
def test_infeasible_qps_fall_back_to_lqr_then_to_the_shifted_plan(design, preview):
    """An estimate no tube can reach (vx far beyond Xbar ⊕ Phi) makes the QP infeasible."""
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
