"""2-D views of the design's sets for the figures: sections and projections of H-representations.

- a section fixes the other coordinates at a point: ``{z[dims] : H z ≤ h, z[rest] = p[rest]}``
  (:func:`section_2d`);
- a projection is outer-approximated by its support function in 72 directions, one LP each
  (:func:`projection_2d`); exact for the decoupled box/zonotope sets of this design up to
  the direction grid.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from fmus.design.lp import maximize_linear
from fmus.design.polytope import Polytope
from fmus.runtime.control.design_data import HalfSpaces


def section_2d(hs: HalfSpaces, dims: Sequence[int], point: Sequence[float]) -> np.ndarray | None:
    """Vertices (CCW) of the 2-D section of ``{z : H z ≤ h}`` through ``point``.

    Parameters
    ----------
    hs : HalfSpaces
        The set.
    dims : sequence of two int
        The plotted coordinates.
    point : sequence of float
        Full-dimensional point; the coordinates not in ``dims`` are fixed at its values.

    Returns
    -------
    np.ndarray or None
        Vertices, shape (k, 2), or None if the section is empty, unbounded or flat.
    """
    dims = list(dims)
    rest = [i for i in range(hs.H.shape[1]) if i not in dims]
    p = np.asarray(point, dtype=float)
    return vertices_2d(hs.H[:, dims], hs.h - hs.H[:, rest] @ p[rest])


def vertices_2d(H: np.ndarray, h: np.ndarray) -> np.ndarray | None:
    """Vertices (CCW) of ``{z : H z <= h}`` in 2-D, or None if empty, unbounded or flat."""
    norms = np.linalg.norm(H, axis=1)
    scale = float(np.max(norms, initial=0.0))
    live = norms > 1e-12 * scale
    if scale == 0.0 or np.any(h[~live] < -1e-9):
        return None
    # drop the rows that vanish in the section (numerically zero normals)
    try:
        return Polytope(H[live], h[live]).vertices_2d()
    except (ValueError, RuntimeError):
        return None


def projection_2d(hs: HalfSpaces, dims: Sequence[int], n_directions: int = 72) -> np.ndarray | None:
    """Vertices (CCW) of an outer approximation of the projection onto ``dims``.

    Parameters
    ----------
    hs : HalfSpaces
        The set.
    dims : sequence of two int
        The coordinates projected onto.
    n_directions : int
        Number of support directions (evenly spaced angles).

    Returns
    -------
    np.ndarray or None
        Vertices, shape (k, 2), or None if the set is empty or unbounded.
    """
    angles = np.linspace(0.0, 2.0 * np.pi, n_directions, endpoint=False)
    D = np.column_stack([np.cos(angles), np.sin(angles)])
    support = []
    for d2 in D:
        d = np.zeros(hs.H.shape[1])
        d[list(dims)] = d2
        status, value, _ = maximize_linear(d, hs.H, hs.h)
        if status != "optimal":
            return None
        support.append(value)
    return vertices_2d(D, np.array(support))


def support_value(hs: HalfSpaces, direction: Sequence[float]) -> float | None:
    """The support function of ``hs`` in ``direction`` (one LP); ``None`` if empty or unbounded."""
    status, value, _ = maximize_linear(np.asarray(direction, dtype=float), hs.H, hs.h)
    return value if status == "optimal" else None
