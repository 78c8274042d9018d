"""Visibility features of layout hypotheses on hand-made free space."""

from __future__ import annotations

import numpy as np
import pytest
from layout_boxes import boxes_facing_y

from cog_ros.core.camera import PinholeCamera
from cog_ros.core.gravity import LEVEL_FROM_OPTICAL
from cog_ros.core.layout.visibility import observed_free_voxels, visibility_features


def test_shares_of_free_space_beyond_each_wall() -> None:
    # 10 free voxels along x at y = 1 (x = -2.45 .. 2.05), 10 along y at x = 0 (y = 0.55 .. 5.05),
    # and 5 above the ceiling that never count.
    xs = np.column_stack([-2.45 + 0.5 * np.arange(10), np.full(10, 1.0), np.full(10, 1.5)])
    ys = np.column_stack([np.zeros(10), 0.55 + 0.5 * np.arange(10), np.full(10, 1.5)])
    above = np.column_stack([np.zeros(5), np.ones(5), np.full(5, 3.5)])
    free = np.concatenate([xs, ys, above])
    features = visibility_features(boxes_facing_y((-10, 10, 0, 10), (-1, 1, 0, 3)), free)
    assert features.shape == (2, 8) and features.dtype == np.float32
    assert features[0] == pytest.approx(np.zeros(8))  # a room around everything
    # Room x in [-1, 1], y in [0, 3]: beyond the left wall x < -1: -2.45, -1.95, -1.45 (3 of
    # 20); by > 0.3 m (x < -1.3): the same 3. Right x > 1: 1.05, 1.55, 2.05 (3); x > 1.3: 2.
    # Front y > 3: 3.05 .. 5.05 (5); y > 3.3: 4. Back y < 0: none.
    expected = np.array([3, 3, 3, 2, 5, 4, 0, 0]) / 20
    assert features[1] == pytest.approx(expected)


def test_observed_free_voxels_lie_in_front_of_the_surface() -> None:
    k = np.array([[50.0, 0, 19.5], [0, 50.0, 14.5], [0, 0, 1]])
    camera = PinholeCamera.from_intrinsics(k, 40, 30)
    depth = np.full((30, 40), 2.0)
    depth[:, :20] = np.nan  # the left half saw nothing: nothing is known free there
    free = observed_free_voxels(depth, camera, LEVEL_FROM_OPTICAL)
    assert len(free) > 0
    forward = free[:, 1]  # level camera: upright y is the optical depth
    assert forward.max() < 2.0 - 0.05 + 1e-9  # half a voxel in front of the surface
    assert np.all(free[:, 0] > -0.1)  # only voxels projecting into the right half
