"""Robust positively invariant sets of the offline design (the tube Φ_K).

- :func:`minimal_rpi_outer_approximation`: Raković, Kerrigan, Kouramas, Mayne, "Invariant
  approximations of the minimal robust positively invariant set", IEEE TAC 2005, for a
  symmetric box disturbance set (closed-form support functions, no vertex enumeration).
- :func:`decoupled_zonotope_halfspaces`: exact H-representation of such a set when the
  axes are decoupled (a product of 2-D zonotopes).
- :func:`is_robust_positively_invariant`: the check, one LP per row.

The invariant set for tracking Ω is in :mod:`.tracking_set`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from .lp import maximize_linear
from .polytope import Polytope
from .zonotope import Zonotope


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


def square_matrix(M: np.ndarray, name: str) -> np.ndarray:
    """``M`` as a finite square float matrix.

    Parameters
    ----------
    M : np.ndarray
        The matrix (a scalar is 1x1).
    name : str
        Its name, for the message.

    Returns
    -------
    np.ndarray
        A 2-D float array.

    Raises
    ------
    ValueError
        If it is not square or not finite.
    """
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
    A = square_matrix(A_K, "A_K")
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
    for _ in range(max_s):
        terms.append(power_E)
        partial_support += np.sum(np.abs(power_E), axis=1)
        power_E = A @ power_E
        alpha = float(np.max(np.sum(np.abs(power_E), axis=1)[tested] / w_used[tested]))
        if alpha < 1.0 and alpha / (1.0 - alpha) * float(np.max(partial_support)) <= epsilon:
            break
    else:
        raise ValueError(f"no s <= {max_s} meets the ε = {epsilon:g} test; raise max_s or ε")
    s = len(terms)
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


def invariance_margins(
    A: np.ndarray, region: Polytope, disturbance_support: Callable[[np.ndarray], float] | None
) -> np.ndarray:
    """Invariance margins ``h_i − max_{z∈region} H_i A z − h_D(H_i)`` of every row i (one LP per row).

    Parameters
    ----------
    A : np.ndarray
        The dynamics, z+ = A z (+ d).
    region : Polytope
        The candidate set ``{z : H z <= h}``.
    disturbance_support : callable or None
        The support function h_D of the disturbance set, None for no disturbance.

    Returns
    -------
    np.ndarray
        One margin per row (negative: a violation).

    Raises
    ------
    ValueError
        If the region is empty or unbounded.
    """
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
    A = square_matrix(A_K, "A_K")
    if isinstance(W, (Polytope, Zonotope)):
        support = W.support
    else:
        half_widths = np.asarray(W, dtype=float).ravel()
        if half_widths.size != A.shape[0] or np.any(half_widths < 0.0):
            raise ValueError(f"box half-widths must be {A.shape[0]} non-negative numbers")

        def support(row: np.ndarray) -> float:
            return float(np.abs(row) @ half_widths)

    worst = float(np.min(invariance_margins(A, Phi, support)))
    return worst >= -tol, worst
