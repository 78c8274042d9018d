"""Manhattan-voxel features of room-layout hypotheses (thesis Sec. 3.2.1, Fig. 3.3).

For a hypothesis (a floor rectangle of one orientation, floor to ceiling) the space is cut into
6 equal height layers × 12 regions = 72 bins. Every point belongs to one side of the rectangle
(left, right, front, back): the side whose wall it is nearest to inside the room, or farthest
beyond outside it — the largest signed distance ``d`` to the four walls (positive outside), so
the corners are split by their 45° diagonals; ties go to left, right, front, back in that order.
``d`` then makes it *interior* (d < -``wall_band_m``, 0.15 m: R1-4), *near the wall* (|d| <=
0.15 m: R5-8) or *exterior* (d > 0.15 m: R9-12). Distances are measured from the centre of the
point's cell on a lattice of half the hypothesis step (5 cm) in the orientation's frame, whose
lines the walls lie on: so every region is a union of lattice cells and a hypothesis' score is
a few look-ups in cumulative tables (:mod:`cog_ros.core.layout.manhattan_scores`).
Per bin: the share of the frame's points in it (point density) and the shares split by the 25
surface-normal bins (the COG detector's normal bins, :mod:`cog_ros.core.cog.binning`, taken in
the hypothesis' orientation frame: forward axis as heading): 72 × 26 = 1872 numbers. Points
below the floor or above the ceiling fall in the lowest / highest layer.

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
    visibility: bool = param(
        True,
        'add the 8 visibility features (not in the thesis: cog_ros/core/layout/visibility.py)',
    )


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
    valid = np.flatnonzero(np.isfinite(depth).reshape(-1))
    if len(valid) > params.max_points:
        rng = np.random.default_rng(0) if rng is None else rng
        valid = np.sort(rng.choice(valid, params.max_points, replace=False))
    normals = organized_normals(optical, window_px=params.normal_window_px, pixels=valid)
    points = optical.reshape(-1, 3)[valid] @ rotation.T
    normals = np.nan_to_num(normals @ rotation.T, nan=0.0)
    return LayoutPoints(points, normals)


def normal_bins(normals: np.ndarray, forward: np.ndarray, side: np.ndarray) -> np.ndarray:
    """(N,) normal bin 0..24 in the frame (forward, side, up): 0 up, 1-8 upper ring, 9-16
    horizontal ring, 17-24 lower ring, sector by azimuth from forward towards side."""
    z = normals[:, 2]
    azimuth = np.arctan2(normals[:, :2] @ side, normals[:, :2] @ forward)
    sector = np.round(azimuth / (math.pi / 4)).astype(np.int64) % 8
    ring = np.where(z >= _RING, 0, np.where(z > -_RING, 1, 2))
    return np.where(z > _UP, 0, 1 + 8 * ring + sector)


def lattice_cells(coordinate_m: np.ndarray, step_m: float) -> np.ndarray:
    """Index of each coordinate's cell on the half-step lattice (cell i spans [i, i+1)·step/2)."""
    return np.floor(coordinate_m / (step_m / 2)).astype(np.int64)


def wall_band_half_cells(params: ManhattanVoxelParams, step_m: float) -> float:
    """The near-wall band in half-cells (distances from cell centres are odd half-cells)."""
    return 2 * params.wall_band_m / (step_m / 2)


def _bins(
    u: np.ndarray, v: np.ndarray, layer: np.ndarray, hyps: LayoutHypotheses, rows: np.ndarray,
    params: ManhattanVoxelParams,
) -> np.ndarray:  # fmt: skip
    """(len(rows), N) bin index 0..71 of every point under each hypothesis."""
    if params.cubical:
        u0, u1 = hyps.u0_m[rows, None], hyps.u1_m[rows, None]
        v0, v1 = hyps.v0_m[rows, None], hyps.v1_m[rows, None]
        col = np.clip(np.floor((u[None] - u0) / (u1 - u0) * 4), 0, 3)
        row = np.clip(np.floor((v[None] - v0) / (v1 - v0) * 3), 0, 2)
        return layer[None] * REGIONS + (row * 4 + col).astype(np.int64)
    half = hyps.step_m / 2
    i, j = lattice_cells(u, hyps.step_m)[None], lattice_cells(v, hyps.step_m)[None]

    def wall(values: np.ndarray) -> np.ndarray:
        return np.round(values[rows, None] / half).astype(np.int64)

    # Signed distances to the walls in half-cells from the cell centres (odd integers).
    d = np.stack([
        2 * (wall(hyps.u0_m) - i) - 1,  # left
        2 * (i - wall(hyps.u1_m)) + 1,  # right
        2 * (j - wall(hyps.v1_m)) + 1,  # front
        2 * (wall(hyps.v0_m) - j) - 1,  # back
    ])  # fmt: skip
    side = np.argmax(d, axis=0)  # the first of equal distances
    nearest = np.take_along_axis(d, side[None], axis=0)[0]
    band = wall_band_half_cells(params, hyps.step_m)
    kind = np.where(nearest < -band, 0, np.where(nearest <= band, 1, 2))
    return layer[None] * REGIONS + kind * 4 + side


def point_layers(points: LayoutPoints, hyps: LayoutHypotheses) -> np.ndarray:
    """(N,) height layer 0..5 of every point between the hypotheses' floor and ceiling."""
    height = hyps.ceiling_z_m - hyps.floor_z_m
    layer = np.floor((points.points_m[:, 2] - hyps.floor_z_m) / height * LAYERS)
    return np.clip(layer, 0, LAYERS - 1).astype(np.int64)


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
    layer = point_layers(points, hyps)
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
