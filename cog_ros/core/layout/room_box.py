"""Heuristic Manhattan room box from a gravity-aligned point cloud (the layout baseline).

This is the plane-fitting style baseline the thesis compares its learned Manhattan-voxel model
against (SUN RGB-D [118]; thesis Sec. 3.2.4): floor and ceiling are the 0.001 / 0.999 quantiles of
the points along gravity (thesis Sec. 3.5.1); the wall orientation is searched over evenly spaced
angles modulo 90 degrees; for each orientation the walls sit at robust quantiles of the points
along the two room axes, extended so that the camera is inside the room; the orientation whose
walls have the most points within ``wall_band_m`` (0.15 m, the Manhattan-voxel wall band) wins.
The learned model replaces the scoring, not this interface.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cog_ros.core.camera import PinholeCamera
from cog_ros.core.config import param
from cog_ros.core.errors import InputError, check_shape
from cog_ros.core.scene3d import RoomLayout


@dataclass(frozen=True, slots=True)
class RoomBoxParams:
    floor_quantile: float = param(0.001, 'floor height = this quantile of point heights', (0, 0.5))
    ceiling_quantile: float = param(0.999, 'ceiling height = this quantile', (0.5, 1.0))
    wall_quantile: float = param(
        0.01, 'walls at this / 1 - this quantile along each axis', (0, 0.5)
    )
    orientations: int = param(18, 'wall orientations tried in [0, 90) degrees', (1, 360))
    wall_band_m: float = param(
        0.15, 'points this close to a wall count as wall support', (0.01, 1)
    )
    min_points: int = param(500, 'fewer valid points than this give no layout', (3, 10_000_000))
    max_points: int = param(
        60_000, 'points are subsampled to at most this many', (100, 10_000_000)
    )

    def __post_init__(self) -> None:
        if not self.floor_quantile < self.ceiling_quantile:
            raise InputError(
                f'floor_quantile {self.floor_quantile} must be < ceiling_quantile '
                f'{self.ceiling_quantile}'
            )


@dataclass(frozen=True, slots=True, eq=False)
class RoomBoxResult:
    """``layout`` is None when the cloud cannot support a room box; ``reason`` says why."""

    layout: RoomLayout | None
    yaw_rad: float = 0.0
    wall_support: float = 0.0
    reason: str = ''

    def __bool__(self) -> bool:
        return self.layout is not None


def _axis_extent(values: np.ndarray, quantile: float) -> tuple[float, float]:
    low, high = np.quantile(values, [quantile, 1.0 - quantile])
    # The camera (origin) is inside the room: the back wall is bounded by the camera.
    return min(float(low), 0.0), max(float(high), 0.0)


def estimate_room_box(
    points_upright_m: np.ndarray,
    *,
    params: RoomBoxParams = RoomBoxParams(),
    rng: np.random.Generator | None = None,
) -> RoomBoxResult:
    """A Manhattan room box for (N, 3) upright-frame points (x right, y forward, z up, metres).

    Non-finite points are ignored. ``rng`` subsamples clouds larger than ``max_points``
    (default: a fixed seed, so results are reproducible).
    """
    check_shape('points_upright_m', points_upright_m, (None, 3))
    points = points_upright_m[np.all(np.isfinite(points_upright_m), axis=1)]
    if len(points) < params.min_points:
        return RoomBoxResult(None, reason=f'{len(points)} valid points < {params.min_points}')
    if len(points) > params.max_points:
        rng = np.random.default_rng(0) if rng is None else rng
        points = points[rng.choice(len(points), params.max_points, replace=False)]
    floor_z, ceiling_z = np.quantile(
        points[:, 2], [params.floor_quantile, params.ceiling_quantile]
    )
    if not ceiling_z - floor_z > 0.5:
        return RoomBoxResult(None, reason=f'floor-to-ceiling span {ceiling_z - floor_z:.2f} m')
    best: tuple[float, float, tuple[float, float], tuple[float, float]] | None = None
    for k in range(params.orientations):
        yaw = k * (math.pi / 2) / params.orientations
        c, s = math.cos(yaw), math.sin(yaw)
        u = points[:, 0] * c + points[:, 1] * s
        v = -points[:, 0] * s + points[:, 1] * c
        (u0, u1), (v0, v1) = (
            _axis_extent(u, params.wall_quantile),
            _axis_extent(v, params.wall_quantile),
        )
        near = (
            np.minimum(
                np.minimum(np.abs(u - u0), np.abs(u - u1)),
                np.minimum(np.abs(v - v0), np.abs(v - v1)),
            )
            <= params.wall_band_m
        )
        support = float(np.mean(near))
        if best is None or support > best[1]:
            best = (yaw, support, (u0, u1), (v0, v1))
    assert best is not None
    yaw, support, (u0, u1), (v0, v1) = best
    c, s = math.cos(yaw), math.sin(yaw)
    corners_uv = np.array([[u0, v0], [u1, v0], [u1, v1], [u0, v1]])
    corners_xy = corners_uv @ np.array([[c, s], [-s, c]])
    layout = RoomLayout(corners_xy, float(floor_z), float(ceiling_z))
    return RoomBoxResult(layout, yaw_rad=yaw, wall_support=support)


def estimate_room_box_from_depth(
    depth_m: np.ndarray,
    camera: PinholeCamera,
    r_world_camera: np.ndarray,
    *,
    params: RoomBoxParams = RoomBoxParams(),
    rng: np.random.Generator | None = None,
) -> RoomBoxResult:
    """:func:`estimate_room_box` for a (H, W) depth map (metres along z, NaN/0 invalid) seen by
    ``camera`` (0-based pixel centres) with orientation ``r_world_camera`` (optical -> z-up)."""
    check_shape('r_world_camera', np.asarray(r_world_camera), (3, 3))
    points = camera.backproject(depth_m).reshape(-1, 3)
    points = points[np.all(np.isfinite(points), axis=1)]
    return estimate_room_box(points @ np.asarray(r_world_camera).T, params=params, rng=rng)
