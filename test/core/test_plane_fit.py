"""The plane-fit room box (SUN RGB-D-style layout baseline) on hand-made rooms."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cog_ros.core.layout.manhattan_voxels import LayoutPoints
from cog_ros.core.layout.plane_fit import PlaneFitParams, fit_room_planes


def _plane(
    rng: np.random.Generator, n: int, origin: tuple, a: tuple, b: tuple, normal: tuple
) -> tuple[np.ndarray, np.ndarray]:
    """n points on the parallelogram origin + s a + t b, all with ``normal``."""
    s, t = rng.uniform(0, 1, (2, n))
    points = np.asarray(origin) + s[:, None] * np.asarray(a) + t[:, None] * np.asarray(b)
    return points, np.tile(np.asarray(normal, float), (n, 1))


def _room(yaw_deg: float, rng: np.random.Generator) -> LayoutPoints:
    """The part in view (v > 0.5) of the room u in [-2, 3], v in [-1, 4] (camera at the
    origin), floor 0, ceiling 2.6, rotated by ``yaw_deg``; a cabinet front at v = 2, noise."""
    parts = [
        _plane(rng, 4000, (-2, 0.5, 0), (5, 0, 0), (0, 3.5, 0), (0, 0, 1)),  # floor
        _plane(rng, 1500, (-2, 0.5, 2.6), (5, 0, 0), (0, 3.5, 0), (0, 0, -1)),  # ceiling
        _plane(rng, 2000, (-2, 0.5, 0), (0, 3.5, 0), (0, 0, 2.6), (1, 0, 0)),  # left wall
        _plane(rng, 2000, (3, 0.5, 0), (0, 3.5, 0), (0, 0, 2.6), (-1, 0, 0)),  # right wall
        _plane(rng, 2500, (-2, 4, 0), (5, 0, 0), (0, 0, 2.6), (0, -1, 0)),  # front wall
        _plane(rng, 1500, (0, 2, 0), (1.5, 0, 0), (0, 0, 1.8), (0, -1, 0)),  # cabinet front
    ]
    points = np.concatenate([p for p, _ in parts]) + rng.normal(0, 0.01, (13500, 3))
    normals = np.concatenate([n for _, n in parts])
    c, s = math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))
    rotation = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    return LayoutPoints(points @ rotation.T, normals @ rotation.T)


@pytest.mark.parametrize('yaw_deg', [0.0, 30.0, 73.0])
def test_planes_bound_the_room(yaw_deg: float) -> None:
    result = fit_room_planes(_room(yaw_deg, np.random.default_rng(4)))
    assert result.layout is not None
    assert result.layout.floor_z_m == pytest.approx(0.0, abs=0.03)
    assert result.layout.ceiling_z_m == pytest.approx(2.6, abs=0.03)
    assert math.degrees(result.yaw_rad) % 90 == pytest.approx(yaw_deg % 90, abs=1.0)
    # Back into the room frame: the corners are the walls (the cabinet is not a wall; the back
    # wall, unseen, is at the camera).
    c, s = math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))
    uv = result.layout.floor_polygon_xy_m @ np.array([[c, -s], [s, c]])
    assert uv.min(axis=0) == pytest.approx([-2.0, 0.0], abs=0.06)
    assert uv.max(axis=0) == pytest.approx([3.0, 4.0], abs=0.06)


def test_without_walls_or_points_the_reason_is_given() -> None:
    rng = np.random.default_rng(0)
    floor, normals = _plane(rng, 3000, (-2, 0, 0), (4, 0, 0), (0, 4, 0), (0, 0, 1))
    flat = fit_room_planes(LayoutPoints(floor, normals))
    assert flat.layout is None and 'floor-to-ceiling span' in flat.reason
    few = fit_room_planes(LayoutPoints(floor[:10], normals[:10]), params=PlaneFitParams())
    assert few.layout is None and '10 valid points < 500' in few.reason
