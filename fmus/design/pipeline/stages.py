"""The design steps around the sets: discretisation check, gains, Φ_K check, X̄, Ū and Ω.

Each is one step of :func:`fmus.design.pipeline.run.run_design` and raises
:class:`~fmus.design.config.DesignError` with the set, the reason and the figures. The
steps that need python-control import it when they run: the import takes seconds, and the
design's worker processes (:mod:`.parallel`) never need it.
"""

from __future__ import annotations

import numpy as np

from ..config import DesignConfig, DesignError
from ..sets.invariant_sets import is_robust_positively_invariant
from ..sets.polytope import Polytope
from ..sets.tracking_set import TrackingSetResult, invariant_set_for_tracking
from ..sets.zonotope import Zonotope

STATE_NAMES = ("x", "y", "vx", "vy")
#: The coordinate pairs (position, velocity) of each axis: Φ is a product of 2-D zonotopes.
AXIS_GROUPS = [(0, 2), (1, 3)]


def check_discretisation(A: np.ndarray, B: np.ndarray, Ts: float) -> float:
    """Compare A, B with ``control.c2d`` (zoh) of the continuous double integrators.

    Parameters
    ----------
    A, B : np.ndarray
        The discrete model (:func:`~fmus.design.robot_sets.double_integrator_matrices`).
    Ts : float
        Sampling time [s].

    Returns
    -------
    float
        The largest entry-wise difference.

    Raises
    ------
    DesignError
        If it exceeds 1e-12.
    """
    import control

    I, Z = np.eye(2), np.zeros((2, 2))
    continuous = control.ss(np.block([[Z, I], [Z, Z]]), np.vstack([Z, I]), np.eye(4), np.zeros((4, 2)))
    discrete = control.c2d(continuous, Ts, method="zoh")
    mismatch = max(float(np.max(np.abs(discrete.A - A))), float(np.max(np.abs(discrete.B - B))))
    if mismatch > 1e-12:
        raise DesignError(f"A, B of the double integrators differ from control.c2d (zoh) by {mismatch:.3g} > 1e-12")
    return mismatch


def lqr_gains(A: np.ndarray, B: np.ndarray, c: DesignConfig) -> tuple[np.ndarray, np.ndarray, float]:
    """K = −dlqr(A, B, Q_K, R_K) (u = K x), P = DARE(A, B, Q, R), and ρ(A + BK).

    Parameters
    ----------
    A, B : np.ndarray
        The discrete model.
    c : DesignConfig
        Supplies the weights Q, R, Q_K, R_K.

    Returns
    -------
    K : np.ndarray
        The ancillary gain (2, 4), u = K x.
    P : np.ndarray
        The terminal weight (4, 4).
    rho : float
        Spectral radius of A + BK.

    Raises
    ------
    DesignError
        If A + BK is not Schur stable or K couples the axes.
    """
    import control

    K, rho = decoupled_lqr_gain(A, B, c.Q_K, c.R_K)
    P, _, _ = control.dare(A, B, np.diag(c.Q), np.diag(c.R))
    return K, np.asarray(P, dtype=float), rho


def spectral_radius(M: np.ndarray) -> float:
    """The largest eigenvalue modulus of ``M``."""
    return float(np.max(np.abs(np.linalg.eigvals(M))))


def decoupled_lqr_gain(A: np.ndarray, B: np.ndarray, Q: tuple[float, ...],
                       R: tuple[float, ...]) -> tuple[np.ndarray, float]:
    """K = −dlqr(A, B, diag(Q), diag(R)) (u = K x), checked, and ρ(A + BK).

    Parameters
    ----------
    A, B : np.ndarray
        The discrete model.
    Q, R : tuple of float
        The diagonal weights.

    Returns
    -------
    K : np.ndarray
        The gain (2, 4).
    rho : float
        Spectral radius of A + BK.

    Raises
    ------
    DesignError
        If A + BK is not Schur stable or K couples the axes (Φ's exact H-representation
        needs a K that acts per axis).
    """
    import control

    K_lqr, _, _ = control.dlqr(A, B, np.diag(Q), np.diag(R))
    K = -np.asarray(K_lqr, dtype=float)
    rho = spectral_radius(A + B @ K)
    if rho >= 1.0:
        raise DesignError(f"A + BK is not Schur stable (spectral radius {rho:.6g})")
    coupling = max(abs(K[0, 1]), abs(K[0, 3]), abs(K[1, 0]), abs(K[1, 2]))
    if coupling > 1e-9 * float(np.max(np.abs(K))):
        raise DesignError(f"K couples the axes (|K_xy| = {coupling:.3g}): Phi_K needs a decoupled K")
    return K, rho


def verify_rpi(A_K: np.ndarray, w: np.ndarray, Phi: Polytope, zonotope: Zonotope) -> dict[str, float]:
    """Check A_K Φ ⊕ W ⊆ Φ twice.

    Closed form (Φ's rows against the zonotope A_K Φ, exact up to rounding): the worst margin
    must be >= −1e-12 · max(1, max|h|). LP (:func:`is_robust_positively_invariant`, one LP per
    row over the H-representation, the check that does not trust the zonotope): >= −1e-9 ·
    max(1, max|h|), HiGHS's relative accuracy. The outer approximation's true margin is 0 in
    the rows where α is attained, so a zero tolerance would fail on rounding alone.

    Parameters
    ----------
    A_K : np.ndarray
        Closed-loop matrix A + BK.
    w : np.ndarray
        Half-widths of the box W.
    Phi : Polytope
        Φ_K's H-representation.
    zonotope : Zonotope
        Φ_K as a zonotope.

    Returns
    -------
    dict
        The worst margins, ``{"closed_form": ..., "lp": ...}``.

    Raises
    ------
    DesignError
        If either check fails.
    """
    scale = max(1.0, float(np.max(np.abs(Phi.h))))
    image = zonotope.linear_map(A_K)
    closed = float(np.min([h - image.support(row) - np.abs(row) @ w for row, h in zip(Phi.H, Phi.h)]))
    _, lp = is_robust_positively_invariant(A_K, w, Phi, tol=1e-12)
    if closed < -1e-12 * scale or lp < -1e-9 * scale:
        raise DesignError(f"Phi_K is not robust positively invariant (worst margin: closed form {closed:.3g}, "
                          f"LP {lp:.3g})")
    return {"closed_form": closed, "lp": lp}


def tightening_zonotope(phi: Zonotope, V_half_widths: np.ndarray | None = None) -> Zonotope:
    """What X is tightened by: Φ_K, or Φ_K ⊕ V (V a box symmetric about 0, so −V = V).

    Parameters
    ----------
    phi : Zonotope
        Φ_K.
    V_half_widths : np.ndarray, optional
        V's half-widths [x, y, vx, vy]; None: Φ_K alone.

    Returns
    -------
    Zonotope
        Φ_K's generators, and V's axis-aligned ones when given.
    """
    if V_half_widths is None:
        return phi
    return Zonotope(phi.center, np.hstack([phi.generators, np.diag(np.asarray(V_half_widths, dtype=float))]))


def tightened_speed_bounds(speed_max: float, tightening: Zonotope) -> list[float]:
    """X̄'s bounds on |vx|, |vy|: ``speed_max`` less the tightening's velocity half-widths."""
    hull = tightening.interval_hull_half_widths()
    return [speed_max - hull[2], speed_max - hull[3]]


def tightened_state_set(X: Polytope, phi: Zonotope, V_half_widths: np.ndarray | None = None) -> Polytope:
    """X̄ = X ⊖ Φ_K, or X̄ = X ⊖ (Φ_K ⊕ V) with V's half-widths (the true-state guarantee).

    With x̂ ∈ x̄* ⊕ Φ_K (the tube) and x − x̂ ∈ V (the estimation error), x̄* ∈ X̄ gives
    x ∈ x̄* ⊕ Φ_K ⊕ V ⊆ X: the TRUE state stays in X. V is a box symmetric about 0, so
    −V = V and Φ_K ⊕ V is the zonotope of Φ_K's generators and V's axis-aligned ones.

    Parameters
    ----------
    X : Polytope
        The state set.
    phi : Zonotope
        Φ_K.
    V_half_widths : np.ndarray, optional
        V's half-widths [x, y, vx, vy]; None: X ⊖ Φ_K (the paper's tightening, the estimate in X).

    Returns
    -------
    Polytope
        X̄ without redundant rows.

    Raises
    ------
    DesignError
        If X̄ is empty, saying which extent of the tube does not fit into X.
    """
    tube = tightening_zonotope(phi, V_half_widths)
    name = "Phi_K" if V_half_widths is None else "Phi_K + V"
    Xbar = X.pontryagin_difference(tube.support)
    if not Xbar.is_empty():
        return Xbar.without_redundant_rows(tol=1e-12)
    hull = tube.interval_hull_half_widths()
    problems = []
    for j, state in enumerate(STATE_NAMES):
        half_range = 0.5 * (X.support(np.eye(4)[j]) + X.support(-np.eye(4)[j]))
        if hull[j] >= half_range:
            what = "speed_max" if j >= 2 else "the workspace's half-extent"
            unit = "m/s" if j >= 2 else "m"
            problems.append(f"{name}'s {state} half-width {hull[j]:.4g} {unit} exceeds {what} "
                            f"{half_range:.4g} {unit} by {hull[j] - half_range:.3g}")
    detail = "; ".join(problems) or f"no single extent is too large, but the polygon is too thin for {name}"
    raise DesignError(f"{name} does not fit in X: Xbar = X - {name} is empty ({detail}); W is too large "
                      "(lower tau_max or speed_max, or tune Q_K, R_K)")


def tightened_input_set(U: Polytope, KPhi: Zonotope, U_box: np.ndarray) -> Polytope:
    """Ū = U ⊖ KΦ_K.

    Parameters
    ----------
    U : Polytope
        The input set.
    KPhi : Zonotope
        K Φ_K.
    U_box : np.ndarray
        Half-widths of U's largest inner box about 0 (for the message).

    Returns
    -------
    Polytope
        Ū without redundant rows.

    Raises
    ------
    DesignError
        If Ū is empty or excludes u = 0 (the steady-state input).
    """
    Ubar = U.pontryagin_difference(KPhi.support)
    need = KPhi.interval_hull_half_widths()
    message = (f"K Phi_K needs ({need[0]:.4g}, {need[1]:.4g}) m/s^2 but U's inner box is only "
               f"({U_box[0]:.4g}, {U_box[1]:.4g}) m/s^2; W is too large (lower tau_max or speed_max)")
    if Ubar.is_empty():
        raise DesignError(f"Ubar = U - K Phi_K is empty: {message}")
    if not Ubar.contains(np.zeros(2), tol=0.0):
        raise DesignError(f"Ubar = U - K Phi_K does not contain u = 0 (the steady-state input): {message}")
    return Ubar.without_redundant_rows(tol=1e-12)


def tracking_set(A: np.ndarray, B: np.ndarray, K: np.ndarray, M_x: np.ndarray, M_u: np.ndarray,
                  Xbar: Polytope, Ubar: Polytope, lam: float, centre: np.ndarray) -> TrackingSetResult:
    """Ω with the λ-contraction taken about the workspace centre, not about the origin.

    X̄ does not contain x = 0 (the workspace is at y ≈ 1 m), and λ·h would relax its rows
    with h < 0 instead of shrinking them. The point x_c = (centre, 0, 0) with u = 0 is an
    equilibrium of the double integrators, so the design is done exactly in the shifted
    coordinates (x − x_c, θ − centre) and the result shifted back.

    Parameters
    ----------
    A, B, K : np.ndarray
        Model and gain (u = K x).
    M_x, M_u : np.ndarray
        Steady-state parametrisation.
    Xbar, Ubar : Polytope
        The tightened sets.
    lam : float
        Contraction λ.
    centre : np.ndarray
        Workspace centre (2,) about which λ contracts.

    Returns
    -------
    TrackingSetResult
        Ω over z = (x, θ) in the original coordinates.

    Raises
    ------
    DesignError
        If the iteration fails (empty set, no convergence).
    """
    x_c = M_x @ centre
    X_shifted = Polytope(Xbar.H, Xbar.h - Xbar.H @ x_c)
    try:
        result = invariant_set_for_tracking(A, B, K, M_x, M_u, X_shifted, Ubar, lam)
    except ValueError as exc:
        raise DesignError(f"Omega: {exc}") from None
    H, h = result.polytope.H, result.polytope.h
    omega = Polytope(H, h + H @ np.concatenate([x_c, centre]))
    return TrackingSetResult(omega, result.iterations, result.rows_before_pruning)
