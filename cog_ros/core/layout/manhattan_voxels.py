"""Manhattan-voxel features of room-layout hypotheses (thesis Sec. 3.2.1, Fig. 3.3).

For a hypothesis (a floor rectangle of one orientation, floor to ceiling) the space is cut into
6 equal height layers × 12 regions = 72 bins. The diagonals of the rectangle assign every point
to its nearest side (left, right, front, back); its signed distance ``d`` to that side's wall
then makes it *interior* (d < -``wall_band_m``, 0.15 m: R1-4), *near the wall* (|d| <=
0.15 m: R5-8) or *exterior* (d > 0.15 m: R9-12). Per bin: the share of the frame's points in it
(point density) and the shares split by the 25 surface-normal bins (the COG detector's normal
bins, :mod:`cog_ros.core.cog.binning`, taken in the hypothesis' orientation frame: forward axis
as heading): 72 × 26 = 1872 numbers. Points below the floor or above the ceiling fall in the
lowest / highest layer.

``cubical=True`` gives the ablation's plain voxel variant instead: the same 72 bins laid out as
a regular 4 × 3 grid over the floor rectangle (columns across, rows along the forward axis; the
points outside go to the nearest cell), ignoring the walls.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cog_ros.core.camera import PinholeCamera
from cog_ros.core.cog.normals import organized_normals
from cog_ros.core.config import param
from cog_ros.core.errors import InputError, check_shape
from cog_ros.core.layout.hypotheses import LayoutHypotheses, orientation_axes

LAYERS = 6
REGIONS = 12
NORMAL_BINS = 25
CHANNELS = 1 + NORMAL_BINS
FEATURE_DIM = LAYERS * REGIONS * CHANNELS
_UP = math.sin(math.radians(67.5))
_CHUNK_ELEMENTS = 2_000_000  # hypotheses x points per vectorised pass
_RING = math.sin(math.radians(22.5))


@dataclass(frozen=True, slots=True)
class ManhattanVoxelParams:
    wall_band_m: float = param(0.15, 'points this close to a wall are near-wall', (0.01, 1.0))
    cubical: bool = param(False, 'plain 4 x 3 floor grid instead of Manhattan regions (ablation)')
    max_points: int = param(10_000, 'points are subsampled to at most this many', (100, 10**7))
    normal_window_px: int = param(5, 'odd window side of the normals plane fit', (3, 31))


@dataclass(frozen=True, slots=True, eq=False)
class LayoutPoints:
    """A frame's upright points (N, 3) and unit normals (N, 3; 0 where unknown)."""

    points_m: np.ndarray
    normals: np.ndarray


def layout_points(
    depth_m: np.ndarray,
    camera: PinholeCamera,
    r_upright_optical: np.ndarray,
    *,
    params: ManhattanVoxelParams = ManhattanVoxelParams(),
    rng: np.random.Generator | None = None,
) -> LayoutPoints:
    """Upright points and normals of a depth map (NaN / <= 0 invalid), subsampled to
    ``max_points`` with ``rng`` (default: a fixed seed)."""
    rotation = np.asarray(r_upright_optical, np.float64)
    check_shape('r_upright_optical', rotation, (3, 3))
    depth = np.where(np.isfinite(depth_m) & (depth_m > 0), depth_m, np.nan)
    optical = camera.backproject(depth)
    normals = organized_normals(optical, window_px=params.normal_window_px).reshape(-1, 3)
    valid = np.flatnonzero(np.isfinite(depth).reshape(-1))
    if len(valid) > params.max_points:
        rng = np.random.default_rng(0) if rng is None else rng
        valid = np.sort(rng.choice(valid, params.max_points, replace=False))
    points = optical.reshape(-1, 3)[valid] @ rotation.T
    normals = np.nan_to_num(normals[valid] @ rotation.T, nan=0.0)
    return LayoutPoints(points, normals)


def normal_bins(normals: np.ndarray, forward: np.ndarray, side: np.ndarray) -> np.ndarray:
    """(N,) normal bin 0..24 in the frame (forward, side, up): 0 up, 1-8 upper ring, 9-16
    horizontal ring, 17-24 lower ring, sector by azimuth from forward towards side."""
    z = normals[:, 2]
    azimuth = np.arctan2(normals[:, :2] @ side, normals[:, :2] @ forward)
    sector = np.round(azimuth / (math.pi / 4)).astype(np.int64) % 8
    ring = np.where(z >= _RING, 0, np.where(z > -_RING, 1, 2))
    return np.where(z > _UP, 0, 1 + 8 * ring + sector)


def _bins(
    u: np.ndarray, v: np.ndarray, layer: np.ndarray, hyps: LayoutHypotheses, rows: np.ndarray,
    params: ManhattanVoxelParams,
) -> np.ndarray:  # fmt: skip
    """(len(rows), N) bin index 0..71 of every point under each hypothesis."""
    u0, u1 = hyps.u0_m[rows, None], hyps.u1_m[rows, None]
    v0, v1 = hyps.v0_m[rows, None], hyps.v1_m[rows, None]
    half_u, half_v = (u1 - u0) / 2, (v1 - v0) / 2
    du, dv = u[None] - (u0 + u1) / 2, v[None] - (v0 + v1) / 2
    if params.cubical:
        col = np.clip(np.floor((du + half_u) / (2 * half_u) * 4), 0, 3)
        row = np.clip(np.floor((dv + half_v) / (2 * half_v) * 3), 0, 2)
        region = (row * 4 + col).astype(np.int64)
    else:
        lateral = np.abs(du) * half_v >= np.abs(dv) * half_u
        side = np.where(lateral, np.where(du < 0, 0, 1), np.where(dv > 0, 2, 3))
        d = np.where(lateral, np.abs(du) - half_u, np.abs(dv) - half_v)
        kind = np.where(d < -params.wall_band_m, 0, np.where(d <= params.wall_band_m, 1, 2))
        region = kind * 4 + side
    return layer[None] * REGIONS + region


def manhattan_voxel_features(
    points: LayoutPoints,
    hyps: LayoutHypotheses,
    *,
    params: ManhattanVoxelParams = ManhattanVoxelParams(),
    rows: np.ndarray | None = None,
) -> np.ndarray:
    """(K, 1872) float32 features of the hypotheses ``rows`` (default all; module docstring)."""
    rows = np.arange(len(hyps)) if rows is None else np.asarray(rows, np.int64)
    n = len(points.points_m)
    if n == 0:
        raise InputError('points: expected at least one point, got none')
    z = points.points_m[:, 2]
    height = hyps.ceiling_z_m - hyps.floor_z_m
    layer = np.clip(np.floor((z - hyps.floor_z_m) / height * LAYERS), 0, LAYERS - 1)
    layer = layer.astype(np.int64)
    out = np.zeros((len(rows), LAYERS * REGIONS, CHANNELS), np.float32)
    known = np.any(points.normals != 0, axis=1)
    chunk = max(1, _CHUNK_ELEMENTS // n)  # hypotheses per pass: bounded temporaries
    for k in np.unique(hyps.orientation[rows]):
        side, forward = orientation_axes(float(hyps.yaw_rad[rows[hyps.orientation[rows] == k][0]]))
        u, v = points.points_m[:, :2] @ side, points.points_m[:, :2] @ forward
        nbin = normal_bins(points.normals, forward, side)[known]
        all_mine = np.flatnonzero(hyps.orientation[rows] == k)
        for start in range(0, len(all_mine), chunk):
            mine = all_mine[start : start + chunk]
            bins = _bins(u, v, layer, hyps, rows[mine], params)
            flat = np.arange(len(mine))[:, None] * (LAYERS * REGIONS) + bins
            size = len(mine) * LAYERS * REGIONS
            density = np.bincount(flat.ravel(), minlength=size).reshape(len(mine), -1)
            out[mine, :, 0] = density / n
            split = flat[:, known] * NORMAL_BINS + nbin[None]
            counts = np.bincount(split.ravel(), minlength=size * NORMAL_BINS)
            out[mine, :, 1:] = counts.reshape(len(mine), -1, NORMAL_BINS) / n
    return out.reshape(len(rows), FEATURE_DIM)
