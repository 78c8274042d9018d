"""The heuristic room box recovers synthetic Manhattan rooms and fails cleanly on bad clouds."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cog_ros.core.camera import PinholeCamera
from cog_ros.core.errors import InputError
from cog_ros.core.gravity import r_world_camera_from_angles
from cog_ros.core.layout.room_box import (
    RoomBoxParams,
    estimate_room_box,
    estimate_room_box_from_depth,
)


def _room_points(rng: np.random.Generator, yaw: float, n: int = 20_000) -> np.ndarray:
    """Points on the walls, floor and ceiling of a 4 x 5 x 2.6 m room containing the origin."""
    u0, u1, v0, v1, z0, z1 = -1.5, 2.5, -0.5, 4.5, -1.3, 1.3
    faces = rng.integers(0, 6, n)
    u = rng.uniform(u0, u1, n)
    v = rng.uniform(v0, v1, n)
    z = rng.uniform(z0, z1, n)
    u[faces == 0], u[faces == 1] = u0, u1
    v[faces == 2], v[faces == 3] = v0, v1
    z[faces == 4], z[faces == 5] = z0, z1
    uv = np.column_stack([u, v]) + rng.normal(0, 0.01, (n, 2))
    c, s = math.cos(yaw), math.sin(yaw)
    xy = uv @ np.array([[c, s], [-s, c]])
    return np.column_stack([xy, z])


@pytest.mark.parametrize('yaw_deg', [0.0, 20.0, 35.0, 70.0])
def test_recovers_known_room(yaw_deg: float) -> None:
    rng = np.random.default_rng(31)
    result = estimate_room_box(_room_points(rng, math.radians(yaw_deg)), rng=rng)
    assert result, result.reason
    assert result.layout.floor_z_m == pytest.approx(-1.3, abs=0.05)
    assert result.layout.ceiling_z_m == pytest.approx(1.3, abs=0.05)
    error = (math.degrees(result.yaw_rad) - yaw_deg + 45) % 90 - 45
    assert abs(error) <= 2.6  # half of the 5-degree search step
    x, y = result.layout.floor_polygon_xy_m.T
    area = 0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))
    assert area == pytest.approx(4 * 5, rel=0.1)


def test_degenerate_clouds_are_a_result_not_an_exception() -> None:
    assert not estimate_room_box(np.zeros((10, 3)))
    flat = np.column_stack([np.random.default_rng(1).uniform(-2, 2, (1000, 2)), np.zeros(1000)])
    result = estimate_room_box(flat)
    assert not result and 'span' in result.reason
    with pytest.raises(InputError, match=r"expected shape \('\*', 3\)"):
        estimate_room_box(np.zeros((10, 2)))
    with pytest.raises(InputError, match='floor_quantile'):
        RoomBoxParams(floor_quantile=0.5, ceiling_quantile=0.5)


def test_depth_entry_point_applies_gravity() -> None:
    """A camera pitched down 10 degrees between a floor and a ceiling: both come out level."""
    camera = PinholeCamera.from_intrinsics(
        np.array([[200.0, 0, 80], [0, 200.0, 60], [0, 0, 1]]), 160, 120
    )
    r_world_camera = r_world_camera_from_angles(10.0, 0.0)
    rays = camera.backproject(np.ones((120, 160))).reshape(-1, 3)
    world_rays = rays @ r_world_camera.T
    down = world_rays[:, 2] < -1e-3
    t = -1.4 / world_rays[down, 2]  # floor 1.4 m below the camera
    depth = np.full(120 * 160, np.nan)
    depth[down] = t  # depth along the optical axis: rays have z = 1
    up = world_rays[:, 2] > 1e-3
    depth[up] = 1.2 / world_rays[up, 2]  # ceiling 1.2 m above
    result = estimate_room_box_from_depth(depth.reshape(120, 160), camera, r_world_camera)
    assert result, result.reason
    assert result.layout.floor_z_m == pytest.approx(-1.4, abs=0.01)
    assert result.layout.ceiling_z_m == pytest.approx(1.2, abs=0.01)
    # Without gravity compensation the floor would not be level: its height would spread.
    tilted = estimate_room_box_from_depth(
        depth.reshape(120, 160), camera, r_world_camera_from_angles(0.0, 0.0)
    )
    assert abs(tilted.layout.floor_z_m + 1.4) > 0.1
