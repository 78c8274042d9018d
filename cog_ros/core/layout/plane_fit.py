"""Plane-fit Manhattan room box (the SUN RGB-D-style layout baseline of thesis Sec. 3.2.4).

Our reading of "fit the floor, the ceiling and the dominant walls, and take the Manhattan box
they bound", on upright points with normals (:func:`cog_ros.core.layout.manhattan_voxels.
layout_points`):

* **Floor / ceiling**: among the points whose normal is within ``normal_tolerance_deg`` (20°)
  of up (down), the lowest (highest) ``bin_m`` (5 cm) height slab holding at least
  ``min_plane_share`` (3 %) of them, refined to the median height of the points within one slab
  of it. No such plane: the 0.001 / 0.999 height quantile of all points.
* **Orientation**: the azimuths of the vertical surfaces' normals (within 20° of horizontal),
  modulo 90°, histogrammed in 1° steps (circularly smoothed over ±2°); the peak, refined to
  the circular mean of the azimuths within 5° of it, wins.
* **Walls**: for each of the four room directions, the points of surfaces facing along that
  axis (normal within 20° of it, either sign) are histogrammed by their offset along it; the
  wall is the *outermost* slab holding at least ``min_plane_share`` of them with at most
  ``max_beyond_share`` (2 %) of all points beyond it (furniture fronts are inside the room). No
  such plane: the 0.99 quantile of all points in that direction. The camera is inside the box.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cog_ros.core.camera import PinholeCamera
from cog_ros.core.config import param
from cog_ros.core.layout.manhattan_voxels import LayoutPoints, ManhattanVoxelParams, layout_points
from cog_ros.core.layout.room_box import RoomBoxResult
from cog_ros.core.scene3d import RoomLayout


@dataclass(frozen=True, slots=True)
class PlaneFitParams:
    normal_tolerance_deg: float = param(
        20.0, 'a surface faces a direction when its normal is this close to it', (1, 45)
    )
    bin_m: float = param(0.05, 'slab thickness of the plane histograms', (0.005, 1.0))
    min_plane_share: float = param(
        0.03, 'a plane holds at least this share of the surfaces facing its way', (1e-4, 1)
    )
    max_beyond_share: float = param(
        0.02, 'a wall has at most this share of all points beyond it', (0, 0.5)
    )
    fallback_quantile: float = param(0.99, 'wall where no plane is found', (0.5, 1.0))
    min_points: int = param(500, 'fewer valid points than this give no layout', (3, 10**7))
    max_points: int = param(20_000, 'points are subsampled to at most this many', (100, 10**7))


def _lowest_plane(heights: np.ndarray, need: float, bin_m: float) -> float | None:
    """Median height of the lowest slab holding >= ``need`` of ``heights``, or None."""
    if len(heights) == 0:
        return None
    index = np.floor(heights / bin_m).astype(np.int64)
    slabs, counts = np.unique(index, return_counts=True)
    dense = slabs[counts >= max(need * len(heights), 1)]
    if not len(dense):
        return None
    centre = (dense[0] + 0.5) * bin_m
    return float(np.median(heights[np.abs(heights - centre) <= bin_m]))


def _orientation(azimuth_rad: np.ndarray) -> float:
    """Dominant Manhattan angle in [0°, 90°) of horizontal normals' azimuths (radians): the
    peak of the smoothed 1° histogram, refined to the circular mean (period 90°) of the
    azimuths within 5° of it."""
    degrees = np.degrees(azimuth_rad) % 90.0
    histogram = np.bincount(np.floor(degrees).astype(np.int64) % 90, minlength=90)
    smooth = sum(np.roll(histogram.astype(np.float64), s) for s in range(-2, 3))
    peak = float(np.argmax(smooth)) + 0.5
    offset = (degrees - peak + 45.0) % 90.0 - 45.0
    near = np.radians(4 * offset[np.abs(offset) <= 5.0])
    refined = peak + math.degrees(math.atan2(np.sin(near).sum(), np.cos(near).sum())) / 4
    return math.radians(refined % 90.0)


def _outer_wall(offsets: np.ndarray, facing: np.ndarray, *, params: PlaneFitParams) -> float:
    """Position of the outermost wall in the +offset direction (see the module docstring)."""
    fallback = max(0.0, float(np.quantile(offsets, params.fallback_quantile)))
    candidates = offsets[facing]
    if len(candidates) == 0:
        return fallback
    index = np.floor(candidates / params.bin_m).astype(np.int64)
    slabs, counts = np.unique(index, return_counts=True)
    sorted_all = np.sort(offsets)
    for slab in slabs[counts >= max(params.min_plane_share * len(candidates), 1)][::-1]:
        top = (slab + 1) * params.bin_m
        beyond = len(offsets) - np.searchsorted(sorted_all, top + params.bin_m)
        if top > 0 and beyond <= params.max_beyond_share * len(offsets):
            near = np.abs(candidates - (top - params.bin_m / 2)) <= 1.5 * params.bin_m
            return max(0.0, float(np.median(candidates[near])))
    return fallback


def fit_room_planes(
    points: LayoutPoints, *, params: PlaneFitParams = PlaneFitParams()
) -> RoomBoxResult:
    """The plane-fit room box of upright points with normals (module docstring)."""
    xyz, normals = points.points_m, points.normals
    keep = np.all(np.isfinite(xyz), axis=1)
    xyz, normals = xyz[keep], normals[keep]
    if len(xyz) < params.min_points:
        return RoomBoxResult(None, reason=f'{len(xyz)} valid points < {params.min_points}')
    cos_tol = math.cos(math.radians(params.normal_tolerance_deg))
    sin_tol = math.sin(math.radians(params.normal_tolerance_deg))
    z = xyz[:, 2]
    floor = _lowest_plane(z[normals[:, 2] > cos_tol], params.min_plane_share, params.bin_m)
    ceiling = _lowest_plane(-z[normals[:, 2] < -cos_tol], params.min_plane_share, params.bin_m)
    floor_z = float(np.quantile(z, 0.001)) if floor is None else floor
    ceiling_z = float(np.quantile(z, 0.999)) if ceiling is None else -ceiling
    if not ceiling_z - floor_z > 0.5:
        return RoomBoxResult(None, reason=f'floor-to-ceiling span {ceiling_z - floor_z:.2f} m')
    vertical = (np.abs(normals[:, 2]) < sin_tol) & np.any(normals != 0, axis=1)
    if not vertical.any():
        return RoomBoxResult(None, reason='no vertical surface to orient the walls by')
    yaw = _orientation(np.arctan2(normals[vertical, 1], normals[vertical, 0]))
    extents = []
    for angle in (yaw, yaw + math.pi / 2):
        axis = np.array([math.cos(angle), math.sin(angle)])
        offset = xyz[:, :2] @ axis
        facing = vertical & (np.abs(normals[:, :2] @ axis) > cos_tol)
        high = _outer_wall(offset, facing, params=params)
        low = -_outer_wall(-offset, facing, params=params)
        extents.append((low, high))
    (u0, u1), (v0, v1) = extents
    c, s = math.cos(yaw), math.sin(yaw)
    corners = np.array([[u0, v0], [u1, v0], [u1, v1], [u0, v1]]) @ np.array([[c, s], [-s, c]])
    share = float(np.mean(vertical))
    return RoomBoxResult(RoomLayout(corners, floor_z, ceiling_z), yaw_rad=yaw, wall_support=share)


def fit_room_planes_from_depth(
    depth_m: np.ndarray,
    camera: PinholeCamera,
    r_upright_optical: np.ndarray,
    *,
    params: PlaneFitParams = PlaneFitParams(),
    rng: np.random.Generator | None = None,
) -> RoomBoxResult:
    """:func:`fit_room_planes` of a depth map (metres, NaN / <= 0 invalid)."""
    voxel_params = ManhattanVoxelParams(max_points=params.max_points)
    points = layout_points(depth_m, camera, r_upright_optical, params=voxel_params, rng=rng)
    return fit_room_planes(points, params=params)
