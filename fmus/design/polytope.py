"""Convex sets for the offline design: H-polytopes and zonotopes.

A :class:`Polytope` is the set ``{z : H z <= h}``; a :class:`Zonotope` is
``{c + G xi : |xi|_inf <= 1}``. Linear programmes use ``scipy.optimize.linprog``
with HiGHS; every LP goes through :func:`maximize_linear`, which normalises rows and
rescales the variables so that small sets (an mRPI set is ~1e-4 m wide) are solved
with the same relative accuracy as large ones.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linprog
from scipy.spatial import ConvexHull, HalfspaceIntersection

_HIGHS_OPTIONS = {
    "primal_feasibility_tolerance": 1e-10,
    "dual_feasibility_tolerance": 1e-10,
}


def maximize_linear(
    objective: np.ndarray, H: np.ndarray, h: np.ndarray
) -> tuple[str, float, np.ndarray | None]:
    """Maximise ``objective @ z`` subject to ``H z <= h`` (one HiGHS LP).

    Parameters
    ----------
    objective : np.ndarray
        Cost vector, shape (n,).
    H, h : np.ndarray
        Constraint matrix (m, n) and right-hand side (m,).

    Returns
    -------
    status : str
        ``"optimal"``, ``"infeasible"`` or ``"unbounded"``.
    value : float
        The optimal value (``nan`` if infeasible, ``inf`` if unbounded).
    argmax : np.ndarray or None
        A maximiser, or None when there is none.

    Raises
    ------
    RuntimeError
        If HiGHS reports anything else (iteration limit, numerical trouble).
    """
    c = np.asarray(objective, dtype=float).ravel()
    H = np.asarray(H, dtype=float).reshape(-1, c.size)
    h = np.asarray(h, dtype=float).ravel()
    norms = np.linalg.norm(H, axis=1)
    nonzero = norms > 0.0
    if np.any(h[~nonzero] < 0.0):
        return "infeasible", float("nan"), None
    H_unit = H[nonzero] / norms[nonzero, None]
    h_unit = h[nonzero] / norms[nonzero]
    # z = scale * y keeps the right-hand side O(1); the tolerances are then relative.
    scale = float(np.max(np.abs(h_unit))) if h_unit.size else 1.0
    scale = scale if scale > 0.0 else 1.0
    result = linprog(
        -c,
        A_ub=H_unit if H_unit.size else None,
        b_ub=h_unit / scale if H_unit.size else None,
        bounds=[(None, None)] * c.size,
        method="highs",
        options=_HIGHS_OPTIONS,
    )
    if result.status == 0:
        z = scale * result.x
        return "optimal", float(c @ z), z
    if result.status == 2:
        return "infeasible", float("nan"), None
    if result.status == 3:
        return "unbounded", float("inf"), None
    raise RuntimeError(f"LP failed (HiGHS status {result.status}): {result.message}")


@dataclass(frozen=True, eq=False)
class Polytope:
    """The polyhedron ``{z : H z <= h}`` (an H-representation).

    Parameters
    ----------
    H : np.ndarray
        Constraint matrix, shape (m, n); m may be 0 (the whole space).
    h : np.ndarray
        Right-hand side, shape (m,).

    Notes
    -----
    The arrays are copied to read-only float arrays. Equality is object identity
    (``eq=False``): compare sets with :meth:`support` or :meth:`contains_all`.
    """

    H: np.ndarray
    h: np.ndarray

    def __post_init__(self) -> None:
        H = np.array(self.H, dtype=float)
        h = np.array(self.h, dtype=float)
        if H.ndim != 2 or H.shape[1] < 1:
            raise ValueError(f"H must be a 2-D array with at least one column, got shape {H.shape}")
        if h.ndim != 1 or h.shape[0] != H.shape[0]:
            raise ValueError(f"h must have shape ({H.shape[0]},) to match H {H.shape}, got {h.shape}")
        if not (np.all(np.isfinite(H)) and np.all(np.isfinite(h))):
            raise ValueError("H and h must be finite (no nan or inf)")
        H.setflags(write=False)
        h.setflags(write=False)
        object.__setattr__(self, "H", H)
        object.__setattr__(self, "h", h)

    @classmethod
    def box(cls, lower: np.ndarray, upper: np.ndarray) -> Polytope:
        """Axis-aligned box ``lower <= z <= upper``: rows ``+e_i <= upper_i``, then ``-e_i <= -lower_i``."""
        lower = np.asarray(lower, dtype=float).ravel()
        upper = np.asarray(upper, dtype=float).ravel()
        if lower.shape != upper.shape:
            raise ValueError(f"lower {lower.shape} and upper {upper.shape} differ in shape")
        if np.any(lower > upper):
            raise ValueError("box with lower > upper in some component")
        identity = np.eye(lower.size)
        return cls(np.vstack([identity, -identity]), np.concatenate([upper, -lower]))

    @property
    def dim(self) -> int:
        """Dimension n of the ambient space."""
        return int(self.H.shape[1])

    @property
    def n_rows(self) -> int:
        """Number m of inequality rows."""
        return int(self.H.shape[0])

    def contains_each(self, points: np.ndarray, tol: float = 1e-9) -> np.ndarray:
        """Membership of each point (rows of ``points``): boolean array of shape (k,)."""
        Z = np.atleast_2d(np.asarray(points, dtype=float))
        if Z.shape[1] != self.dim:
            raise ValueError(f"points must have {self.dim} columns, got {Z.shape}")
        if self.n_rows == 0:
            return np.ones(Z.shape[0], dtype=bool)
        return np.all(Z @ self.H.T <= self.h + tol, axis=1)

    def contains(self, z: np.ndarray, tol: float = 1e-9) -> bool:
        """True if ``H z <= h + tol`` for the single point z, shape (n,)."""
        z = np.asarray(z, dtype=float).ravel()
        if z.size != self.dim:
            raise ValueError(f"point must have {self.dim} entries, got {z.size}")
        return bool(self.contains_each(z[None, :], tol)[0])

    def contains_all(self, points: np.ndarray, tol: float = 1e-9) -> bool:
        """True if every row of ``points`` (shape (k, n)) lies in the polytope."""
        return bool(np.all(self.contains_each(points, tol)))

    def support(self, direction: np.ndarray) -> float:
        """Support function ``max {d @ z : H z <= h}``.

        Raises
        ------
        ValueError
            If the polytope is empty or unbounded in this direction.
        """
        d = np.asarray(direction, dtype=float).ravel()
        if d.size != self.dim:
            raise ValueError(f"direction must have {self.dim} entries, got {d.size}")
        status, value, _ = maximize_linear(d, self.H, self.h)
        if status == "infeasible":
            raise ValueError("support of an empty polytope")
        if status == "unbounded":
            raise ValueError(f"polytope is unbounded in direction {d}")
        return value

    def is_empty(self) -> bool:
        """True if no z satisfies ``H z <= h`` (one feasibility LP)."""
        status, _, _ = maximize_linear(np.zeros(self.dim), self.H, self.h)
        return status == "infeasible"

    def chebyshev_center(self) -> tuple[np.ndarray, float]:
        """Centre and radius of the largest Euclidean ball inside the polytope.

        Raises
        ------
        ValueError
            If the polytope is empty or the radius is unbounded.
        """
        norms = np.linalg.norm(self.H, axis=1)
        H_aug = np.hstack([self.H, norms[:, None]])
        H_aug = np.vstack([H_aug, np.append(np.zeros(self.dim), -1.0)])  # radius >= 0
        h_aug = np.append(self.h, 0.0)
        status, radius, solution = maximize_linear(np.append(np.zeros(self.dim), 1.0), H_aug, h_aug)
        if status == "infeasible":
            raise ValueError("Chebyshev centre of an empty polytope")
        if status == "unbounded":
            raise ValueError("polytope contains arbitrarily large balls (unbounded)")
        return solution[:-1], float(radius)

    def pontryagin_difference(self, support_of_subtrahend: Callable[[np.ndarray], float]) -> Polytope:
        """Pontryagin difference ``self ⊖ S = {z : z + s ∈ self for all s ∈ S}``.

        Parameters
        ----------
        support_of_subtrahend : callable
            The support function ``h_S`` of the subtracted set (e.g. ``Zonotope.support``).

        Returns
        -------
        Polytope
            Rows ``H_i z <= h_i - h_S(H_i)``: exact for an H-represented minuend. It may be empty.
        """
        shrink = np.array([support_of_subtrahend(row) for row in self.H], dtype=float)
        return Polytope(self.H, self.h - shrink)

    def without_redundant_rows(self, tol: float = 1e-9) -> Polytope:
        """Equivalent polytope with redundant rows removed (one LP per row).

        Rows are first scaled to unit norm; satisfied all-zero rows are dropped. Row i is
        redundant if ``max H_i z`` over the rows still kept (without i) is ``<= h_i + tol``.
        Removing rows one at a time keeps exactly one of a set of duplicated rows.

        Raises
        ------
        ValueError
            If the polytope is empty.
        """
        if self.is_empty():
            raise ValueError("cannot remove redundant rows of an empty polytope")
        norms = np.linalg.norm(self.H, axis=1)
        nonzero = norms > 0.0
        H = self.H[nonzero] / norms[nonzero, None]
        h = self.h[nonzero] / norms[nonzero]
        keep = np.ones(H.shape[0], dtype=bool)
        for i in range(H.shape[0]):
            keep[i] = False
            # The row itself, relaxed by 1, keeps the LP bounded if the others do not.
            H_others = np.vstack([H[keep], H[i]])
            h_others = np.append(h[keep], h[i] + 1.0)
            status, value, _ = maximize_linear(H[i], H_others, h_others)
            keep[i] = not (status == "optimal" and value <= h[i] + tol)
        return Polytope(H[keep], h[keep])

    def cartesian_product(self, other: Polytope) -> Polytope:
        """The product ``self × other`` over stacked coordinates ``(z, w)``."""
        H = np.block(
            [
                [self.H, np.zeros((self.n_rows, other.dim))],
                [np.zeros((other.n_rows, self.dim)), other.H],
            ]
        )
        return Polytope(H, np.concatenate([self.h, other.h]))

    def to_dict(self) -> dict[str, list]:
        """Plain-list form ``{"H": [[...]], "h": [...]}`` for JSON files."""
        return {"H": [[float(v) for v in row] for row in self.H], "h": [float(v) for v in self.h]}

    @classmethod
    def from_dict(cls, data: dict) -> Polytope:
        """Inverse of :meth:`to_dict`."""
        H = np.asarray(data["H"], dtype=float)
        h = np.asarray(data["h"], dtype=float)
        if H.size == 0:
            raise ValueError("from_dict needs at least one row to know the dimension")
        return cls(H, h)

    def largest_inner_box_half_widths(
        self, shape: np.ndarray, center: np.ndarray | None = None
    ) -> np.ndarray:
        """Half-widths ``t* · shape`` of the largest box ``center ± t · shape`` inside the polytope.

        Parameters
        ----------
        shape : np.ndarray
            Non-negative relative half-widths, shape (n,).
        center : np.ndarray, optional
            Centre of the box; default the Chebyshev centre.

        Returns
        -------
        np.ndarray
            ``t* · shape`` with ``t* = min_i (h_i - H_i c) / (|H_i| @ shape)`` over the rows
            that the box touches (the LP ``max t s.t. H c + t |H| shape <= h`` in closed form).

        Raises
        ------
        ValueError
            If the centre is outside the polytope or the box can grow without bound.
        """
        shape = np.asarray(shape, dtype=float).ravel()
        if shape.size != self.dim or np.any(shape < 0.0):
            raise ValueError(f"shape must be {self.dim} non-negative numbers")
        c = self.chebyshev_center()[0] if center is None else np.asarray(center, dtype=float).ravel()
        slack = self.h - self.H @ c
        if np.any(slack < -1e-12 * max(1.0, float(np.max(np.abs(self.h), initial=0.0)))):
            raise ValueError("box centre lies outside the polytope")
        reach = np.abs(self.H) @ shape
        touching = reach > 0.0
        if not np.any(touching):
            raise ValueError("no row limits a box of this shape: the box is unbounded")
        t_star = max(0.0, float(np.min(slack[touching] / reach[touching])))
        return t_star * shape

    def vertices_2d(self) -> np.ndarray:
        """Vertices of a bounded, full-dimensional 2-D polytope, counter-clockwise, shape (k, 2)."""
        if self.dim != 2:
            raise ValueError(f"vertices_2d needs a 2-D polytope, got dimension {self.dim}")
        for direction in np.vstack([np.eye(2), -np.eye(2)]):
            self.support(direction)  # raises if empty or unbounded
        center, radius = self.chebyshev_center()
        if radius <= 1e-12 * max(1.0, float(np.max(np.abs(center)))):
            raise ValueError("polytope is not full-dimensional (Chebyshev radius ~ 0)")
        # Work in shifted, scaled coordinates y = (z - center) / radius: qhull then sees O(1) data.
        norms = np.linalg.norm(self.H, axis=1)
        nonzero = norms > 0.0
        H = self.H[nonzero] / norms[nonzero, None]
        offsets = (self.h[nonzero] / norms[nonzero] - H @ center) / radius
        halfspaces = np.hstack([H, -offsets[:, None]])
        points = HalfspaceIntersection(halfspaces, np.zeros(2)).intersections
        hull = ConvexHull(points)
        return center + radius * points[hull.vertices]  # 2-D hull vertices are counter-clockwise


@dataclass(frozen=True, eq=False)
class Zonotope:
    """The zonotope ``{center + generators @ xi : |xi|_inf <= 1}``.

    Parameters
    ----------
    center : np.ndarray
        Centre, shape (n,).
    generators : np.ndarray
        Generator matrix, shape (n, N); N may be 0 (a point).
    """

    center: np.ndarray
    generators: np.ndarray

    def __post_init__(self) -> None:
        c = np.array(self.center, dtype=float)
        G = np.array(self.generators, dtype=float)
        if c.ndim != 1 or c.size < 1:
            raise ValueError(f"center must be a non-empty 1-D array, got shape {c.shape}")
        if G.ndim != 2 or G.shape[0] != c.size:
            raise ValueError(f"generators must have shape ({c.size}, N), got {G.shape}")
        if not (np.all(np.isfinite(c)) and np.all(np.isfinite(G))):
            raise ValueError("center and generators must be finite")
        c.setflags(write=False)
        G.setflags(write=False)
        object.__setattr__(self, "center", c)
        object.__setattr__(self, "generators", G)

    @property
    def dim(self) -> int:
        """Dimension n of the ambient space."""
        return int(self.center.size)

    def support(self, direction: np.ndarray) -> float:
        """Closed-form support function ``c @ d + sum_i |g_i @ d|``."""
        d = np.asarray(direction, dtype=float).ravel()
        if d.size != self.dim:
            raise ValueError(f"direction must have {self.dim} entries, got {d.size}")
        return float(self.center @ d + np.sum(np.abs(self.generators.T @ d)))

    def interval_hull_half_widths(self) -> np.ndarray:
        """Half-widths of the smallest enclosing axis-aligned box (about the centre)."""
        return np.sum(np.abs(self.generators), axis=1)

    def linear_map(self, M: np.ndarray) -> Zonotope:
        """The image ``{M z : z in self}``."""
        M = np.atleast_2d(np.asarray(M, dtype=float))
        if M.shape[1] != self.dim:
            raise ValueError(f"map must have {self.dim} columns, got {M.shape}")
        return Zonotope(M @ self.center, M @ self.generators)

    def halfspaces_2d(self, zero_tol: float = 1e-12, parallel_tol: float = 1e-10) -> Polytope:
        """Exact H-representation of a 2-D zonotope (a zonogon).

        Zero generators (norm <= ``zero_tol`` times the largest) are dropped and parallel
        generators (|sin angle| <= ``parallel_tol``) merged; each remaining direction g gives
        the two facet normals ``±perp(g)/|g|``. Every right-hand side is the closed-form
        support of the *whole* zonotope, so the result always contains it, and equals it up to
        the tolerances. A segment (one direction) also gets the two rows along g; a point
        gets the four box rows.

        Returns
        -------
        Polytope
            ``2 p`` rows for p distinct generator directions (4 rows if p <= 1).
        """
        if self.dim != 2:
            raise ValueError(f"halfspaces_2d needs a 2-D zonotope, got dimension {self.dim}")
        G = self.generators
        lengths = np.linalg.norm(G, axis=0)
        largest = float(np.max(lengths, initial=0.0))
        directions: list[np.ndarray] = []
        for j in np.flatnonzero(lengths > zero_tol * largest) if largest > 0.0 else []:
            unit = G[:, j] / lengths[j]
            if not any(abs(unit[0] * u[1] - unit[1] * u[0]) <= parallel_tol for u in directions):
                directions.append(unit)
        normals = [np.array([-u[1], u[0]]) for u in directions]
        if len(directions) == 1:
            normals.append(directions[0])
        if len(directions) == 0:
            normals = [np.array([1.0, 0.0]), np.array([0.0, 1.0])]
        H = np.vstack([np.vstack(normals), -np.vstack(normals)])
        h = np.array([self.support(row) for row in H])
        return Polytope(H, h)
