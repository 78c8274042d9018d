"""Camera and cuboid value types: round trips and input errors."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cog_ros.core.camera import PinholeCamera, StereoCamera
from cog_ros.core.errors import InputError
from cog_ros.core.scene3d import Cuboid, RoomLayout

K = np.array([[500.0, 0, 320], [0, 510.0, 240], [0, 0, 1]])


def test_project_backproject_round_trip() -> None:
    camera = PinholeCamera.from_intrinsics(K, 640, 480)
    depth = np.random.default_rng(4).uniform(0.5, 8.0, (480, 640))
    points = camera.backproject(depth)
    uv = camera.project(points)
    v, u = np.mgrid[0:480, 0:640]
    np.testing.assert_allclose(uv[..., 0], u, atol=1e-9)
    np.testing.assert_allclose(uv[..., 1], v, atol=1e-9)
    assert np.isnan(camera.backproject(np.zeros((480, 640)))).all()


def test_stereo_baseline_and_depth() -> None:
    stereo = StereoCamera.from_focal_baseline(720.0, 0.54, 600.0, 180.0, 1242, 375)
    assert stereo.baseline_m == pytest.approx(0.54)
    assert stereo.right.tx == pytest.approx(-720.0 * 0.54)
    depth = stereo.disparity_to_depth(np.array([38.88, 0.0, -1.0]))
    assert depth[0] == pytest.approx(10.0) and np.isnan(depth[1:]).all()
    with pytest.raises(InputError, match=r'p\[0,3\] must be -fx\*baseline'):
        StereoCamera(left=stereo.right, right=stereo.left)


def test_camera_input_errors() -> None:
    with pytest.raises(InputError, match='expected 9 values, got 4'):
        PinholeCamera.from_intrinsics(np.eye(2), 10, 10)
    with pytest.raises(InputError, match='positive'):
        PinholeCamera.from_intrinsics(K, 0, 10)


@pytest.mark.parametrize('yaw', [-2.5, 0.0, 0.3, math.pi / 2, 3.0])
def test_cuboid_polygon_round_trip(yaw: float) -> None:
    box = Cuboid('table', [1.0, 2.0, -0.4], [1.2, 0.6, 0.75], yaw)
    again = Cuboid.from_floor_polygon('table', box.corners_bev(), box.z_min_m, box.z_max_m)
    np.testing.assert_allclose(again.center_m, box.center_m, atol=1e-12)
    np.testing.assert_allclose(again.size_m, box.size_m, atol=1e-12)
    assert math.remainder(again.yaw_rad - yaw, 2 * math.pi) == pytest.approx(0.0, abs=1e-12)
    x, y = box.corners_bev().T
    assert 0.5 * (np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))) > 0  # CCW


def test_cuboid_contains_and_corners() -> None:
    box = Cuboid('bed', [0.0, 3.0, -0.7], [2.0, 1.6, 1.0], math.pi / 4)
    assert box.contains(box.corners() * 0.999 + box.center_m * 0.001).all()
    assert not box.contains(np.array([[0.0, 3.0, 0.0], [1.2, 3.0, -0.7]])).any()
    with pytest.raises(InputError, match='size_m must be positive'):
        Cuboid('bed', [0, 0, 0], [1, 0, 1], 0.0)
    with pytest.raises(InputError, match='ceiling_z_m > floor_z_m'):
        RoomLayout(np.zeros((3, 2)), 1.0, 0.0)
