"""The maximal admissible invariant set for tracking Ω of the offline design.

:func:`invariant_set_for_tracking`: the set of Limon, Alvarado, Alamo, Camacho, Automatica
2008, by the Gilbert–Tan iteration (IEEE TAC 1991) with one LP per row (warm-started, each
decided as a fresh solve would decide it: :class:`~fmus.design.sets.lp.WarmMaximizer`);
:func:`is_invariant_for_tracking` checks a candidate.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .invariant_sets import invariance_margins, square_matrix
from .lp import WarmMaximizer
from .polytope import Polytope


@dataclass(frozen=True, eq=False)
class TrackingSetResult:
    """Maximal admissible invariant set for tracking Ω^a_{t,K} over z = (x, θ).

    Attributes
    ----------
    polytope : Polytope
        Ω with redundant rows removed (rows have unit norm).
    iterations : int
        The Gilbert–Tan index t* at which every new row was redundant.
    rows_before_pruning : int
        Rows of O_{t*} before redundancy removal.
    """

    polytope: Polytope
    iterations: int
    rows_before_pruning: int


def augmented_dynamics(
    A: np.ndarray, B: np.ndarray, K: np.ndarray, M_x: np.ndarray, M_u: np.ndarray
) -> np.ndarray:
    """Dynamics of z = (x, θ) under ``u = K (x − M_x θ) + M_u θ``, θ constant.

    Parameters
    ----------
    A, B : np.ndarray
        Model, shapes (n, n) and (n, m).
    K : np.ndarray
        Gain (m, n), ``u = K x``.
    M_x, M_u : np.ndarray
        Steady-state parametrisation, shapes (n, p) and (m, p).

    Returns
    -------
    np.ndarray
        ``[[A + B K, B (M_u − K M_x)], [0, I]]``, shape (n + p, n + p).

    Raises
    ------
    ValueError
        If the shapes do not fit.
    """
    A = square_matrix(A, "A")
    B, K = np.atleast_2d(B).astype(float), np.atleast_2d(K).astype(float)
    M_x, M_u = np.atleast_2d(M_x).astype(float), np.atleast_2d(M_u).astype(float)
    n, m = B.shape
    p = M_x.shape[1]
    if A.shape[0] != n or K.shape != (m, n) or M_x.shape != (n, p) or M_u.shape != (m, p):
        raise ValueError(
            f"shapes do not fit: A {A.shape}, B {B.shape}, K {K.shape}, M_x {M_x.shape}, M_u {M_u.shape}"
        )
    return np.block([[A + B @ K, B @ (M_u - K @ M_x)], [np.zeros((p, n)), np.eye(p)]])


def _unit_rows(H: np.ndarray, h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Scale nonzero rows to unit norm; drop satisfied zero rows, reject violated ones."""
    norms = np.linalg.norm(H, axis=1)
    zero = norms == 0.0
    if np.any(h[zero] < 0.0):
        raise ValueError("a constraint 0 <= h_i with h_i < 0: the set is empty")
    return H[~zero] / norms[~zero, None], h[~zero] / norms[~zero]


def invariant_set_for_tracking(
    A: np.ndarray,
    B: np.ndarray,
    K: np.ndarray,
    M_x: np.ndarray,
    M_u: np.ndarray,
    X: Polytope,
    U: Polytope,
    lam: float = 0.99,
    max_iterations: int = 200,
    tol: float = 1e-9,
) -> TrackingSetResult:
    """Maximal admissible invariant set for tracking Ω^a_{t,K} (Limon et al. 2008).

    Over z = (x, θ) with x_s = M_x θ, u_s = M_u θ and ``u = K x + (M_u − K M_x) θ``.
    Constraints: x ∈ X, u ∈ U, and the λ-contracted steady state ``H_x M_x θ <= λ h_x``,
    ``H_u M_u θ <= λ h_u``. Gilbert–Tan: ``O_{t+1} = O_t ∩ {z : G A_aug^{t+1} z <= g}`` over
    the state/input rows G z <= g, each new row checked for redundancy in O_t (one LP per
    row; rows are unit-normalised so ``tol`` is a distance) and only the others added; stop
    at the first t at which every new row is redundant.

    Parameters
    ----------
    A, B, K : np.ndarray
        Model (n×n, n×m) and gain (m×n), u = K x.
    M_x, M_u : np.ndarray
        Steady-state parametrisation, shapes (n, p) and (m, p).
    X, U : Polytope
        State and input constraint sets.
    lam : float
        Contraction λ in (0, 1].
    max_iterations : int
        Largest t tried.
    tol : float
        Redundancy tolerance of the stopping test and of the final pruning.

    Returns
    -------
    TrackingSetResult

    Raises
    ------
    ValueError
        If the constraint set is empty, or the iteration has not converged.
    """
    if not 0.0 < lam <= 1.0:
        raise ValueError(f"lam must be in (0, 1], got {lam}")
    A_aug = augmented_dynamics(A, B, K, M_x, M_u)
    n, p = np.shape(M_x)
    if X.dim != n or U.dim != np.shape(B)[1]:
        raise ValueError(f"X must be {n}-D and U {np.shape(B)[1]}-D, got {X.dim} and {U.dim}")
    K, M_x, M_u = (np.atleast_2d(M).astype(float) for M in (K, M_x, M_u))
    input_map = np.hstack([K, M_u - K @ M_x])  # u = input_map @ z
    G, g = _unit_rows(
        np.vstack([np.hstack([X.H, np.zeros((X.n_rows, p))]), U.H @ input_map]),
        np.concatenate([X.h, U.h]),
    )
    steady_H, steady_h = _unit_rows(  # λ multiplies the bounds (it does not divide them)
        np.hstack([np.zeros((X.n_rows + U.n_rows, n)), np.vstack([X.H @ M_x, U.H @ M_u])]),
        lam * np.concatenate([X.h, U.h]),
    )
    H_set, h_set = np.vstack([G, steady_H]), np.concatenate([g, steady_h])
    if Polytope(H_set, h_set).is_empty():
        raise ValueError("the constraints on (x, θ) are infeasible: Ω would be empty")

    power = A_aug.copy()  # A_aug^{t+1}
    O_t = WarmMaximizer(H_set, h_set)  # the redundancy LPs over O_t, warm-started, decided as maximize_linear's
    for t in range(max_iterations + 1):
        new_H = G @ power
        scale = np.linalg.norm(new_H, axis=1)
        if np.any((scale == 0.0) & (g < 0.0)):
            raise ValueError(f"O_{t + 1} is empty: a zero row with a negative bound")
        keep = np.zeros(len(new_H), dtype=bool)  # the new rows not redundant for O_t
        for i, (row, offset, norm) in enumerate(zip(new_H, g, scale)):
            if norm == 0.0:
                continue
            keep[i] = O_t.exceeds(row / norm, offset / norm + tol)
        if not np.any(keep):  # converged
            omega = Polytope(H_set, h_set)
            return TrackingSetResult(omega.without_redundant_rows(tol), t, omega.n_rows)
        # a row redundant for O_t leaves O_{t+1} unchanged: only the others are added, which
        # keeps the final pruning (one LP per row) short
        H_set = np.vstack([H_set, new_H[keep] / scale[keep, None]])
        h_set = np.concatenate([h_set, g[keep] / scale[keep]])
        if Polytope(H_set, h_set).is_empty():
            raise ValueError(f"O_{t + 1} is empty: no admissible invariant set for tracking")
        O_t.add_rows(new_H[keep] / scale[keep, None], g[keep] / scale[keep])
        power = A_aug @ power
    raise ValueError(f"Gilbert–Tan iteration has not converged in {max_iterations} iterations")


def is_invariant_for_tracking(A_aug: np.ndarray, Omega: Polytope, tol: float = 1e-9) -> tuple[bool, float]:
    """Check ``A_aug Ω ⊆ Ω`` row by row (one LP per row).

    Parameters
    ----------
    A_aug : np.ndarray
        Augmented dynamics (:func:`augmented_dynamics`).
    Omega : Polytope
        The candidate set over z = (x, θ).
    tol : float
        Accepted violation per row.

    Returns
    -------
    invariant : bool
        True if every margin is >= −tol.
    worst_margin : float
        ``min_i h_i − max_{z∈Ω} H_i A_aug z``.
    """
    worst = float(np.min(invariance_margins(square_matrix(A_aug, "A_aug"), Omega, None)))
    return worst >= -tol, worst
