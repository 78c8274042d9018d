"""The compiled quadrilateral clipping and greedy NMS against the numpy references."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cog_ros.core.geometry.polygon import convex_intersection_area, ensure_ccw
from cog_ros.core.geometry.rectangle_overlap import (
    greedy_nms_kernel,
    quad_intersection_area,
    quad_pair_areas,
)


def _rectangle(center, half, yaw) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    local = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * np.asarray(half)
    return np.asarray(center, np.float64) + local @ np.array([[c, s], [-s, c]])


def test_random_convex_quads_match_the_numpy_clipper() -> None:
    rng = np.random.default_rng(11)
    angles = np.sort(rng.uniform(0, 2 * np.pi, (2, 400, 4)), axis=2)
    quads = np.stack([np.cos(angles), np.sin(angles)], axis=-1)
    quads = quads @ rng.normal(0, 1.0, (2, 400, 2, 2)) + rng.uniform(-0.5, 0.5, (2, 400, 1, 2))
    a, b = ensure_ccw(quads[0]), ensure_ccw(quads[1])
    index = np.arange(400, dtype=np.int64)
    compiled = quad_pair_areas(a, index, b, index)
    np.testing.assert_allclose(compiled, convex_intersection_area(a, b), atol=1e-12)
    assert np.count_nonzero(compiled > 0) > 100  # the case clips, not only rejects
    np.testing.assert_allclose(quad_pair_areas(b, index, a, index), compiled, atol=1e-12)


def test_degenerate_pairs() -> None:
    square = _rectangle([0, 0], [0.5, 0.5], 0.0)
    assert quad_intersection_area(square, square) == pytest.approx(1.0, rel=1e-12)
    right = np.array([1.0, 0.0])
    assert quad_intersection_area(square, square + right) == 0.0
    # Adjacent windows of a rotated lattice touch along an edge: exactly no overlap (callers
    # test overlap > 0), where plain clipping leaves a rounding sliver.
    for yaw in np.linspace(0.1, 3.0, 30):
        heading = np.array([math.cos(yaw), math.sin(yaw)])
        a = _rectangle([0.3, -1.2], [0.35, 0.2], yaw)
        for step in (0.7, 1.4):
            assert quad_intersection_area(a, a + step * heading) == 0.0
        assert quad_intersection_area(a, a + 0.35 * heading) == pytest.approx(0.5 * 0.7 * 0.4)
    assert quad_intersection_area(square, square + 3 * right) == 0.0
    turned = _rectangle([0, 0], [0.5, 0.5], math.pi / 2)  # same square, vertices shifted
    assert quad_intersection_area(square, turned) == pytest.approx(1.0, rel=1e-12)
    inner = _rectangle([0.1, 0], [0.1, 0.2], 0.3)
    assert quad_intersection_area(square, inner) == pytest.approx(0.08, rel=1e-12)
    diamond = _rectangle([0, 0], [0.5, 0.5], math.pi / 4)  # an octagon in common
    expected = convex_intersection_area(square[None], diamond[None])[0]
    assert quad_intersection_area(square, diamond) == pytest.approx(expected, rel=1e-12)
    assert expected == pytest.approx(2 * (math.sqrt(2) - 1), rel=1e-12)


def test_greedy_kernel_keeps_the_best_of_each_cluster() -> None:
    corners = np.stack(
        [
            _rectangle([0, 0], [0.5, 0.5], 0.0),
            _rectangle([0.05, 0], [0.5, 0.5], 0.1),  # IoU ~0.85 with the first: suppressed
            _rectangle([3, 0], [0.5, 0.5], 0.0),
            _rectangle([0, 0], [0.5, 0.5], 0.0),  # above the first in 3D: kept
        ]
    )
    z_min = np.array([0.0, 0.0, 0.0, 2.0])
    z_max = z_min + 1.0
    centers = corners.mean(axis=1)
    radius = np.hypot(0.5, 0.5) * np.ones(4)
    volume = np.ones(4)
    args = (corners, z_min, z_max, volume, centers, radius)
    assert greedy_nms_kernel(*args, 0.25, 10).tolist() == [0, 2, 3]
    assert greedy_nms_kernel(*args, 0.25, 2).tolist() == [0, 2]
    assert greedy_nms_kernel(*args, 0.9, 10).tolist() == [0, 1, 2, 3]
    assert greedy_nms_kernel(*args, 0.25, 0).tolist() == []
