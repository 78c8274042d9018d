from __future__ import annotations

import math

import numpy as np
import pytest

from cog_ros.core.errors import ShapeError
from cog_ros.core.geometry.polygon import (
    clip_convex_polygon,
    clip_convex_polygons,
    convex_intersection_area,
    ensure_ccw,
    polygon_area,
    polygon_signed_area,
)

UNIT_SQUARE = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])


def _random_convex_quads(rng: np.random.Generator, n: int) -> np.ndarray:
    """Points on a circle at sorted angles (a convex cyclic quad), then a random affine map
    (which keeps convexity): general convex quads of either orientation."""
    angles = np.sort(rng.uniform(0, 2 * np.pi, (n, 4)), axis=1)
    quads = np.stack([np.cos(angles), np.sin(angles)], axis=-1)
    linear = rng.normal(0, 1.0, (n, 2, 2))
    shift = rng.uniform(-0.3, 0.3, (n, 1, 2))
    return quads @ linear + shift


def _rotated_rectangle(center, half, yaw) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    local = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * half
    return np.asarray(center) + local @ np.array([[c, s], [-s, c]])


def _inside_convex(points: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    poly = ensure_ccw(polygon)
    edge = np.roll(poly, -1, axis=0) - poly
    rel = points[:, None, :] - poly[None]
    return np.all(edge[None, :, 0] * rel[..., 1] - edge[None, :, 1] * rel[..., 0] >= 0, axis=1)


def test_signed_area_orientation_and_ensure_ccw():
    assert polygon_signed_area(UNIT_SQUARE) == pytest.approx(1.0)
    clockwise = UNIT_SQUARE[::-1]
    assert polygon_signed_area(clockwise) == pytest.approx(-1.0)
    assert polygon_area(clockwise) == pytest.approx(1.0)
    fixed = ensure_ccw(np.stack([UNIT_SQUARE, clockwise]))
    assert np.all(np.asarray(polygon_signed_area(fixed)) > 0)


def test_axis_aligned_rectangles_match_interval_product():
    rng = np.random.default_rng(3)
    lo_a, lo_b = rng.uniform(-1, 1, (50, 2)), rng.uniform(-1, 1, (50, 2))
    hi_a, hi_b = lo_a + rng.uniform(0.1, 1.5, (50, 2)), lo_b + rng.uniform(0.1, 1.5, (50, 2))

    def rect(lo, hi):
        return np.stack([lo, [hi[0], lo[1]], hi, [lo[0], hi[1]]])

    a = np.stack([rect(lo, hi) for lo, hi in zip(lo_a, hi_a)])
    b = np.stack([rect(lo, hi) for lo, hi in zip(lo_b, hi_b)])
    overlap = np.clip(np.minimum(hi_a, hi_b) - np.maximum(lo_a, lo_b), 0, None)
    np.testing.assert_allclose(convex_intersection_area(a, b), overlap.prod(axis=1), atol=1e-12)


def test_random_convex_quads_match_grid_estimate():
    rng = np.random.default_rng(11)
    a, b = _random_convex_quads(rng, 24), _random_convex_quads(rng, 24)
    areas = convex_intersection_area(a, b)
    assert np.count_nonzero(areas > 0.05) >= 8  # the sample exercises real overlaps
    cells = 200
    for qa, qb, area in zip(a, b, areas):
        # Cell centres of a grid over qa's bounding box (the intersection lies inside qa).
        lo, hi = qa.min(axis=0), qa.max(axis=0)
        fractions = (np.arange(cells) + 0.5) / cells
        gx, gy = np.meshgrid(
            lo[0] + fractions * (hi[0] - lo[0]), lo[1] + fractions * (hi[1] - lo[1])
        )
        grid = np.column_stack([gx.ravel(), gy.ravel()])
        cell_area = np.prod(hi - lo) / cells**2
        estimate = np.count_nonzero(_inside_convex(grid, qa) & _inside_convex(grid, qb))
        assert area == pytest.approx(estimate * cell_area, abs=2e-3 * np.prod(hi - lo))


def test_intersection_is_symmetric_and_orientation_free():
    rng = np.random.default_rng(5)
    a, b = _random_convex_quads(rng, 40), _random_convex_quads(rng, 40)
    forward = convex_intersection_area(a, b)
    np.testing.assert_allclose(convex_intersection_area(b, a), forward, atol=1e-12)
    np.testing.assert_allclose(convex_intersection_area(a[:, ::-1], b), forward, atol=1e-12)
    np.testing.assert_allclose(convex_intersection_area(a, b[:, ::-1]), forward, atol=1e-12)
    np.testing.assert_allclose(convex_intersection_area(a, a), polygon_area(a), rtol=1e-12)
    assert np.all(forward <= np.minimum(polygon_area(a), polygon_area(b)) + 1e-12)


def test_rotated_rectangles_sharing_edge_lines():
    # Same yaw, faces on common lines (as grid-aligned hypotheses): overlap is 0.5 x 0.6 in
    # the rotated frame. Collinear edges must be counted once.
    yaw = 0.3
    heading = np.array([math.cos(yaw), math.sin(yaw)])
    a = _rotated_rectangle([2.0, 1.0], [0.5, 0.3], yaw)
    b = _rotated_rectangle(np.array([2.0, 1.0]) + 0.5 * heading, [0.5, 0.3], yaw)
    assert convex_intersection_area(a[None], b[None])[0] == pytest.approx(0.3, rel=1e-12)
    touching = _rotated_rectangle(np.array([2.0, 1.0]) + 1.0 * heading, [0.5, 0.3], yaw)
    assert convex_intersection_area(a[None], touching[None])[0] == pytest.approx(0, abs=1e-12)


def test_octagon_of_square_and_rotated_square():
    square = UNIT_SQUARE - 0.5
    diamond = _rotated_rectangle([0, 0], [0.5, 0.5], math.pi / 4)
    octagon = clip_convex_polygon(square, diamond)
    assert octagon.shape == (8, 2)
    # 1 minus four corner triangles with legs 1 - sqrt(2)/2.
    assert polygon_area(octagon) == pytest.approx(2 * math.sqrt(2) - 2, rel=1e-12)
    assert polygon_signed_area(octagon) > 0


def test_disjoint_and_contained():
    far = UNIT_SQUARE + 5.0
    assert clip_convex_polygon(UNIT_SQUARE, far).shape == (0, 2)
    inner = 0.25 + 0.5 * UNIT_SQUARE
    np.testing.assert_allclose(
        np.sort(clip_convex_polygon(UNIT_SQUARE, inner), axis=0), np.sort(inner, axis=0)
    )
    batch = clip_convex_polygons(np.stack([UNIT_SQUARE] * 2), np.stack([far, inner]))
    assert batch.shape[0] == 2
    np.testing.assert_allclose(polygon_area(batch), [0.0, 0.25], atol=1e-15)


def test_degenerate_clip_polygon_gives_zero():
    flat = np.array([[0.2, 0.5], [0.8, 0.5], [0.8, 0.5], [0.2, 0.5]])
    assert convex_intersection_area(UNIT_SQUARE[None], flat[None])[0] == 0.0


def test_shape_errors():
    with pytest.raises(ShapeError, match=r'expected shape \(N, K>=3, 2\)'):
        convex_intersection_area(UNIT_SQUARE, UNIT_SQUARE)
    with pytest.raises(ShapeError, match='as many clip polygons'):
        convex_intersection_area(np.stack([UNIT_SQUARE] * 2), UNIT_SQUARE[None])
    assert convex_intersection_area(np.zeros((0, 4, 2)), np.zeros((0, 4, 2))).shape == (0,)
