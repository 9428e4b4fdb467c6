"""Planar geometry and sampling helpers of the robot-specific sets (:mod:`.robot_sets`).

Convex polygons given by counter-clockwise vertices and their H-representations, sampling
grids of positions and velocities, and closed-form extremes over the speed box.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.spatial import HalfspaceIntersection

from .sets.polytope import Polytope


def polygon_polytope(polygon: Sequence[Sequence[float]] | np.ndarray) -> Polytope:
    """The 2-D H-representation of a convex polygon.

    Parameters
    ----------
    polygon : sequence of (x, y)
        The vertices, counter-clockwise.

    Returns
    -------
    Polytope
        One row per edge, with unit outward normals.
    """
    P = np.asarray(polygon, dtype=float)
    edges = np.roll(P, -1, axis=0) - P
    normals = np.column_stack([edges[:, 1], -edges[:, 0]])
    normals /= np.linalg.norm(normals, axis=1)[:, None]
    return Polytope(normals, np.einsum("ij,ij->i", normals, P))


def sample_positions(polygon: Sequence[Sequence[float]] | np.ndarray, grid: tuple[int, int]) -> np.ndarray:
    """Grid points of the polygon's bounding box that lie in the polygon, plus its vertices.

    Parameters
    ----------
    polygon : sequence of (x, y)
        The vertices of a convex polygon, counter-clockwise.
    grid : (int, int)
        Number of grid points along x and along y.

    Returns
    -------
    np.ndarray
        The distinct points, shape (k, 2), sorted.
    """
    P = np.asarray(polygon, dtype=float)
    xs = np.linspace(P[:, 0].min(), P[:, 0].max(), grid[0])
    ys = np.linspace(P[:, 1].min(), P[:, 1].max(), grid[1])
    points = np.array([(x, y) for y in ys for x in xs])
    inside = polygon_polytope(P).contains_each(points, tol=1e-12)
    points = np.vstack([points[inside], P])
    return np.unique(np.round(points, 12), axis=0)


def speed_grid(speed_max: float, n: int) -> list[tuple[float, float]]:
    """The ``n × n`` grid of velocities ``(vx, vy)`` over the box ``|vx|, |vy| <= speed_max``.

    Parameters
    ----------
    speed_max : float
        Half-width of the speed box [m/s].
    n : int
        Points per axis, corners included.

    Returns
    -------
    list of (float, float)
        The velocities, vx-major.
    """
    values = np.linspace(-speed_max, speed_max, n)
    return [(float(vx), float(vy)) for vx in values for vy in values]


def quadratic_extremes(h0: float, a: float, b: float, c: float, s: float) -> tuple[float, float]:
    """Min and max of ``h0 + a vx² + b vx vy + c vy²`` over the box |vx|, |vy| ≤ s (closed form).

    Parameters
    ----------
    h0, a, b, c : float
        Coefficients of the quadratic.
    s : float
        Half-width of the box.

    Returns
    -------
    (float, float)
        The minimum and the maximum.
    """
    candidates = [(0.0, 0.0), (s, s), (s, -s)]
    if c != 0.0 and abs(b * s / (2.0 * c)) <= s:  # stationary point on the edge vx = s
        candidates.append((s, -b * s / (2.0 * c)))
    if a != 0.0 and abs(b * s / (2.0 * a)) <= s:  # ... on the edge vy = s
        candidates.append((-b * s / (2.0 * a), s))
    values = [h0 + a * vx * vx + b * vx * vy + c * vy * vy for vx, vy in candidates]
    return min(values), max(values)  # the form is even in v: the opposite edges add nothing


def prune_2d(H: np.ndarray, h: np.ndarray) -> Polytope:
    """Remove redundant rows of a bounded, full-dimensional 2-D polytope (qhull, then LPs).

    Parameters
    ----------
    H, h : np.ndarray
        Half-space representation ``{u : H u <= h}``, shapes (m, 2) and (m,).

    Returns
    -------
    Polytope
        The same set with unit-norm rows and no redundant row.
    """
    full = Polytope(H, h)
    center, radius = full.chebyshev_center()
    if radius <= 1e-12:
        return full.without_redundant_rows(tol=1e-12)
    norms = np.linalg.norm(H, axis=1)
    Hn, hn = H / norms[:, None], h / norms
    halfspaces = np.hstack([Hn, -(hn - Hn @ center)[:, None] / radius])
    intersection = HalfspaceIntersection(halfspaces, np.zeros(2))
    keep = sorted({int(i) for facet in intersection.dual_facets for i in facet})
    return Polytope(Hn[keep], hn[keep]).without_redundant_rows(tol=1e-12)


def clip_polygon(vertices: np.ndarray, normal: np.ndarray, offset: float) -> np.ndarray:
    """The convex polygon cut by the half-plane ``normal @ u <= offset`` (Sutherland–Hodgman).

    Parameters
    ----------
    vertices : np.ndarray
        Vertices of a convex polygon, counter-clockwise, shape (k, 2).
    normal : np.ndarray
        Normal of the half-plane, shape (2,).
    offset : float
        Its offset.

    Returns
    -------
    np.ndarray
        Vertices of the cut polygon, counter-clockwise, shape (k', 2) (k' = 0 if empty).
    """
    out = []
    for P, Q in zip(vertices, np.roll(vertices, -1, axis=0)):
        fp, fq = normal @ P - offset, normal @ Q - offset
        if fp <= 0.0:
            out.append(P)
        if fp * fq < 0.0:
            out.append(P + (Q - P) * fp / (fp - fq))
    return np.array(out).reshape(-1, 2)


def vertex_samples(polygon: Polytope, directions: int) -> np.ndarray:
    """Vertices of a 2-D polytope, or those that maximise ``d @ u`` for evenly spread ``d``.

    Parameters
    ----------
    polygon : Polytope
        A bounded, full-dimensional 2-D polytope.
    directions : int
        Number of directions ``d``; 0 or less: every vertex.

    Returns
    -------
    np.ndarray
        The chosen vertices, counter-clockwise, shape (k, 2).
    """
    vertices = polygon.vertices_2d()
    if directions <= 0:
        return vertices
    angles = np.linspace(0.0, 2.0 * np.pi, directions, endpoint=False)
    chosen = np.unique(np.argmax(vertices @ np.vstack([np.cos(angles), np.sin(angles)]), axis=0))
    return vertices[chosen]  # argmax indices ascend, so the CCW order is kept


def pull_inside(poly: Polytope, p: np.ndarray, step: np.ndarray, centre: np.ndarray) -> float:
    """Smallest t >= 0 with p' = p + t (centre − p) and p' + step both in the polygon.

    Parameters
    ----------
    poly : Polytope
        The polygon.
    p : np.ndarray
        The point, shape (2,).
    step : np.ndarray
        The displacement that must stay in the polygon too, shape (2,).
    centre : np.ndarray
        A point inside the polygon to pull towards, shape (2,).

    Returns
    -------
    float
        t, or ``inf`` if no t does.
    """
    a = np.concatenate([poly.H @ p - poly.h, poly.H @ (p + step) - poly.h])
    b = np.tile(poly.H @ (centre - p), 2)
    violated = a > 0.0
    if np.any(violated & (b >= 0.0)):
        return np.inf
    return float(np.max(a[violated] / -b[violated], initial=0.0))
