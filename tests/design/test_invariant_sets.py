"""Tests of fmus.design.sets.invariant_sets and tracking_set on known examples (4-D double integrators)."""

import itertools

import control
import numpy as np
import pytest

from fmus.design.sets.invariant_sets import (
    decoupled_zonotope_halfspaces,
    is_robust_positively_invariant,
    minimal_rpi_outer_approximation,
)
from fmus.design.sets.lp import maximize_linear
from fmus.design.sets.polytope import Polytope
from fmus.design.sets.tracking_set import augmented_dynamics, invariant_set_for_tracking, is_invariant_for_tracking
from fmus.design.sets.zonotope import Zonotope

TS = 0.01
EPSILON = 1e-5
W_HALF_WIDTHS = np.array([1e-5, 1e-5, 2e-3, 2e-3])  # [x, y, vx, vy]
AXIS_GROUPS = [(0, 2), (1, 3)]
LAMBDA = 0.99
POSITION_BOUND, SPEED_BOUND, INPUT_BOUND = 0.25, 3.0, 50.0


def double_integrators(axes: int) -> tuple[np.ndarray, np.ndarray]:
    identity, zero = np.eye(axes), np.zeros((axes, axes))
    A = np.block([[identity, TS * identity], [zero, identity]])
    B = np.vstack([TS**2 / 2 * identity, TS * identity])
    return A, B


@pytest.fixture(scope="module")
def system():
    A, B = double_integrators(2)
    K_lqr, _, _ = control.dlqr(A, B, np.diag([1e4, 1e4, 1.0, 1.0]), 1e-2 * np.eye(2))
    return A, B, -K_lqr


@pytest.fixture(scope="module")
def rpi(system):
    A, B, K = system
    return minimal_rpi_outer_approximation(A + B @ K, W_HALF_WIDTHS, epsilon=EPSILON)


@pytest.fixture(scope="module")
def phi_polytope(rpi):
    return decoupled_zonotope_halfspaces(rpi.zonotope, AXIS_GROUPS)


def box_alpha_and_bound(A_K: np.ndarray, s: int) -> tuple[float, float]:
    """Independent α(s) and M(s) of Raković's test for the box W_HALF_WIDTHS."""
    E = np.diag(W_HALF_WIDTHS)
    powers = [np.linalg.matrix_power(A_K, i) @ E for i in range(s + 1)]
    alpha = float(np.max(np.abs(powers[s]).sum(axis=1) / W_HALF_WIDTHS))
    bound = float(np.max(sum(np.abs(P).sum(axis=1) for P in powers[:s])))
    return alpha, bound


# ---------------------------------------------------------------- minimal RPI set


def test_gain_convention(system):
    _, _, K = system
    np.testing.assert_allclose(K[0, [0, 2]], [-795.6, -40.7], rtol=1e-3)
    np.testing.assert_allclose(K[1, [1, 3]], [-795.6, -40.7], rtol=1e-3)


def test_rpi_s_and_alpha_meet_rakovic_test(system, rpi):
    A, B, K = system
    A_K = A + B @ K
    half_widths = rpi.zonotope.interval_hull_half_widths()
    figures = f"s={rpi.s}, alpha={rpi.alpha:.3e}, eps={EPSILON:g}, Phi half-widths={half_widths}"
    # measured: s=39, alpha=1.007e-03, Phi ≈ [2.727e-4, 2.727e-4, 8.127e-3, 8.127e-3]
    # (a known example: s = 39, α ≈ 1e-3)
    assert 10 <= rpi.s <= 100 and 1e-5 < rpi.alpha < 1e-1, figures
    alpha, bound = box_alpha_and_bound(A_K, rpi.s)
    assert rpi.alpha == pytest.approx(alpha, rel=1e-9), figures
    assert alpha / (1 - alpha) * bound <= EPSILON, figures
    alpha_before, bound_before = box_alpha_and_bound(A_K, rpi.s - 1)  # s is the smallest such
    assert alpha_before >= 1 or alpha_before / (1 - alpha_before) * bound_before > EPSILON, figures
    assert rpi.zonotope.generators.shape == (4, 4 * rpi.s) and rpi.inflated_components == ()
    assert 1e-4 < half_widths[0] < 1e-3 and 1e-3 < half_widths[2] < 1e-1, figures
    coarser = minimal_rpi_outer_approximation(A_K, W_HALF_WIDTHS, epsilon=10 * EPSILON)
    assert coarser.s <= rpi.s and coarser.alpha >= rpi.alpha


def test_decoupled_halfspaces_are_robust_positively_invariant(system, rpi, phi_polytope):
    A, B, K = system
    A_K = A + B @ K
    invariant, margin = is_robust_positively_invariant(A_K, W_HALF_WIDTHS, phi_polytope, tol=1e-12)
    assert invariant, f"worst margin {margin:.3e} over {phi_polytope.n_rows} rows"
    for row, offset in zip(phi_polytope.H[::7], phi_polytope.h[::7]):  # the rows support the zonotope
        assert offset == pytest.approx(rpi.zonotope.support(row), rel=1e-9, abs=1e-15)
    shrunk = Polytope(phi_polytope.H, 0.95 * phi_polytope.h)  # smaller than the mRPI set: not RPI
    assert not is_robust_positively_invariant(A_K, W_HALF_WIDTHS, shrunk, tol=1e-12)[0]


def test_rpi_check_with_polytope_disturbance(system, rpi):
    A, B, K = system
    A_K = A + B @ K
    phi_x = decoupled_zonotope_halfspaces(rpi.zonotope, AXIS_GROUPS)
    W_box = Polytope.box(-W_HALF_WIDTHS, W_HALF_WIDTHS)
    assert is_robust_positively_invariant(A_K, W_box, phi_x, tol=1e-12)[0]
    larger_W = 1.1 * W_HALF_WIDTHS
    assert not is_robust_positively_invariant(A_K, larger_W, phi_x, tol=1e-12)[0]


def test_random_points_stay_in_phi(system, rpi, phi_polytope):
    A, B, K = system
    A_K = A + B @ K
    rng = np.random.default_rng(7)
    generators = rpi.zonotope.generators
    n_generators = generators.shape[1]
    coefficients = np.vstack(  # interior points and sign-vertices (on the boundary)
        [rng.uniform(-1, 1, size=(300, n_generators)), rng.choice([-1.0, 1.0], size=(300, n_generators))]
    )
    points = coefficients @ generators.T
    assert phi_polytope.contains_all(points, tol=1e-15)
    w_vertices = np.array(list(itertools.product(*[(-w, w) for w in W_HALF_WIDTHS])))
    for w in w_vertices:
        successors = points @ A_K.T + w
        slack = np.max(successors @ phi_polytope.H.T - phi_polytope.h)
        assert slack <= 1e-15, f"successor leaves Phi by {slack:.3e} for w={w}"


def test_coupled_generators_are_rejected():
    zonotope = Zonotope(np.zeros(4), np.array([[1.0, 0.0], [1e-6, 0.0], [0.0, 1.0], [0.0, 0.0]]))
    with pytest.raises(ValueError, match="couples"):
        decoupled_zonotope_halfspaces(zonotope, AXIS_GROUPS)
    with pytest.raises(ValueError, match="partition"):
        decoupled_zonotope_halfspaces(zonotope, [(0, 2), (1, 2)])


def test_zero_disturbance_components(system):
    A, B, K = system
    A_K = A + B @ K
    # velocity-only disturbance reaches the positions: those widths are inflated, still RPI for W
    velocity_only = np.array([0.0, 0.0, 2e-3, 2e-3])
    result = minimal_rpi_outer_approximation(A_K, velocity_only, epsilon=EPSILON)
    assert result.inflated_components == (0, 1)
    assert np.all(result.w_half_widths_used[:2] > 0)
    phi = decoupled_zonotope_halfspaces(result.zonotope, AXIS_GROUPS)
    assert is_robust_positively_invariant(A_K, velocity_only, phi, tol=1e-12)[0]
    # a disturbance-free axis is never reached: nothing inflated, that axis of Phi is the origin
    x_only = np.array([1e-5, 0.0, 2e-3, 0.0])
    result = minimal_rpi_outer_approximation(A_K, x_only, epsilon=EPSILON)
    assert result.inflated_components == ()
    np.testing.assert_array_equal(result.zonotope.interval_hull_half_widths()[[1, 3]], 0.0)
    phi = decoupled_zonotope_halfspaces(result.zonotope, AXIS_GROUPS)
    assert is_robust_positively_invariant(A_K, x_only, phi, tol=1e-12)[0]
    with pytest.raises(ValueError, match="Schur"):
        minimal_rpi_outer_approximation(A, W_HALF_WIDTHS)


# ---------------------------------------------------------------- invariant set for tracking


def tracking_problem(axes: int):
    A, B = double_integrators(axes)
    Q = np.diag([1e4] * axes + [1.0] * axes)
    K_lqr, _, _ = control.dlqr(A, B, Q, 1e-2 * np.eye(axes))
    bounds = np.array([POSITION_BOUND] * axes + [SPEED_BOUND] * axes)
    X = Polytope.box(-bounds, bounds)
    U = Polytope.box(-INPUT_BOUND * np.ones(axes), INPUT_BOUND * np.ones(axes))
    M_x = np.vstack([np.eye(axes), np.zeros((axes, axes))])
    M_u = np.zeros((axes, axes))
    return A, B, -K_lqr, M_x, M_u, X, U


@pytest.fixture(scope="module")
def omega():
    problem = tracking_problem(2)
    return problem, invariant_set_for_tracking(*problem, lam=LAMBDA)


def test_omega_converges_and_matches_the_per_axis_set(omega):
    _, result = omega
    per_axis = invariant_set_for_tracking(*tracking_problem(1), lam=LAMBDA)
    figures = (
        f"4-D: t*={result.iterations}, rows {result.rows_before_pruning} -> {result.polytope.n_rows}; "
        f"per axis: t*={per_axis.iterations}, "
        f"rows {per_axis.rows_before_pruning} -> {per_axis.polytope.n_rows}"
    )
    # measured: 4-D t*=14, rows 184 -> 84; per axis t*=14, rows 92 -> 42
    # (a known example: converges at t = 15 with 120 rows per axis)
    assert 3 <= result.iterations <= 60, figures
    assert result.polytope.n_rows <= result.rows_before_pruning, figures
    assert result.iterations == per_axis.iterations, figures
    assert result.polytope.n_rows == 2 * per_axis.polytope.n_rows, figures  # decoupled axes: a product


def test_augmented_dynamics_follow_the_control_law(omega):
    (A, B, K, M_x, M_u, _, _), _ = omega
    A_aug = augmented_dynamics(A, B, K, M_x, M_u)
    rng = np.random.default_rng(8)
    x, theta = rng.normal(size=4), rng.normal(size=2)
    u = K @ (x - M_x @ theta) + M_u @ theta
    np.testing.assert_allclose(A_aug @ np.concatenate([x, theta]), np.concatenate([A @ x + B @ u, theta]))


def test_omega_is_admissible_and_invariant(omega):
    (A, B, K, M_x, M_u, X, U), result = omega
    Omega = result.polytope
    input_rows = U.H @ np.hstack([K, M_u - K @ M_x])
    rows = np.vstack([np.hstack([X.H, np.zeros((X.n_rows, 2))]), input_rows])
    bounds = np.concatenate([X.h, U.h])
    for row, bound in zip(rows, bounds):
        status, value, _ = maximize_linear(row, Omega.H, Omega.h)
        assert status == "optimal" and value <= bound + 1e-9, (row, value, bound)
    for axis in range(2):  # the steady state is λ-contracted: λ multiplies the bound
        direction = np.zeros(6)
        direction[4 + axis] = 1.0
        assert Omega.support(direction) <= LAMBDA * POSITION_BOUND + 1e-9
    invariant, margin = is_invariant_for_tracking(augmented_dynamics(A, B, K, M_x, M_u), Omega, tol=1e-9)
    assert invariant, f"worst margin {margin:.3e}"
    too_big = Polytope(Omega.H, Omega.h * 1.5)  # leaves the constraints, so it is not invariant under them
    assert not all(
        maximize_linear(row, too_big.H, too_big.h)[1] <= bound + 1e-9 for row, bound in zip(rows, bounds)
    )


def test_omega_contains_steady_states_well_inside(omega):
    (_, _, _, M_x, _, _, _), result = omega
    rng = np.random.default_rng(9)
    thetas = rng.uniform(-0.95 * LAMBDA * POSITION_BOUND, 0.95 * LAMBDA * POSITION_BOUND, size=(200, 2))
    steady = np.hstack([thetas @ M_x.T, thetas])
    assert result.polytope.contains_all(steady)
    theta_between = np.array([0.995 * POSITION_BOUND, 0.0])  # inside X but outside λ·X
    assert not result.polytope.contains(np.concatenate([M_x @ theta_between, theta_between]))


def test_omega_is_the_maximal_admissible_set(omega):
    (A, B, K, M_x, M_u, X, U), result = omega
    A_aug = augmented_dynamics(A, B, K, M_x, M_u)
    rng = np.random.default_rng(10)
    count = 3000
    thetas = rng.uniform(-LAMBDA * POSITION_BOUND, LAMBDA * POSITION_BOUND, size=(count, 2))
    offsets = rng.uniform(-0.12, 0.12, size=(count, 2))  # |K (x - x_s)| <= 50 needs |p - θ| <~ 0.06
    positions = np.clip(thetas + offsets, -POSITION_BOUND, POSITION_BOUND)
    speeds = rng.uniform(-3.0, 3.0, size=(count, 2)) * rng.choice([0.05, 0.3, 1.0], size=(count, 1))
    Z = np.hstack([positions, speeds, thetas])
    input_map = np.hstack([K, M_u - K @ M_x])
    feasible = np.ones(count, dtype=bool)
    trajectory = Z.copy()
    for _ in range(100):  # far beyond t*: the constraints of later steps are implied
        feasible &= X.contains_each(trajectory[:, :4], tol=0.0)
        feasible &= U.contains_each(trajectory @ input_map.T, tol=0.0)
        trajectory = trajectory @ A_aug.T
    slack = np.max(Z @ result.polytope.H.T - result.polytope.h, axis=1)
    inside = slack <= 0.0
    assert 300 <= np.count_nonzero(inside) <= count - 300, np.count_nonzero(inside)
    mismatch = inside != feasible
    assert np.all(np.abs(slack[mismatch]) < 1e-7), f"{np.count_nonzero(mismatch)} points disagree"


def test_tracking_set_errors():
    A, B, K, M_x, M_u, X, _ = tracking_problem(1)
    with pytest.raises(ValueError, match="converged"):
        invariant_set_for_tracking(A, B, K, M_x, M_u, X, Polytope.box([-50.0], [50.0]), max_iterations=2)
    with pytest.raises(ValueError, match="empty"):  # u_s = 0 is not in U
        invariant_set_for_tracking(A, B, K, M_x, M_u, X, Polytope.box([10.0], [50.0]))
