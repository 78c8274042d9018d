"""Manhattan room-layout hypotheses (thesis Sec. 3.5.1) and their free-space IoU to a room.

Floor and ceiling are the 0.001 / 0.999 quantiles of the point heights. For each of
``orientations`` (18) evenly spaced angles θ in [0°, 180°) the room's *forward* axis is
``f = (cos θ, sin θ)`` and its *side* axis ``s = (sin θ, -cos θ)`` (to the right of f; upright
frame, camera at the origin). The back wall is bounded by the camera (``v0 = min(0, the 1st
percentile of the points along f)``, on the grid); the front wall ``v1`` and the side walls
``u0 <= 0 <= u1`` take every ``step_m`` (0.1 m) grid position from the camera out to one step
beyond the ``wall_quantile`` (0.99) quantile of the points along their axis. A candidate is
kept when its floor rectangle holds at least ``min_point_fraction`` (80 %) of the points —
5,000–20,000 per typical scene in the thesis. Counting uses a 2D cumulative histogram of the
points on each orientation's grid, so enumerating costs one histogram per orientation plus
four look-ups per candidate.

:func:`hypothesis_free_space_ious` gives every hypothesis' free-space IoU to a room (the S-SVM
loss and its training target) the same way, from the visible voxels
(:func:`cog_ros.core.metrics.layout.visible_voxels`) binned on each orientation's grid. Walls
lie on the grid's cell boundaries, so a voxel centre is inside a box exactly when its cell is:
the result equals :func:`cog_ros.core.metrics.layout.free_space_iou` of each box.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cog_ros.core.config import param
from cog_ros.core.errors import InputError, check_shape
from cog_ros.core.metrics.layout import inside_layout
from cog_ros.core.scene3d import RoomLayout


@dataclass(frozen=True, slots=True)
class LayoutHypothesisParams:
    orientations: int = param(18, 'room orientations in [0, 180) degrees', (1, 360))
    step_m: float = param(0.1, 'grid step of the wall positions', (0.01, 1.0))
    min_point_fraction: float = param(0.8, 'a room must hold this share of the points', (0, 1))
    floor_quantile: float = param(0.001, 'floor height = this quantile of point heights', (0, 0.5))
    ceiling_quantile: float = param(0.999, 'ceiling height = this quantile', (0.5, 1.0))
    wall_quantile: float = param(0.99, 'walls reach one step beyond this quantile', (0.5, 1.0))
    max_points: int = param(20_000, 'points are subsampled to at most this many', (100, 10**7))
    max_boxes: int = param(
        3_000_000,
        'more candidate rooms than this (the points reach too far) give no hypotheses: '
        'bounds the work per frame (real frames: at most 0.3 million)',
        (1000, 10**9),
    )


@dataclass(frozen=True, slots=True, eq=False)
class LayoutHypotheses:
    """K room boxes: per box the orientation index and wall positions (metres along the
    orientation's side axis u and forward axis v), one floor and ceiling for all."""

    yaw_rad: np.ndarray  # (K,) angle θ of the forward axis from +x
    orientation: np.ndarray  # (K,) int index into the orientations
    u0_m: np.ndarray  # (K,) left wall (<= 0)
    u1_m: np.ndarray  # (K,) right wall (>= 0)
    v0_m: np.ndarray  # (K,) back wall (<= 0)
    v1_m: np.ndarray  # (K,) front wall
    point_fraction: np.ndarray  # (K,) share of the points inside
    floor_z_m: float
    ceiling_z_m: float
    step_m: float  # every wall position is a multiple of it

    def __len__(self) -> int:
        return len(self.yaw_rad)

    def layout(
        self, k: int, *, behind_camera_m: float = 0.0, min_height_m: float = 0.0
    ) -> RoomLayout:
        """Hypothesis ``k`` as a :class:`RoomLayout` (upright frame); ``behind_camera_m`` > 0
        moves a back wall at the camera that far behind it (out of view, where the hypotheses
        cannot tell), ``min_height_m`` raises a ceiling lower than that above the floor (the
        top of the points is seldom the ceiling)."""
        side, forward = orientation_axes(float(self.yaw_rad[k]))
        v0 = min(float(self.v0_m[k]), -float(behind_camera_m))
        corners = [
            u * side + v * forward
            for u, v in (
                (self.u0_m[k], v0),
                (self.u1_m[k], v0),
                (self.u1_m[k], self.v1_m[k]),
                (self.u0_m[k], self.v1_m[k]),
            )
        ]
        ceiling = max(self.ceiling_z_m, self.floor_z_m + float(min_height_m))
        return RoomLayout(np.array(corners), self.floor_z_m, ceiling)


def orientation_axes(yaw_rad: float) -> tuple[np.ndarray, np.ndarray]:
    """(side, forward) unit axes of an orientation in the floor plane; side points to the
    right of forward."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    return np.array([s, -c]), np.array([c, s])


@dataclass(frozen=True, slots=True)
class _Grid:
    """One orientation's wall-position grid: cell i of an axis spans [lo + i·step, +step)."""

    u_lo: int  # index of the first u boundary (<= 0), in steps
    u_hi: int
    v_lo: int  # the back wall's index
    v_hi: int

    @property
    def box_count(self) -> int:
        """How many (u0, u1, v1) triples :func:`_boxes` enumerates."""
        return (1 - self.u_lo) * self.u_hi * self.v_hi

    def counts(self, u: np.ndarray, v: np.ndarray, step: float) -> np.ndarray:
        """Cumulative 2D histogram C with C[i, j] = points with u < (u_lo + i)·step and
        v < (v_lo + j)·step (and >= the lower grid ends)."""
        iu = np.floor(u / step).astype(np.int64) - self.u_lo
        iv = np.floor(v / step).astype(np.int64) - self.v_lo
        nu, nv = self.u_hi - self.u_lo, self.v_hi - self.v_lo
        ok = (iu >= 0) & (iu < nu) & (iv >= 0) & (iv < nv)
        hist = np.zeros((nu, nv), np.int64)
        np.add.at(hist, (iu[ok], iv[ok]), 1)
        cum = np.zeros((nu + 1, nv + 1), np.int64)
        cum[1:, 1:] = hist.cumsum(0).cumsum(1)
        return cum


def _boxes(grid: _Grid) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every (u0, u1, v1) boundary-index triple with u0 <= 0 < u1 and 0 < v1 (grid indices)."""
    i0 = np.arange(0, -grid.u_lo + 1)  # boundaries u_lo .. 0
    i1 = np.arange(-grid.u_lo + 1, grid.u_hi - grid.u_lo + 1)  # boundaries 1 .. u_hi
    j1 = np.arange(-grid.v_lo + 1, grid.v_hi - grid.v_lo + 1)
    a, b, c = np.meshgrid(i0, i1, j1, indexing='ij')
    return a.ravel(), b.ravel(), c.ravel()


def _grid_for(u: np.ndarray, v: np.ndarray, params: LayoutHypothesisParams) -> _Grid:
    step, q = params.step_m, params.wall_quantile
    u_low, u_high = np.quantile(u, [1 - q, q])
    v_low, v_high = np.quantile(v, [1 - q, q])
    return _Grid(
        u_lo=min(0, math.floor(u_low / step) - 1),
        u_hi=max(1, math.ceil(u_high / step) + 1),
        v_lo=min(0, math.floor(v_low / step)),
        v_hi=max(1, math.ceil(v_high / step) + 1),
    )


def enumerate_layouts(
    points_upright_m: np.ndarray,
    *,
    params: LayoutHypothesisParams = LayoutHypothesisParams(),
    rng: np.random.Generator | None = None,
) -> LayoutHypotheses:
    """The hypotheses of the module docstring for (N, 3) upright points (non-finite ignored;
    more than ``max_points`` subsampled with ``rng``, default a fixed seed)."""
    check_shape('points_upright_m', points_upright_m, (None, 3))
    points = points_upright_m[np.all(np.isfinite(points_upright_m), axis=1)]
    if len(points) < 3:
        raise InputError(f'points_upright_m: expected >= 3 finite points, got {len(points)}')
    if len(points) > params.max_points:
        rng = np.random.default_rng(0) if rng is None else rng
        points = points[rng.choice(len(points), params.max_points, replace=False)]
    floor_z, ceiling_z = np.quantile(
        points[:, 2], [params.floor_quantile, params.ceiling_quantile]
    )
    if not ceiling_z > floor_z:
        raise InputError(
            f'points span no height: floor {floor_z:.3f} m, ceiling {ceiling_z:.3f} m'
        )
    need = params.min_point_fraction * len(points)
    grids = []
    for k in range(params.orientations):
        yaw = k * math.pi / params.orientations
        side, forward = orientation_axes(yaw)
        u, v = points[:, :2] @ side, points[:, :2] @ forward
        grids.append((k, yaw, u, v, _grid_for(u, v, params)))
    boxes = sum(g.box_count for *_, g in grids)
    if boxes > params.max_boxes:
        reach = float(np.max(np.abs(points[:, :2])))
        raise InputError(
            f'points reach {reach:.1f} m from the camera: {boxes:,} candidate rooms, more than '
            f'max_boxes {params.max_boxes:,}'
        )
    parts: list[tuple[np.ndarray, ...]] = []
    for k, yaw, u, v, grid in grids:
        cum = grid.counts(u, v, params.step_m)
        a, b, c = _boxes(grid)
        inside = cum[b, c] - cum[a, c] - cum[b, 0] + cum[a, 0]
        keep = inside >= need
        step = params.step_m
        parts.append((
            np.full(int(keep.sum()), yaw), np.full(int(keep.sum()), k),
            (a[keep] + grid.u_lo) * step, (b[keep] + grid.u_lo) * step,
            np.full(int(keep.sum()), grid.v_lo * step), (c[keep] + grid.v_lo) * step,
            inside[keep] / len(points),
        ))  # fmt: skip
    columns = [np.concatenate(p) for p in zip(*parts, strict=True)]
    return LayoutHypotheses(
        columns[0],
        columns[1].astype(np.int64),
        *columns[2:],
        float(floor_z),
        float(ceiling_z),
        params.step_m,
    )


def hypothesis_free_space_ious(
    hypotheses: LayoutHypotheses, voxels_upright_m: np.ndarray, room: RoomLayout
) -> np.ndarray:
    """(K,) free-space IoU in percent of every hypothesis to ``room`` over the visible voxels
    (module docstring)."""
    check_shape('voxels_upright_m', voxels_upright_m, (None, 3))
    in_room = inside_layout(voxels_upright_m, room)
    z = voxels_upright_m[:, 2]
    height_ok = (z >= hypotheses.floor_z_m) & (z <= hypotheses.ceiling_z_m)
    out = np.zeros(len(hypotheses))
    total_room = float(in_room.sum())
    for k in np.unique(hypotheses.orientation):
        rows = np.flatnonzero(hypotheses.orientation == k)
        side, forward = orientation_axes(float(hypotheses.yaw_rad[rows[0]]))
        step = hypotheses.step_m
        u, v = voxels_upright_m[:, :2] @ side, voxels_upright_m[:, :2] @ forward
        lo_u = round(float(hypotheses.u0_m[rows].min()) / step)
        hi_u = round(float(hypotheses.u1_m[rows].max()) / step)
        lo_v = round(float(hypotheses.v0_m[rows[0]]) / step)
        hi_v = round(float(hypotheses.v1_m[rows].max()) / step)
        grid = _Grid(lo_u, hi_u, lo_v, hi_v)
        cum_all = grid.counts(u[height_ok], v[height_ok], step)
        both = height_ok & in_room
        cum_both = grid.counts(u[both], v[both], step)
        a = np.round(hypotheses.u0_m[rows] / step).astype(np.int64) - lo_u
        b = np.round(hypotheses.u1_m[rows] / step).astype(np.int64) - lo_u
        c = np.round(hypotheses.v1_m[rows] / step).astype(np.int64) - lo_v
        inter = cum_both[b, c] - cum_both[a, c] - cum_both[b, 0] + cum_both[a, 0]
        size = cum_all[b, c] - cum_all[a, c] - cum_all[b, 0] + cum_all[a, 0]
        union = size + total_room - inter
        out[rows] = np.where(union > 0, 100.0 * inter / np.maximum(union, 1), 0.0)
    return out
