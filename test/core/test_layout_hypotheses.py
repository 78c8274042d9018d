"""Manhattan layout hypotheses (thesis Sec. 3.5.1): enumeration against brute force, and the
per-hypothesis free-space IoU against the metric itself."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cog_ros.core.camera import PinholeCamera
from cog_ros.core.datasets.sunrgbd import r_world_camera_from_r_tilt
from cog_ros.core.errors import InputError
from cog_ros.core.layout.hypotheses import (
    LayoutHypothesisParams,
    enumerate_layouts,
    hypothesis_free_space_ious,
)
from cog_ros.core.metrics.layout import free_space_iou, points_in_polygon, visible_voxels
from cog_ros.core.scene3d import RoomLayout

CAMERA = PinholeCamera.from_intrinsics(
    np.array([[519.0, 0, 280.0], [0, 519.0, 213.0], [0, 0, 1]]), 561, 427
)


def _room_points(rng: np.random.Generator, yaw_deg: float = 0.0) -> np.ndarray:
    """Points on the floor, the front wall (y = 2.47) and the left wall (x = -2.03) of a room
    seen from the origin (walls off the 0.1 / 0.25 m grids: no point sits on a box edge)."""
    n = 3000
    z = rng.uniform(-1.2, 1.4, n)
    floor = np.column_stack([rng.uniform(-2, 2, n), rng.uniform(-0.5, 2.47, n), np.full(n, -1.2)])
    front = np.column_stack([rng.uniform(-2, 2, n), np.full(n, 2.47), z])
    left = np.column_stack([np.full(n, -2.03), rng.uniform(-0.5, 2.47, n), z])
    points = np.concatenate([floor, front, left])
    c, s = math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))
    return points @ np.array([[c, s, 0], [-s, c, 0], [0, 0, 1]])


def test_every_hypothesis_holds_enough_points_and_none_is_missed() -> None:
    points = _room_points(np.random.default_rng(3))
    params = LayoutHypothesisParams(orientations=6, step_m=0.25)
    hyps = enumerate_layouts(points, params=params)
    assert len(hyps) > 0 and hyps.floor_z_m == pytest.approx(-1.2, abs=0.01)
    assert np.all(hyps.u0_m <= 0) and np.all(hyps.u1_m > 0) and np.all(hyps.v0_m <= 0)
    for walls in (hyps.u0_m, hyps.u1_m, hyps.v0_m, hyps.v1_m):
        assert np.allclose(walls / params.step_m, np.round(walls / params.step_m))
    # The recorded share is the brute-force share of points over each floor rectangle.
    for k in np.random.default_rng(0).choice(len(hyps), 25, replace=False):
        inside = points_in_polygon(points[:, :2], hyps.layout(int(k)).floor_polygon_xy_m)
        assert hyps.point_fraction[k] == pytest.approx(inside.mean(), abs=2 / len(points))
        assert hyps.point_fraction[k] >= 0.8
    # The axis-aligned room itself (orientation 90 deg: forward = +y) is among them.
    upright = (hyps.orientation == 3) & np.isclose(hyps.u0_m, -2.25) & np.isclose(hyps.v1_m, 2.5)
    assert np.any(upright & np.isclose(hyps.u1_m, 2.0))


def test_a_rotated_room_is_found_at_its_orientation() -> None:
    points = _room_points(np.random.default_rng(4), yaw_deg=20.0)
    hyps = enumerate_layouts(points)  # 18 orientations: 10 deg steps
    tight = np.argmax(hyps.point_fraction / _areas(hyps))  # the densest floor rectangle
    # Manhattan: the room's axes, turned by 20 degrees, modulo 90.
    assert math.degrees(hyps.yaw_rad[tight]) % 90 == pytest.approx(20.0)


def _areas(hyps) -> np.ndarray:
    return (hyps.u1_m - hyps.u0_m) * (hyps.v1_m - hyps.v0_m)


def test_per_hypothesis_free_space_iou_equals_the_metric() -> None:
    rng = np.random.default_rng(5)
    level = r_world_camera_from_r_tilt(np.eye(3))
    depth = np.full((427, 561), 2.5)  # the front wall
    points = CAMERA.backproject(depth).reshape(-1, 3) @ level.T
    points = np.concatenate([points, _room_points(rng)])
    hyps = enumerate_layouts(points, params=LayoutHypothesisParams(orientations=9))
    room = RoomLayout(np.array([[-2.0, -0.5], [2, -0.5], [2, 2.6], [-2, 2.6]]), -1.2, 1.4)
    voxels = visible_voxels(depth, CAMERA, level)
    ious = hypothesis_free_space_ious(hyps, voxels, room)
    for k in rng.choice(len(hyps), 30, replace=False):
        assert ious[k] == pytest.approx(free_space_iou(voxels, hyps.layout(int(k)), room))
    assert ious.max() > 90


def test_enumeration_rejects_degenerate_clouds() -> None:
    with pytest.raises(InputError, match='>= 3 finite points'):
        enumerate_layouts(np.full((5, 3), np.nan))
    with pytest.raises(InputError, match='no height'):
        enumerate_layouts(np.column_stack([np.arange(10.0), np.ones(10), np.zeros(10)]))


def test_points_that_reach_too_far_give_no_hypotheses_instead_of_unbounded_work() -> None:
    rng = np.random.default_rng(3)
    room = _room_points(rng)
    assert len(enumerate_layouts(room)) > 0
    # A corrupted depth image: points up to 65 m away would mean ~67 million candidate rooms.
    far = room * np.array([25.0, 25.0, 1.0])
    with pytest.raises(InputError, match=r'points reach \d+\.\d m .* more than max_boxes'):
        enumerate_layouts(far)
    # The bound is a parameter: a small one rejects the ordinary room too.
    with pytest.raises(InputError, match='max_boxes 1,000'):
        enumerate_layouts(room, params=LayoutHypothesisParams(max_boxes=1000))
