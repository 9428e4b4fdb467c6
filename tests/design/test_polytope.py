"""Tests of fmus.design.sets.polytope and fmus.design.sets.zonotope: H-polytopes and zonotopes."""

import itertools

import numpy as np
import pytest
from scipy.spatial import ConvexHull

from fmus.design.sets.lp import maximize_linear
from fmus.design.sets.polytope import Polytope
from fmus.design.sets.zonotope import Zonotope


def random_directions(rng: np.random.Generator, count: int, dim: int) -> np.ndarray:
    directions = rng.normal(size=(count, dim))
    return directions / np.linalg.norm(directions, axis=1, keepdims=True)


def sign_vertices(zonotope: Zonotope) -> np.ndarray:
    """c + G xi for every xi in {-1, 1}^N (the zonotope's vertices are among them)."""
    signs = np.array(list(itertools.product([-1.0, 1.0], repeat=zonotope.generators.shape[1])))
    return zonotope.center + signs @ zonotope.generators.T


def hull_polytope(points: np.ndarray) -> Polytope:
    equations = ConvexHull(points).equations  # a x + b <= 0
    return Polytope(equations[:, :-1], -equations[:, -1])


# ---------------------------------------------------------------- Polytope basics


def test_box_rows_and_support():
    box = Polytope.box([-1.0, 2.0, -3.0], [4.0, 5.0, -1.0])
    assert box.dim == 3 and box.n_rows == 6
    np.testing.assert_array_equal(box.H[:3], np.eye(3))
    np.testing.assert_array_equal(box.h, [4.0, 5.0, -1.0, 1.0, -2.0, 3.0])
    assert box.support(np.array([1.0, 0.0, 0.0])) == pytest.approx(4.0)
    assert box.support(np.array([0.0, -1.0, 0.0])) == pytest.approx(-2.0)
    # support of a box is c.d + sum |d_i| r_i
    d = np.array([0.3, -2.0, 1.5])
    center, radius = np.array([1.5, 3.5, -2.0]), np.array([2.5, 1.5, 1.0])
    assert box.support(d) == pytest.approx(center @ d + np.abs(d) @ radius, abs=1e-9)


def test_contains_single_and_many_points():
    box = Polytope.box([-1.0, -1.0], [1.0, 2.0])
    assert box.contains(np.array([0.5, 1.9]))
    assert box.contains(np.array([1.0, 2.0]))  # on the boundary
    assert not box.contains(np.array([1.1, 0.0]))
    assert box.contains(np.array([1.0 + 1e-10, 0.0]))  # inside the default tolerance
    assert not box.contains(np.array([1.0 + 1e-10, 0.0]), tol=0.0)
    points = np.array([[0.0, 0.0], [-1.0, 2.0], [0.0, 2.5]])
    np.testing.assert_array_equal(box.contains_each(points), [True, True, False])
    assert not box.contains_all(points)
    assert box.contains_all(points[:2])


def test_validation_errors():
    with pytest.raises(ValueError, match="h must have shape"):
        Polytope(np.eye(2), np.ones(3))
    with pytest.raises(ValueError, match="finite"):
        Polytope(np.eye(2), np.array([1.0, np.inf]))
    with pytest.raises(ValueError, match="2-D"):
        Polytope(np.ones(3), np.ones(3))
    with pytest.raises(ValueError, match="generators must have shape"):
        Zonotope(np.zeros(2), np.ones((3, 2)))


def test_support_raises_for_empty_and_unbounded():
    empty = Polytope(np.array([[1.0], [-1.0]]), np.array([-1.0, -1.0]))  # z <= -1 and z >= 1
    assert empty.is_empty()
    with pytest.raises(ValueError, match="empty"):
        empty.support(np.array([1.0]))
    half_plane = Polytope(np.array([[1.0, 0.0]]), np.array([1.0]))
    assert not half_plane.is_empty()
    with pytest.raises(ValueError, match="unbounded"):
        half_plane.support(np.array([0.0, 1.0]))
    assert half_plane.support(np.array([1.0, 0.0])) == pytest.approx(1.0)


def test_small_sets_are_solved_to_relative_accuracy():
    tiny = Polytope.box([-2e-9, -3e-7], [1e-9, 4e-7])
    status, value, argmax = maximize_linear(np.array([1.0, 1.0]), tiny.H, tiny.h)
    assert status == "optimal"
    assert value == pytest.approx(1e-9 + 4e-7, rel=1e-9)
    np.testing.assert_allclose(argmax, [1e-9, 4e-7], rtol=1e-9)


def test_pontryagin_difference_of_boxes_is_a_box():
    outer = Polytope.box([-2.0, -1.0], [3.0, 1.0])
    inner = Polytope.box([-0.5, -0.2], [0.25, 0.3])
    difference = outer.pontryagin_difference(inner.support)
    expected_lower, expected_upper = np.array([-1.5, -0.8]), np.array([2.75, 0.7])
    for d in random_directions(np.random.default_rng(0), 20, 2):
        expected = Polytope.box(expected_lower, expected_upper).support(d)
        assert difference.support(d) == pytest.approx(expected, abs=1e-9)
    # the defining property: z + s stays in outer for the corners s of inner
    corners = np.array(list(itertools.product([-0.5, 0.25], [-0.2, 0.3])))
    for z in Polytope.box(expected_lower, expected_upper).vertices_2d():
        assert outer.contains_all(z + corners)


def test_redundancy_removal_drops_only_redundant_rows():
    box = Polytope.box([-1.0, -1.0], [1.0, 1.0])
    H = np.vstack([box.H, [[1.0, 1.0]], [[0.0, 0.0]], [[2.0, 0.0]], [[1.0, -1.0]]])
    # x+y <= 3 redundant, 0 <= 0.5 trivial, 2x <= 2 duplicates x <= 1, x-y <= 1.5 cuts a corner
    h = np.concatenate([box.h, [3.0, 0.5, 2.0, 1.5]])
    reduced = Polytope(H, h).without_redundant_rows()
    assert reduced.n_rows == 5
    np.testing.assert_allclose(np.linalg.norm(reduced.H, axis=1), 1.0)
    assert any(np.allclose(row, np.array([1.0, -1.0]) / np.sqrt(2.0)) for row in reduced.H)
    assert not any(np.allclose(row, np.array([1.0, 1.0]) / np.sqrt(2.0)) for row in reduced.H)
    for d in random_directions(np.random.default_rng(1), 30, 2):
        assert reduced.support(d) == pytest.approx(Polytope(H, h).support(d), abs=1e-9)


def test_chebyshev_center_of_a_triangle():
    # right triangle with legs 3 and 4: inradius (3 + 4 - 5) / 2 = 1, centre (1, 1)
    triangle = Polytope(np.array([[-1.0, 0.0], [0.0, -1.0], [4.0, 3.0]]), np.array([0.0, 0.0, 12.0]))
    center, radius = triangle.chebyshev_center()
    assert radius == pytest.approx(1.0, abs=1e-9)
    np.testing.assert_allclose(center, [1.0, 1.0], atol=1e-9)


def test_cartesian_product_and_dict_round_trip():
    first, second = Polytope.box([-1.0], [2.0]), Polytope.box([0.0, -3.0], [1.0, 3.0])
    product = first.cartesian_product(second)
    assert product.dim == 3 and product.n_rows == 6
    assert product.contains(np.array([2.0, 1.0, -3.0]))
    assert not product.contains(np.array([2.0, 1.5, 0.0]))
    data = product.to_dict()
    assert isinstance(data["H"][0][0], float) and isinstance(data["h"][0], float)
    restored = Polytope.from_dict(data)
    np.testing.assert_array_equal(restored.H, product.H)
    np.testing.assert_array_equal(restored.h, product.h)


def test_largest_inner_box():
    diamond = Polytope(np.array([[1.0, 1.0], [1.0, -1.0], [-1.0, 1.0], [-1.0, -1.0]]), np.ones(4))
    square = diamond.largest_inner_box_half_widths(np.array([1.0, 1.0]))
    np.testing.assert_allclose(square, [0.5, 0.5], atol=1e-9)
    wide = diamond.largest_inner_box_half_widths(np.array([3.0, 1.0]))
    np.testing.assert_allclose(wide, [0.75, 0.25], atol=1e-9)
    off_centre = diamond.largest_inner_box_half_widths(np.array([1.0, 1.0]), center=np.array([0.5, 0.0]))
    np.testing.assert_allclose(off_centre, [0.25, 0.25], atol=1e-12)
    with pytest.raises(ValueError, match="outside"):
        diamond.largest_inner_box_half_widths(np.ones(2), center=np.array([2.0, 0.0]))


def test_vertices_2d_counter_clockwise():
    box = Polytope.box([0.0, -1.0], [2.0, 1.0])
    vertices = box.vertices_2d()
    assert vertices.shape == (4, 2)
    assert {tuple(np.round(v, 9)) for v in vertices} == {(0.0, -1.0), (2.0, -1.0), (2.0, 1.0), (0.0, 1.0)}
    x, y = vertices[:, 0], vertices[:, 1]
    signed_area = 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)
    assert signed_area == pytest.approx(4.0)  # positive: counter-clockwise
    tiny = Polytope.box([1e-5, -2e-4], [3e-5, 2e-4]).vertices_2d()
    assert len(tiny) == 4 and Polytope.box([1e-5, -2e-4], [3e-5, 2e-4]).contains_all(tiny, tol=1e-15)
    scaled = Polytope(box.H * np.array([[3.0], [0.5], [7.0], [2.0]]), box.h * np.array([3.0, 0.5, 7.0, 2.0]))
    assert {tuple(np.round(v, 9)) for v in scaled.vertices_2d()} == {tuple(np.round(v, 9)) for v in vertices}


# ---------------------------------------------------------------- Zonotope


def test_zonotope_support_matches_lp_over_vertex_hull():
    rng = np.random.default_rng(2)
    zonotope = Zonotope(np.array([0.3, -0.7]), rng.normal(size=(2, 4)))
    hull = hull_polytope(sign_vertices(zonotope))
    for d in random_directions(rng, 25, 2):
        assert zonotope.support(d) == pytest.approx(hull.support(d), abs=1e-9)


def test_zonotope_interval_hull_and_linear_map():
    zonotope = Zonotope(np.array([1.0, 2.0]), np.array([[1.0, -2.0, 0.0], [0.5, 0.0, 3.0]]))
    np.testing.assert_allclose(zonotope.interval_hull_half_widths(), [3.0, 3.5])
    M = np.array([[2.0, 1.0], [0.0, -1.0], [1.0, 1.0]])
    image = zonotope.linear_map(M)
    for d in random_directions(np.random.default_rng(3), 10, 3):
        assert image.support(d) == pytest.approx(zonotope.support(M.T @ d), abs=1e-12)


@pytest.mark.parametrize("seed", [4, 5])
def test_halfspaces_2d_is_exact(seed):
    rng = np.random.default_rng(seed)
    zonotope = Zonotope(rng.normal(size=2), rng.normal(size=(2, 5)))
    polytope = zonotope.halfspaces_2d()
    assert polytope.n_rows == 10
    for row, offset in zip(polytope.H, polytope.h):
        assert offset == pytest.approx(zonotope.support(row), abs=1e-12)
    points = sign_vertices(zonotope)
    slack = np.max(points @ polytope.H.T - polytope.h, axis=1)
    assert np.all(slack <= 1e-12)  # every sign-vertex inside
    assert np.count_nonzero(np.abs(slack) <= 1e-12) >= 10  # and the 2N zonogon vertices on the boundary
    hull = hull_polytope(points)  # exactness: the H-rep's own vertices belong to the zonotope
    assert hull.contains_all(polytope.vertices_2d(), tol=1e-9)
    for d in random_directions(rng, 25, 2):
        assert polytope.support(d) == pytest.approx(zonotope.support(d), abs=1e-9)


def test_halfspaces_2d_merges_parallel_and_drops_zero_generators():
    g = np.array([1.0, 2.0])
    zonotope = Zonotope(np.zeros(2), np.column_stack([g, -2.0 * g, [0.0, 0.0], [1.0, 0.0], 0.5 * g]))
    polytope = zonotope.halfspaces_2d()
    assert polytope.n_rows == 4  # two directions
    merged = Zonotope(np.zeros(2), np.column_stack([3.5 * g, [1.0, 0.0]]))
    for d in random_directions(np.random.default_rng(6), 20, 2):
        assert polytope.support(d) == pytest.approx(merged.support(d), abs=1e-9)
    segment = Zonotope(np.array([1.0, 0.0]), np.column_stack([g])).halfspaces_2d()
    assert segment.contains(np.array([2.0, 2.0])) and not segment.contains(np.array([2.1, 2.2]))
    assert not segment.contains(np.array([1.1, 0.0]))
