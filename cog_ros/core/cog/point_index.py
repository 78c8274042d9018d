"""A 3D bucket grid over points sorted by bucket, for fast axis-aligned box queries.

Points are sorted once so that every bucket is a contiguous run and, within one (x, y) column,
consecutive z buckets are adjacent: an axis-aligned box then costs one contiguous slice per
(x, y) column it touches. The descriptor builds one index per yaw, in the yaw frame, where every
hypothesis of that yaw is axis-aligned.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cog_ros.core.errors import InputError, check_shape

_MAX_BUCKETS = 4_000_000


@dataclass(frozen=True, slots=True, eq=False)
class BucketGridIndex:
    """Bucket grid over sorted points.

    Attributes:
        origin_m: (3,) lower corner of bucket (0, 0, 0).
        cell_m: bucket side (may exceed the requested size for very large extents).
        shape: (nx, ny, nz) buckets.
        starts: (nx * ny * nz + 1,) int64 offsets: bucket ``(ix * ny + iy) * nz + iz`` holds the
            sorted points ``starts[b]:starts[b + 1]``.
    """

    origin_m: np.ndarray
    cell_m: float
    shape: tuple[int, int, int]
    starts: np.ndarray

    def query_box(self, lo_m: np.ndarray, hi_m: np.ndarray) -> np.ndarray:
        """(K,) int64 sorted-point indices of every bucket the box touches (a superset)."""
        nx, ny, nz = self.shape
        lo = np.floor((np.asarray(lo_m) - self.origin_m) / self.cell_m)
        hi = np.floor((np.asarray(hi_m) - self.origin_m) / self.cell_m)
        upper = np.array([nx - 1, ny - 1, nz - 1])
        lo = np.maximum(lo, 0).astype(np.int64)
        hi = np.minimum(hi, upper).astype(np.int64)
        if np.any(lo > hi):
            return np.zeros(0, np.int64)
        columns = (np.arange(lo[0], hi[0] + 1)[:, None] * ny + np.arange(lo[1], hi[1] + 1)).ravel()
        begin = self.starts[columns * nz + lo[2]]
        end = self.starts[columns * nz + hi[2] + 1]
        lengths = end - begin
        total = int(lengths.sum())
        if total == 0:
            return np.zeros(0, np.int64)
        # Concatenated ranges without a Python loop: offset each run by its begin.
        run_offsets = np.cumsum(lengths) - lengths
        return np.arange(total, dtype=np.int64) + np.repeat(begin - run_offsets, lengths)


def build_bucket_grid_index(
    points_m: np.ndarray, *, cell_m: float
) -> tuple[BucketGridIndex, np.ndarray]:
    """Index (N, 3) points by their bucket.

    Returns:
        The index and the (N,) int64 permutation that sorts the points into index order
        (``points_m[order]`` are the points the index's offsets refer to).
    """
    check_shape('points_m', points_m, (None, 3))
    if not (math.isfinite(cell_m) and cell_m > 0):
        raise InputError(f'cell_m: expected a positive size, got {cell_m}')
    if len(points_m) == 0:
        empty = BucketGridIndex(np.zeros(3), float(cell_m), (1, 1, 1), np.zeros(2, np.int64))
        return empty, np.zeros(0, np.int64)
    origin = points_m.min(axis=0)
    extent = points_m.max(axis=0) - origin
    # Grow the buckets when the extent would need too many of them (outlying points).
    volume_cells = float(np.prod(extent / cell_m + 1))
    if volume_cells > _MAX_BUCKETS:
        cell_m *= (volume_cells / _MAX_BUCKETS) ** (1 / 3) * 1.01
    cell = np.floor((points_m - origin) / cell_m).astype(np.int64)
    nx, ny, nz = (int(v) + 1 for v in cell.max(axis=0))
    bucket = (cell[:, 0] * ny + cell[:, 1]) * nz + cell[:, 2]
    order = np.argsort(bucket, kind='stable')
    counts = np.bincount(bucket, minlength=nx * ny * nz)
    starts = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    origin.setflags(write=False)
    starts.setflags(write=False)
    return BucketGridIndex(origin, float(cell_m), (nx, ny, nz), starts), order
