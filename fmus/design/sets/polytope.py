"""H-polytopes for the offline design: the set ``{z : H z <= h}``.

Zonotopes are in :mod:`.zonotope`; every LP goes through :func:`.lp.maximize_linear`.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.spatial import ConvexHull, HalfspaceIntersection

from .frozen_arrays import store_read_only
from .lp import WarmMaximizer, maximize_linear


@dataclass(frozen=True, eq=False)
class Polytope:
    """The polyhedron ``{z : H z <= h}`` (an H-representation).

    Parameters
    ----------
    H : np.ndarray
        Constraint matrix, shape (m, n); m may be 0 (the whole space).
    h : np.ndarray
        Right-hand side, shape (m,).

    Raises
    ------
    ValueError
        If the shapes do not match or an entry is not finite.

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
        store_read_only(self, "H and h must be finite (no nan or inf)", H=H, h=h)

    @classmethod
    def box(cls, lower: np.ndarray, upper: np.ndarray) -> Polytope:
        """Axis-aligned box ``lower <= z <= upper``.

        Parameters
        ----------
        lower, upper : np.ndarray
            Bounds, shape (n,) each.

        Returns
        -------
        Polytope
            Rows ``+e_i <= upper_i``, then ``-e_i <= -lower_i``.

        Raises
        ------
        ValueError
            If the shapes differ or ``lower > upper`` somewhere.
        """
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
        """Membership of each point.

        Parameters
        ----------
        points : np.ndarray
            Points as rows, shape (k, n).
        tol : float
            Accepted violation per row.

        Returns
        -------
        np.ndarray
            Boolean, shape (k,).
        """
        Z = np.atleast_2d(np.asarray(points, dtype=float))
        if Z.shape[1] != self.dim:
            raise ValueError(f"points must have {self.dim} columns, got {Z.shape}")
        if self.n_rows == 0:
            return np.ones(Z.shape[0], dtype=bool)
        return np.all(Z @ self.H.T <= self.h + tol, axis=1)

    def contains(self, z: np.ndarray, tol: float = 1e-9) -> bool:
        """Membership of a single point ``z``, shape (n,) (``tol`` as in :meth:`contains_each`).

        Returns
        -------
        bool
            ``H z <= h + tol``.
        """
        z = np.asarray(z, dtype=float).ravel()
        if z.size != self.dim:
            raise ValueError(f"point must have {self.dim} entries, got {z.size}")
        return bool(self.contains_each(z[None, :], tol)[0])

    def contains_all(self, points: np.ndarray, tol: float = 1e-9) -> bool:
        """Whether every point lies in the polytope (``points`` and ``tol`` as in :meth:`contains_each`)."""
        return bool(np.all(self.contains_each(points, tol)))

    def support(self, direction: np.ndarray) -> float:
        """Support function ``max {d @ z : H z <= h}``.

        Parameters
        ----------
        direction : np.ndarray
            ``d``, shape (n,).

        Returns
        -------
        float
            The maximum.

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
        """Whether no z satisfies ``H z <= h`` (one feasibility LP).

        Returns
        -------
        bool
            True if the polytope is empty.
        """
        status, _, _ = maximize_linear(np.zeros(self.dim), self.H, self.h)
        return status == "infeasible"

    def chebyshev_center(self) -> tuple[np.ndarray, float]:
        """Centre and radius of the largest Euclidean ball inside the polytope.

        Returns
        -------
        center : np.ndarray
            Shape (n,).
        radius : float
            The ball's radius (0 for a polytope that is not full-dimensional).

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
            The support function ``h_S`` of the subtracted set (e.g. :meth:`.zonotope.Zonotope.support`).

        Returns
        -------
        Polytope
            Rows ``H_i z <= h_i - h_S(H_i)``: exact for an H-represented minuend. It may be empty.
        """
        shrink = np.array([support_of_subtrahend(row) for row in self.H], dtype=float)
        return Polytope(self.H, self.h - shrink)

    def without_redundant_rows(self, tol: float = 1e-9) -> Polytope:
        """Equivalent polytope with redundant rows removed (one LP per row, warm-started: :class:`~.lp.WarmMaximizer`).

        Rows are first scaled to unit norm; satisfied all-zero rows are dropped. Row i is
        redundant if ``max H_i z`` over the rows still kept (without i) is ``<= h_i + tol``.
        Removing rows one at a time keeps exactly one of a set of duplicated rows.

        Parameters
        ----------
        tol : float
            Redundancy tolerance (a distance: the rows have unit norm).

        Returns
        -------
        Polytope
            The same set with unit-norm rows.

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
        rows = WarmMaximizer(H, h)  # the LPs below, warm-started, each decided as maximize_linear's

        def fresh(i: int) -> tuple:
            # The row itself, relaxed by 1, keeps the LP bounded if the others do not.
            return maximize_linear(H[i], np.vstack([H[keep], H[i]]), np.append(h[keep], h[i] + 1.0))

        for i in range(H.shape[0]):
            keep[i] = False
            rows.set_bound(i, h[i] + 1.0)
            keep[i] = rows.exceeds(H[i], h[i] + tol, exact=functools.partial(fresh, i))
            rows.set_bound(i, h[i] if keep[i] else np.inf)
        return Polytope(H[keep], h[keep])

    def cartesian_product(self, other: Polytope) -> Polytope:
        """The product ``self × other`` over stacked coordinates ``(z, w)``.

        Parameters
        ----------
        other : Polytope
            The set of ``w``.

        Returns
        -------
        Polytope
            The rows of ``self`` on ``z``, then those of ``other`` on ``w``.
        """
        H = np.block(
            [
                [self.H, np.zeros((self.n_rows, other.dim))],
                [np.zeros((other.n_rows, self.dim)), other.H],
            ]
        )
        return Polytope(H, np.concatenate([self.h, other.h]))

    def to_dict(self) -> dict[str, list]:
        """Plain-list form for JSON files.

        Returns
        -------
        dict
            ``{"H": [[...]], "h": [...]}``.
        """
        return {"H": [[float(v) for v in row] for row in self.H], "h": [float(v) for v in self.h]}

    @classmethod
    def from_dict(cls, data: dict) -> Polytope:
        """Inverse of :meth:`to_dict`.

        Parameters
        ----------
        data : dict
            ``{"H": [[...]], "h": [...]}`` with at least one row.

        Returns
        -------
        Polytope
            The set.

        Raises
        ------
        ValueError
            If there is no row (the dimension is unknown) or the shapes do not match.
        """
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
        """Vertices of a bounded, full-dimensional 2-D polytope.

        Returns
        -------
        np.ndarray
            The vertices, counter-clockwise, shape (k, 2).

        Raises
        ------
        ValueError
            If the polytope is not 2-D, empty, unbounded or not full-dimensional.
        """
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
