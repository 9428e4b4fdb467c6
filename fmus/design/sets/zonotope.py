"""Zonotopes for the offline design: ``{c + G xi : |xi|_inf <= 1}``.

Their support function is closed-form, and a 2-D zonotope has an exact H-representation
(:meth:`Zonotope.halfspaces_2d`), a :class:`~fmus.design.sets.polytope.Polytope`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .frozen_arrays import store_read_only
from .polytope import Polytope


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
        store_read_only(self, "center and generators must be finite", center=c, generators=G)

    @property
    def dim(self) -> int:
        """Dimension n of the ambient space."""
        return int(self.center.size)

    def support(self, direction: np.ndarray) -> float:
        """Support function ``max {d @ z : z in self}`` in closed form, ``c @ d + sum_i |g_i @ d|``.

        Parameters
        ----------
        direction : np.ndarray
            ``d``, shape (n,), as in :meth:`.polytope.Polytope.support`.
        """
        d = np.asarray(direction, dtype=float).ravel()
        if d.size != self.dim:
            raise ValueError(f"direction must have {self.dim} entries, got {d.size}")
        return float(self.center @ d + np.sum(np.abs(self.generators.T @ d)))

    def interval_hull_half_widths(self) -> np.ndarray:
        """Half-widths of the smallest enclosing axis-aligned box (about the centre).

        Returns
        -------
        np.ndarray
            ``sum_i |g_i|``, shape (n,).
        """
        return np.sum(np.abs(self.generators), axis=1)

    def linear_map(self, M: np.ndarray) -> Zonotope:
        """The image ``{M z : z in self}``.

        Parameters
        ----------
        M : np.ndarray
            The map, shape (k, n).

        Returns
        -------
        Zonotope
            Centre ``M c``, generators ``M G``.
        """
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

        Parameters
        ----------
        zero_tol : float
            Relative length below which a generator counts as zero.
        parallel_tol : float
            ``|sin|`` of the angle below which two generators count as parallel.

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
