"""2-D views of the design's sets for the figures: sections and projections of H-representations.

- a section fixes the other coordinates at a point: ``{z[dims] : H z ≤ h, z[rest] = p[rest]}``
  (:func:`section_2d`);
- a projection is outer-approximated by its support function in 72 directions, one LP each
  (:func:`projection_2d`); exact for the decoupled box/zonotope sets of this design up to
  the direction grid. A projection is computed once per process for a set's content and
  reused (the tube figure and the set figure project the same Φ_K).
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import lru_cache

import numpy as np

from fmus.design.sets.lp import maximize_linear
from fmus.design.sets.polytope import Polytope
from fmus.runtime.design_data import HalfSpaces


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
        Vertices, shape (k, 2), or None if the set is empty or unbounded. A new array on
        every call; the LPs are solved once per set content, ``dims`` and ``n_directions``.
    """
    H, h = np.asarray(hs.H, dtype=float), np.asarray(hs.h, dtype=float)
    vertices = _projection(H.shape, H.tobytes(), h.tobytes(), tuple(int(d) for d in dims), int(n_directions))
    return None if vertices is None else vertices.copy()


@lru_cache(maxsize=32)
def _projection(shape: tuple[int, int], H_bytes: bytes, h_bytes: bytes, dims: tuple[int, ...],
                n_directions: int) -> np.ndarray | None:
    """:func:`projection_2d` of the set whose rows and right-hand side have these bytes."""
    H = np.frombuffer(H_bytes, dtype=float).reshape(shape)
    h = np.frombuffer(h_bytes, dtype=float)
    angles = np.linspace(0.0, 2.0 * np.pi, n_directions, endpoint=False)
    D = np.column_stack([np.cos(angles), np.sin(angles)])
    support = []
    for d2 in D:
        d = np.zeros(shape[1])
        d[list(dims)] = d2
        status, value, _ = maximize_linear(d, H, h)
        if status != "optimal":
            return None
        support.append(value)
    return vertices_2d(D, np.array(support))


def support_value(hs: HalfSpaces, direction: Sequence[float]) -> float | None:
    """The support function of ``hs`` in ``direction`` (one LP); ``None`` if empty or unbounded."""
    status, value, _ = maximize_linear(np.asarray(direction, dtype=float), hs.H, hs.h)
    return value if status == "optimal" else None
