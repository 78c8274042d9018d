"""Scores ``w · φ`` of every Manhattan-voxel hypothesis of a frame, without forming ``φ``.

The score is linear in the points: each point adds ``w[layer, region, density] + w[layer,
region, its normal bin]`` (over N) for the region it falls in. So per orientation every point's
12 possible contributions are summed into the cells of the 5 cm lattice
(:func:`cog_ros.core.layout.manhattan_voxels.lattice_cells`), one grid per region. A region of
a hypothesis is a band of lattice columns (rows for the front and back sides) between two 45°
lines through the room's corners; its sum is one difference of column prefix sums accumulated
along such a line — two look-ups per line in a table built once per orientation. Scoring K
hypotheses then costs O(K) look-ups plus O(N + cells) set-up per orientation, instead of
O(K · N) for the features; the result equals ``manhattan_voxel_features(...) @ w`` up to
rounding (a test checks it).

Index conventions, in lattice cells relative to the grid origin, walls U0 <= U1 (side axis),
V0 <= V1 (forward axis): for each side the cells it owns (largest signed distance, ties to
left, right, front, back) form a wedge — e.g. left: columns ``x <= (U0 + U1) / 2 - 1`` with
rows ``V0 - U0 + x <= y <= U0 + V1 - 1 - x`` — and its kind (interior / near / exterior) is a
range of columns by the distance to that side's wall.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cog_ros.core.errors import InputError
from cog_ros.core.layout.hypotheses import LayoutHypotheses, orientation_axes
from cog_ros.core.layout.manhattan_voxels import (
    CHANNELS,
    FEATURE_DIM,
    LAYERS,
    REGIONS,
    LayoutPoints,
    ManhattanVoxelParams,
    lattice_cells,
    manhattan_voxel_features,
    normal_bins,
    point_layers,
    wall_band_half_cells,
)

_FAR = 1 << 30  # a column index beyond any grid
_FEATURE_ROWS = 512  # hypotheses per feature block on the cubical (reference) path


def manhattan_voxel_scores(
    points: LayoutPoints,
    hyps: LayoutHypotheses,
    w: np.ndarray,
    *,
    params: ManhattanVoxelParams = ManhattanVoxelParams(),
) -> np.ndarray:
    """(K,) ``manhattan_voxel_features(points, hyps, params=params) @ w`` (module docstring).

    The cubical ablation has no such structure: its scores come from the features, in blocks.
    """
    w = np.asarray(w, np.float64)
    if w.shape != (FEATURE_DIM,):
        raise InputError(f'w: expected {FEATURE_DIM} weights, got shape {w.shape}')
    n = len(points.points_m)
    if n == 0:
        raise InputError('points: expected at least one point, got none')
    if params.cubical:
        blocks = [
            manhattan_voxel_features(
                points, hyps, params=params, rows=np.arange(s, min(s + _FEATURE_ROWS, len(hyps)))
            ).astype(np.float64)
            @ w
            for s in range(0, len(hyps), _FEATURE_ROWS)
        ]
        return np.concatenate(blocks) if blocks else np.zeros(0)
    # A point's contributions to the 12 regions depend on its layer and normal bin only:
    # key layer * 26 + (1 + normal bin), or + 0 where the normal is unknown (density only).
    weights = w.reshape(LAYERS, REGIONS, CHANNELS).transpose(0, 2, 1)  # (layer, channel, region)
    by_key = (weights[:, :1] + np.concatenate(
        [np.zeros((LAYERS, 1, REGIONS)), weights[:, 1:]], axis=1
    )).reshape(LAYERS * CHANNELS, REGIONS)  # fmt: skip
    layer = point_layers(points, hyps)
    known = np.any(points.normals != 0, axis=1)
    band = wall_band_half_cells(params, hyps.step_m)
    half = hyps.step_m / 2
    out = np.zeros(len(hyps))
    for k in np.unique(hyps.orientation):
        rows = np.flatnonzero(hyps.orientation == k)
        side, forward = orientation_axes(float(hyps.yaw_rad[rows[0]]))
        u, v = points.points_m[:, :2] @ side, points.points_m[:, :2] @ forward
        normal = 1 + normal_bins(points.normals, forward, side)
        contribution = by_key[layer * CHANNELS + np.where(known, normal, 0)]
        i, j = lattice_cells(u, hyps.step_m), lattice_cells(v, hyps.step_m)
        oi, oj = int(i.min()), int(j.min())
        grid = _region_grids(i - oi, j - oj, contribution)

        u0, u1, v0, v1 = (
            np.round(values[rows] / half).astype(np.int64) - origin
            for values, origin in (
                (hyps.u0_m, oi),
                (hyps.u1_m, oi),
                (hyps.v0_m, oj),
                (hyps.v1_m, oj),
            )
        )
        walls = _Walls(u0, u1, v0, v1)
        out[rows] = _region_sums(grid, walls, band) / n
    return out


@dataclass(frozen=True, slots=True)
class _Walls:
    u0: np.ndarray  # (K,) lattice lines, relative to the grid origin
    u1: np.ndarray
    v0: np.ndarray
    v1: np.ndarray


def _region_grids(i: np.ndarray, j: np.ndarray, contribution: np.ndarray) -> np.ndarray:
    """(12, nx, ny) per-cell sums of the points' contribution to each region."""
    nx, ny = int(i.max()) + 1, int(j.max()) + 1
    slot = (i * ny + j)[:, None] + (np.arange(REGIONS) * (nx * ny))[None]
    return np.bincount(slot.ravel(), contribution.ravel(), REGIONS * nx * ny).reshape(
        REGIONS, nx, ny
    )


def _line_tables(prefix: np.ndarray, sigma: int, intercept: np.ndarray) -> np.ndarray:
    """(C, nx + 1, A) cumulative sums along lines: ``table[c, x, a - min(intercept)]`` =
    ``sum_{x' < x} prefix[c, x', clip(a + sigma x')]`` for every intercept a in range.

    ``prefix`` is (C, nx, ny + 1) with ``prefix[c, x, m]`` = the sum of the first m cells of
    column x."""
    channels, nx, ny1 = prefix.shape
    a_min, a_max = int(intercept.min()), int(intercept.max())
    along = np.arange(a_min, a_max + 1)[None, :] + sigma * np.arange(nx)[:, None]
    np.clip(along, 0, ny1 - 1, out=along)
    table = np.zeros((channels, nx + 1, a_max - a_min + 1))
    np.cumsum(np.take_along_axis(prefix, along[None], axis=2), axis=1, out=table[:, 1:])
    return table


def _side_sums(
    grids: np.ndarray, *, across_lo: np.ndarray, across_hi: np.ndarray,
    bottom: tuple[np.ndarray, int], top: tuple[np.ndarray, int], distance: tuple[int, np.ndarray],
    band: float,
) -> np.ndarray:  # fmt: skip
    """(K,) sum over the three regions (interior, near, exterior) of one side.

    ``grids``: (3, nx, ny) the side's region grids with columns across its wall; the side owns
    columns ``across_lo..across_hi`` and in column x the rows from ``bottom`` to ``top``
    (``(intercept, slope)``: row = intercept + slope · x); ``distance = (s, c)``: the signed
    distance of column x's cell centres to the wall is ``s (2x + 1) + c`` half-cells."""
    _, nx, ny = grids.shape
    s, c = distance
    # Columns of each kind: interior d < -band, near |d| <= band, exterior d > band.
    if s > 0:
        interior_hi = np.ceil((-band - c - 1) / 2).astype(np.int64) - 1
        near_hi = np.floor((band - c - 1) / 2).astype(np.int64)
        ranges = [(None, interior_hi), (interior_hi + 1, near_hi), (near_hi + 1, None)]
    else:
        near_lo = np.ceil((c - 1 - band) / 2).astype(np.int64)
        interior_lo = np.floor((c - 1 + band) / 2).astype(np.int64) + 1
        ranges = [(interior_lo, None), (near_lo, interior_lo - 1), (None, near_lo - 1)]
    prefix = np.zeros((3, nx, ny + 1))
    np.cumsum(grids, axis=2, out=prefix[:, :, 1:])
    upper = _line_tables(prefix, top[1], top[0] + 1)
    lower = _line_tables(prefix, bottom[1], bottom[0])
    up_col, low_col = top[0] + 1 - (top[0] + 1).min(), bottom[0] - bottom[0].min()
    total = np.zeros(len(c))
    for kind, (lo, hi) in enumerate(ranges):
        # Column range of this kind within the wedge, in [0, nx - 1] (empty when lo > hi).
        lo = np.minimum(np.maximum(across_lo if lo is None else np.maximum(lo, across_lo), 0), nx)
        hi = np.minimum(across_hi if hi is None else np.minimum(hi, across_hi), nx - 1)
        end = np.maximum(hi + 1, lo)
        total += upper[kind, end, up_col] - upper[kind, lo, up_col]
        total -= lower[kind, end, low_col] - lower[kind, lo, low_col]
    return total


def _region_sums(grid: np.ndarray, walls: _Walls, band: float) -> np.ndarray:
    """(K,) sum over all 12 regions of each hypothesis (module docstring for the wedges)."""
    u0, u1, v0, v1 = walls.u0, walls.u1, walls.v0, walls.v1
    mid_u, mid_v = (u0 + u1) // 2, (v0 + v1) // 2  # u0 + u1 and v0 + v1 are even
    by_side = [grid[[kind * 4 + s for kind in range(3)]] for s in range(4)]
    left = _side_sums(
        by_side[0], across_lo=np.zeros_like(u0),
        across_hi=np.minimum(mid_u - 1, (2 * u0 + v1 - v0) // 2),
        bottom=(v0 - u0, 1), top=(u0 + v1 - 1, -1), distance=(-1, 2 * u0), band=band,
    )  # fmt: skip
    right = _side_sums(
        by_side[1], across_lo=np.maximum(mid_u, -((-(2 * u1 + v0 - v1 - 2)) // 2)),
        across_hi=np.full_like(u0, _FAR),
        bottom=(u1 + v0 - 1, -1), top=(v1 - u1, 1), distance=(1, -2 * u1), band=band,
    )  # fmt: skip
    front = _side_sums(
        by_side[2].transpose(0, 2, 1), across_lo=np.maximum(mid_v, -((-(u0 - u1 + 2 * v1)) // 2)),
        across_hi=np.full_like(u0, _FAR),
        bottom=(u0 + v1, -1), top=(u1 - v1 - 1, 1), distance=(1, -2 * v1), band=band,
    )  # fmt: skip
    back = _side_sums(
        by_side[3].transpose(0, 2, 1), across_lo=np.zeros_like(u0),
        across_hi=np.minimum(mid_v - 1, (u1 - u0 + 2 * v0 - 2) // 2),
        bottom=(u0 - v0 + 1, 1), top=(u1 + v0 - 2, -1), distance=(-1, 2 * v0), band=band,
    )  # fmt: skip
    return left + right + front + back
