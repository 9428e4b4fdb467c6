"""Invariant sets of the offline design.

- :func:`minimal_rpi_outer_approximation`: Raković, Kerrigan, Kouramas, Mayne, "Invariant
  approximations of the minimal robust positively invariant set", IEEE TAC 2005, for a
  symmetric box disturbance set (closed-form support functions, no vertex enumeration).
- :func:`decoupled_zonotope_halfspaces`: exact H-representation of such a set when the
  axes are decoupled (a product of 2-D zonotopes).
- :func:`invariant_set_for_tracking`: the maximal admissible invariant set for tracking
  of Limon, Alvarado, Alamo, Camacho, Automatica 2008, by the Gilbert–Tan iteration
  (IEEE TAC 1991) with one LP per row.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from .polytope import Polytope, Zonotope, maximize_linear


@dataclass(frozen=True, eq=False)
class RpiResult:
    """Outer ε-approximation Φ of the minimal RPI set (Raković et al. 2005).

    Attributes
    ----------
    zonotope : Zonotope
        Φ = (1 − α)^{-1} ⊕_{i<s} A_K^i W, generators (1 − α)^{-1} A_K^i diag(ŵ).
    s : int
        Number of Minkowski terms.
    alpha : float
        Smallest α with A_K^s W ⊆ α W.
    epsilon : float
        Requested accuracy: Φ ⊆ F_∞ ⊕ {|e|_∞ ≤ ε}.
    w_half_widths_used : np.ndarray
        Box half-widths actually used (differs from the input where a zero width was inflated).
    inflated_components : tuple of int
        Components whose zero half-width was replaced by a small positive one (see
        :func:`minimal_rpi_outer_approximation`).
    """

    zonotope: Zonotope
    s: int
    alpha: float
    epsilon: float
    w_half_widths_used: np.ndarray
    inflated_components: tuple[int, ...]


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


def _square_matrix(M: np.ndarray, name: str) -> np.ndarray:
    M = np.atleast_2d(np.asarray(M, dtype=float))
    if M.ndim != 2 or M.shape[0] != M.shape[1] or not np.all(np.isfinite(M)):
        raise ValueError(f"{name} must be a finite square matrix, got shape {M.shape}")
    return M


def minimal_rpi_outer_approximation(
    A_K: np.ndarray,
    w_half_widths: np.ndarray,
    epsilon: float = 1e-4,
    max_s: int = 500,
    zero_width_inflation: float = 1e-3,
) -> RpiResult:
    """Outer ε-approximation of the minimal RPI set of ``e+ = A_K e + w``, ``|w_i| <= ŵ_i``.

    Finds the smallest s with A_K^s W ⊆ α W and ``α/(1−α) M(s) <= ε``, where
    ``α(s) = max_i h_{A^s W}(e_i)/ŵ_i`` and ``M(s) = max_j sum_{i<s} h_{A^i W}(e_j)``
    (support functions of the box images in closed form, ``h_{A^i W}(e_j) = |A^i diag(ŵ)|`` row sums).
    The result is RPI and contains the minimal RPI set F_∞; it lies in F_∞ ⊕ ε·B_∞.

    Parameters
    ----------
    A_K : np.ndarray
        Schur-stable closed-loop matrix A + B K, shape (n, n).
    w_half_widths : np.ndarray
        Half-widths ŵ >= 0 of the symmetric box W, shape (n,).
    epsilon : float
        Accuracy ε (∞-norm, in the units of the state).
    max_s : int
        Give up (ValueError) beyond this many terms.
    zero_width_inflation : float
        A zero half-width ŵ_i is kept at 0 if no disturbance ever reaches component i
        (it is outside the reachable subspace of (A_K, diag(ŵ))). If disturbances do reach
        it, A^s W ⊄ α W for every α and the test cannot stop, so ŵ_i is replaced by
        ``zero_width_inflation * max(ŵ)`` (listed in ``inflated_components``). The set is
        then the approximation for the larger box W' ⊇ W: still RPI for W and containing
        F_∞(W), with the extra conservatism of F_∞(W' − W).

    Returns
    -------
    RpiResult
    """
    A = _square_matrix(A_K, "A_K")
    n = A.shape[0]
    w = np.asarray(w_half_widths, dtype=float).ravel()
    if w.size != n or np.any(w < 0.0) or not np.all(np.isfinite(w)):
        raise ValueError(f"w_half_widths must be {n} finite non-negative numbers")
    if not epsilon > 0.0:
        raise ValueError("epsilon must be positive")
    spectral_radius = float(np.max(np.abs(np.linalg.eigvals(A))))
    if spectral_radius >= 1.0:
        raise ValueError(f"A_K is not Schur stable (spectral radius {spectral_radius:.6g})")
    if not np.any(w > 0.0):
        return RpiResult(Zonotope(np.zeros(n), np.zeros((n, 0))), 0, 0.0, float(epsilon), w, ())

    # Components reached by the disturbance: rows of [E, A E, ..., A^{n-1} E].
    E = np.diag(w)[:, w > 0.0]
    blocks = [E]
    for _ in range(n - 1):
        blocks.append(A @ blocks[-1])
    reachability = np.max(np.abs(np.hstack(blocks)), axis=1)
    reached = reachability > 1e-12 * float(np.max(reachability))
    inflated = np.flatnonzero((w == 0.0) & reached)
    w_used = w.copy()
    w_used[inflated] = zero_width_inflation * float(np.max(w))
    tested = w_used > 0.0  # the others are unreachable: their rows of A^s E are rounding noise
    E = np.diag(w_used)[:, tested]

    terms: list[np.ndarray] = []
    partial_support = np.zeros(n)  # sum_{i<s} h_{A^i W}(e_j), for every j
    power_E = E  # A^s E
    for s in range(1, max_s + 1):
        terms.append(power_E)
        partial_support += np.sum(np.abs(power_E), axis=1)
        power_E = A @ power_E
        alpha = float(np.max(np.sum(np.abs(power_E), axis=1)[tested] / w_used[tested]))
        if alpha < 1.0 and alpha / (1.0 - alpha) * float(np.max(partial_support)) <= epsilon:
            break
    else:
        raise ValueError(f"no s <= {max_s} meets the ε = {epsilon:g} test; raise max_s or ε")
    zonotope = Zonotope(np.zeros(n), np.hstack(terms) / (1.0 - alpha))
    return RpiResult(zonotope, s, alpha, float(epsilon), w_used, tuple(int(i) for i in inflated))


def decoupled_zonotope_halfspaces(zonotope: Zonotope, axis_groups: Sequence[Sequence[int]]) -> Polytope:
    """Exact H-representation of a zonotope whose generators each live in one coordinate pair.

    Parameters
    ----------
    zonotope : Zonotope
        The set, e.g. Φ_K over [x, y, vx, vy].
    axis_groups : sequence of pairs of int
        A partition of the coordinates into pairs, e.g. ``[(0, 2), (1, 3)]``.

    Returns
    -------
    Polytope
        The product of the 2-D zonotopes of each group (:meth:`Zonotope.halfspaces_2d`), rows
        lifted into the full coordinates. It always contains the zonotope (it is the product
        of its projections) and equals it when no generator couples groups.

    Raises
    ------
    ValueError
        If the groups are not a partition into pairs, or a generator has components in two
        groups beyond 1e-12 of its norm.
    """
    n = zonotope.dim
    groups = [tuple(int(i) for i in group) for group in axis_groups]
    if any(len(group) != 2 for group in groups):
        raise ValueError("every axis group must have exactly two coordinates")
    if sorted(i for group in groups for i in group) != list(range(n)):
        raise ValueError(f"axis groups {groups} are not a partition of range({n})")
    G = zonotope.generators
    lengths = np.linalg.norm(G, axis=0)
    for j in np.flatnonzero(lengths > 0.0):
        group_norms = np.array([np.linalg.norm(G[list(group), j]) for group in groups])
        if np.count_nonzero(group_norms > 1e-12 * lengths[j]) > 1:
            raise ValueError(f"generator {j} couples the groups {groups}: {G[:, j]}")
    rows, offsets = [], []
    for group in groups:
        index = list(group)
        planar = Zonotope(zonotope.center[index], G[index, :]).halfspaces_2d()
        lifted = np.zeros((planar.n_rows, n))
        lifted[:, index] = planar.H
        rows.append(lifted)
        offsets.append(planar.h)
    return Polytope(np.vstack(rows), np.concatenate(offsets))


def _invariance_margins(
    A: np.ndarray, region: Polytope, disturbance_support: Callable[[np.ndarray], float] | None
) -> np.ndarray:
    """``h_i − max_{z∈region} H_i A z − h_D(H_i)`` for every row i (one LP per row)."""
    margins = np.empty(region.n_rows)
    for i, (row, offset) in enumerate(zip(region.H, region.h)):
        status, value, _ = maximize_linear(row @ A, region.H, region.h)
        if status != "optimal":
            raise ValueError(f"the set is {status}: invariance is not defined")
        push = 0.0 if disturbance_support is None else disturbance_support(row)
        margins[i] = offset - value - push
    return margins


def is_robust_positively_invariant(
    A_K: np.ndarray,
    W: Polytope | Zonotope | np.ndarray,
    Phi: Polytope,
    tol: float = 1e-9,
) -> tuple[bool, float]:
    """Check ``A_K Φ ⊕ W ⊆ Φ`` row by row.

    Parameters
    ----------
    A_K : np.ndarray
        Closed-loop matrix, shape (n, n).
    W : Polytope, Zonotope or np.ndarray
        The disturbance set, or the half-widths ŵ of a symmetric box.
    Phi : Polytope
        The candidate set.
    tol : float
        Accepted violation per row (in the units of the row).

    Returns
    -------
    invariant : bool
        True if every margin is >= −tol.
    worst_margin : float
        ``min_i h_i − max_{e∈Φ} H_i A_K e − h_W(H_i)`` (negative means a violation).
    """
    A = _square_matrix(A_K, "A_K")
    if isinstance(W, (Polytope, Zonotope)):
        support = W.support
    else:
        half_widths = np.asarray(W, dtype=float).ravel()
        if half_widths.size != A.shape[0] or np.any(half_widths < 0.0):
            raise ValueError(f"box half-widths must be {A.shape[0]} non-negative numbers")

        def support(row: np.ndarray) -> float:
            return float(np.abs(row) @ half_widths)

    worst = float(np.min(_invariance_margins(A, Phi, support)))
    return worst >= -tol, worst


def augmented_dynamics(
    A: np.ndarray, B: np.ndarray, K: np.ndarray, M_x: np.ndarray, M_u: np.ndarray
) -> np.ndarray:
    """Dynamics of z = (x, θ) under ``u = K (x − M_x θ) + M_u θ``, θ constant.

    Returns
    -------
    np.ndarray
        ``[[A + B K, B (M_u − K M_x)], [0, I]]``, shape (n + p, n + p).
    """
    A = _square_matrix(A, "A")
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
    the state/input rows G z <= g; stop at the first t at which every new row is redundant
    for O_t (one LP per row; rows are unit-normalised so ``tol`` is a distance).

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
    for t in range(max_iterations + 1):
        new_H = G @ power
        scale = np.linalg.norm(new_H, axis=1)
        converged = True
        if np.any((scale == 0.0) & (g < 0.0)):
            raise ValueError(f"O_{t + 1} is empty: a zero row with a negative bound")
        for row, offset, norm in zip(new_H, g, scale):
            if norm == 0.0:
                continue
            status, value, _ = maximize_linear(row / norm, H_set, h_set)
            if not (status == "optimal" and value <= offset / norm + tol):
                converged = False
                break
        if converged:
            omega = Polytope(H_set, h_set)
            return TrackingSetResult(omega.without_redundant_rows(tol), t, omega.n_rows)
        keep = scale > 0.0
        H_set = np.vstack([H_set, new_H[keep] / scale[keep, None]])
        h_set = np.concatenate([h_set, g[keep] / scale[keep]])
        if Polytope(H_set, h_set).is_empty():
            raise ValueError(f"O_{t + 1} is empty: no admissible invariant set for tracking")
        power = A_aug @ power
    raise ValueError(f"Gilbert–Tan iteration has not converged in {max_iterations} iterations")


def is_invariant_for_tracking(A_aug: np.ndarray, Omega: Polytope, tol: float = 1e-9) -> tuple[bool, float]:
    """Check ``A_aug Ω ⊆ Ω`` row by row (one LP per row).

    Returns
    -------
    invariant : bool
        True if every margin is >= −tol.
    worst_margin : float
        ``min_i h_i − max_{z∈Ω} H_i A_aug z``.
    """
    worst = float(np.min(_invariance_margins(_square_matrix(A_aug, "A_aug"), Omega, None)))
    return worst >= -tol, worst
