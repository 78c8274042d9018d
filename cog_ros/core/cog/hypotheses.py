"""Sliding-window cuboid hypotheses on the floor (thesis Sec. 3.2.2, "Cuboid Hypotheses").

Per category, sizes come from quantiles of the training boxes (:class:`SizeTemplates`); yaws are
``num_yaws`` evenly spaced angles over [0, 2π) (the view-to-camera feature tells front from back,
so a full turn is identifiable). For every (yaw, size) one cell volume is binned
(:func:`cog_ros.core.cog.cell_volume.accumulate_cell_volume`) with cell = size / n, its grid
covering the points' floor-plane extent (plus ``pad_cells``) and exactly n cells in z starting at
the floor height, so every window stands on the floor (objects are supported there). Windows step
one cell; windows holding fewer than ``min_window_points`` points are pruned.
The per-point work that depends on the yaw only (:class:`YawPoints`: bins, yaw-frame
coordinates) is done once per yaw and shared by all its sizes; with an even number of yaws only
the first half turn is binned: a yaw + π sees the same cells from the other end
(:func:`mirrored_grid`), which halves the binning.

Scoring a grid of windows: :mod:`cog_ros.core.cog.window_grid`.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np

from cog_ros.core.cog.binning import YawBins, yaw_bins
from cog_ros.core.cog.cell_volume import accumulate_cell_volume
from cog_ros.core.cog.fused import slab_extent
from cog_ros.core.cog.layout_features import scene_room, window_extras
from cog_ros.core.cog.params import CogParams
from cog_ros.core.cog.scene_features import SceneFeatures
from cog_ros.core.cog.window_grid import WindowGrid, mirrored_grid, opposite_yaws
from cog_ros.core.config import param
from cog_ros.core.errors import InputError, check_shape
from cog_ros.core.scene3d import Cuboid

PLACEMENTS = ('floor', 'support')


@dataclass(frozen=True, slots=True)
class HypothesisParams:
    """Tunables of the window placement."""

    num_yaws: int = param(16, 'yaws evenly spaced over [0, 2 pi) (thesis: 16)', (1, 360))
    floor_quantile: float = param(
        0.005, 'floor height = this quantile of point heights when no layout is known', (0, 0.5)
    )
    min_window_points: float = param(
        50.0, 'windows with fewer (subsampling-weighted) points are pruned', (0, 1e9)
    )
    pad_cells: int = param(1, 'grid margin beyond the point extent, in cells', (0, 32))
    placement: str = param(
        'floor',
        "'floor': windows stand on the floor (large objects); 'support': on the support "
        'surfaces of large boxes (small objects, cog_ros.core.cog.support)',
    )
    max_supports_per_box: int = param(
        2, "'support': surfaces per supporting box (the most populated heights)", (1, 16)
    )
    support_min_points: float = param(
        30.0, "'support': weighted up-facing points a surface needs", (0, 1e9)
    )

    def __post_init__(self) -> None:
        if self.placement not in PLACEMENTS:
            raise InputError(f'placement: expected one of {PLACEMENTS}, got {self.placement!r}')
        if self.num_yaws < 1:
            raise InputError(f'num_yaws: expected >= 1, got {self.num_yaws}')
        if not 0 <= self.floor_quantile <= 0.5:
            raise InputError(f'floor_quantile: expected 0..0.5, got {self.floor_quantile}')
        if self.pad_cells < 0:
            raise InputError(f'pad_cells: expected >= 0, got {self.pad_cells}')

    def yaws_rad(self) -> np.ndarray:
        return np.arange(self.num_yaws) * (2 * math.pi / self.num_yaws)


@dataclass(frozen=True, slots=True, eq=False)
class SizeTemplates:
    """Cuboid sizes of one category.

    Attributes:
        category: the category name.
        sizes_m: (K, 3) full extents (depth = heading axis, width = side axis, height).
    """

    category: str
    sizes_m: np.ndarray

    def __post_init__(self) -> None:
        sizes = np.array(self.sizes_m, dtype=np.float64)
        if sizes.ndim != 2 or sizes.shape[1] != 3 or len(sizes) == 0:
            raise InputError(f'sizes_m: expected shape (K>=1, 3), got {sizes.shape}')
        if not np.all(np.isfinite(sizes) & (sizes > 0)):
            raise InputError(f'sizes_m: expected positive finite sizes, got {sizes.tolist()}')
        sizes.setflags(write=False)
        object.__setattr__(self, 'sizes_m', sizes)

    @classmethod
    def from_boxes(
        cls,
        category: str,
        boxes: Sequence[Cuboid],
        *,
        width_quantiles: Sequence[float] = (0.25, 0.5, 0.75),
        depth_quantiles: Sequence[float] = (0.5,),
        height_quantiles: Sequence[float] = (0.5,),
    ) -> SizeTemplates:
        """Every combination of width (side), depth (heading) and height quantiles of ``boxes``
        (thesis: widths 0.1..0.9 ×5, depths ×3, heights ×3); duplicates are dropped."""
        if not boxes:
            raise InputError(f'boxes: expected at least one {category!r} box, got none')
        sizes = np.array([b.size_m for b in boxes])
        for name, qs in (
            ('width', width_quantiles),
            ('depth', depth_quantiles),
            ('height', height_quantiles),
        ):
            if not qs or any(not 0 <= q <= 1 for q in qs):
                raise InputError(f'{name}_quantiles: expected values in [0, 1], got {qs}')
        widths = np.quantile(sizes[:, 1], width_quantiles)
        depths = np.quantile(sizes[:, 0], depth_quantiles)
        heights = np.quantile(sizes[:, 2], height_quantiles)
        grid = np.array([[d, w, h] for w in widths for d in depths for h in heights])
        _, first = np.unique(np.round(grid, 6), axis=0, return_index=True)
        return cls(category, grid[np.sort(first)])

    @classmethod
    def clustered(
        cls, category: str, boxes: Sequence[Cuboid], *, count: int = 4, iterations: int = 30
    ) -> SizeTemplates:
        """``count`` sizes that cover a multimodal size distribution (tall and low bookshelves,
        beds with and without headboards): k-means on log sizes, started from the log-volume
        quantiles (deterministic), each template the per-axis median of its cluster."""
        if not boxes:
            raise InputError(f'boxes: expected at least one {category!r} box, got none')
        if count < 1:
            raise InputError(f'count: expected >= 1 templates, got {count}')
        logs = np.log(np.array([b.size_m for b in boxes], dtype=np.float64))
        order = np.argsort(logs.sum(axis=1), kind='stable')
        picks = order[((np.arange(count) + 0.5) / count * len(order)).astype(int)]
        centres = logs[picks]
        for _ in range(iterations):
            labels = np.argmin(((logs[:, None, :] - centres[None]) ** 2).sum(axis=2), axis=1)
            moved = np.array(
                [
                    logs[labels == k].mean(axis=0) if np.any(labels == k) else centres[k]
                    for k in range(count)
                ]
            )
            if np.allclose(moved, centres):
                break
            centres = moved
        labels = np.argmin(((logs[:, None, :] - centres[None]) ** 2).sum(axis=2), axis=1)
        sizes = [np.exp(np.median(logs[labels == k], axis=0)) for k in np.unique(labels)]
        grid = np.array(sorted(sizes, key=lambda s: float(np.prod(s))))
        _, first = np.unique(np.round(grid, 6), axis=0, return_index=True)
        return cls(category, grid[np.sort(first)])


def scene_floor_z(
    scene: SceneFeatures, *, layout_floor_z_m: float | None = None, quantile: float = 0.005
) -> float:
    """Floor height: the layout's when known, else a low quantile of the point heights."""
    if layout_floor_z_m is not None:
        return float(layout_floor_z_m)
    if scene.num_points == 0:
        raise InputError('scene: expected points to estimate the floor height from, got none')
    return float(np.quantile(scene.points_m[:, 2], quantile))


def _window_point_counts(columns: np.ndarray, h: int, n: int) -> np.ndarray:
    """(X-h+1, Y-n+1) sums of h×n blocks of the (X, Y) column counts."""
    table = np.zeros((columns.shape[0] + 1, columns.shape[1] + 1))
    table[1:, 1:] = columns.cumsum(0).cumsum(1)
    return table[h:, n:] - table[:-h, n:] - table[h:, :-n] + table[:-h, :-n]


@dataclass(frozen=True, slots=True, eq=False)
class YawPoints:
    """What the windows of one yaw share across all size templates and categories (computed
    once per yaw and frame).

    Attributes:
        yaw_rad: the yaw.
        bins: ``yaw_bins(scene, yaw_rad)`` of all points: yaw-frame coordinates and bins.
    """

    yaw_rad: float
    bins: YawBins

    @property
    def num_points(self) -> int:
        return self.bins.points_q.shape[1]


def yaw_points(scene: SceneFeatures, yaw_rad: float) -> YawPoints:
    """The per-yaw point data shared by every :func:`window_grid` of ``yaw_rad``."""
    if not math.isfinite(yaw_rad):
        raise InputError(f'yaw_rad: expected a finite angle, got {yaw_rad}')
    bins = yaw_bins(scene, float(yaw_rad))
    bins.points_q.setflags(write=False)
    return YawPoints(float(yaw_rad), bins)


def window_grid(
    scene: SceneFeatures,
    yaw_rad: float,
    size_m: np.ndarray,
    floor_z_m: float,
    *,
    template: int = 0,
    params: CogParams = CogParams(),
    hypothesis_params: HypothesisParams = HypothesisParams(),
    points: YawPoints | None = None,
    footprint: Cuboid | None = None,
) -> WindowGrid:
    """The floor-standing windows of one yaw and size (module docstring).

    ``points``: ``yaw_points(scene, yaw_rad)``, shared by the sizes of one yaw; None: computed.
    With ``params.layout_rbf`` the windows' scene-layout RBFs use the room of the scene's
    points (:func:`~cog_ros.core.cog.layout_features.scene_room`, estimated once per scene).
    ``footprint``: only windows whose centre lies over this box's floor rectangle are kept
    and the cells cover only that rectangle (windows standing on a support surface at
    ``floor_z_m``, :mod:`cog_ros.core.cog.support`).
    """
    cell_shape = params.cell_shape
    h, n, _ = cell_shape
    size = np.asarray(size_m, np.float64).reshape(-1)
    check_shape('size_m', size, (3,))
    if points is None:
        points = yaw_points(scene, yaw_rad)
    elif points.yaw_rad != float(yaw_rad) or points.num_points != scene.num_points:
        raise InputError(
            f'points: expected the points of this {scene.num_points}-point scene at yaw '
            f'{yaw_rad}, got {points.num_points} points at yaw {points.yaw_rad}'
        )
    cell = size / np.array(cell_shape, np.float64)
    lo_x, lo_y, hi_x, hi_y, count = slab_extent(
        points.bins.points_q, float(floor_z_m), float(floor_z_m + size[2])
    )
    pad = hypothesis_params.pad_cells
    if footprint is not None:  # the rectangle's extent in this yaw's frame bounds the cells
        corners = footprint_corners_q(footprint, yaw_rad)
        reach = cell[:2] * (pad + np.array([h, n]) / 2)  # a window centred on the edge fits
        lo_x, lo_y = np.maximum([lo_x, lo_y], corners.min(axis=0) - reach)
        hi_x, hi_y = np.minimum([hi_x, hi_y], corners.max(axis=0) + reach)
        count = count if lo_x <= hi_x and lo_y <= hi_y else 0
    if count:
        lower = np.floor(np.array([lo_x, lo_y]) / cell[:2]) - pad
        upper = np.floor(np.array([hi_x, hi_y]) / cell[:2]) + 1 + pad
    else:
        lower, upper = np.zeros(2), np.zeros(2)
    extent = np.maximum(upper - lower, [h, n]).astype(np.int64)
    origin = np.array([lower[0] * cell[0], lower[1] * cell[1], floor_z_m])
    shape = (int(extent[0]), int(extent[1]), n)
    volume = accumulate_cell_volume(
        scene, yaw_rad, cell, params=params, origin_q=origin, shape=shape, bins=points.bins
    )
    columns = volume.counts.sum(axis=2)
    counts = _window_point_counts(columns, h, n) * scene.point_weight
    keep = np.argwhere(counts >= max(hypothesis_params.min_window_points, 1e-9))
    starts = np.column_stack([keep, np.zeros(len(keep), np.int64)]).astype(np.int64)
    centers = volume.window_centers(starts, cell_shape)
    if footprint is not None:
        over = inside_footprint(footprint, centers[:, :2])
        keep, starts, centers = keep[over], starts[over], centers[over]
    room = scene_room(scene) if params.layout_rbf else None
    view = window_extras(centers, np.full(len(starts), float(yaw_rad)), room, params=params)
    for array in (size, starts, centers, view):
        array.setflags(write=False)
    return WindowGrid(
        volume, template, size, starts, centers, view, counts[keep[:, 0], keep[:, 1]],
        float(yaw_rad),
    )  # fmt: skip


def footprint_corners_q(box: Cuboid, yaw_rad: float) -> np.ndarray:
    """(4, 2) corners of ``box``'s floor rectangle in the (heading, side) frame of ``yaw_rad``."""
    c, s = math.cos(box.yaw_rad), math.sin(box.yaw_rad)
    half = np.asarray(box.size_m[:2], np.float64) / 2
    signs = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], np.float64)
    corners = box.center_m[:2] + (signs * half) @ np.array([[c, s], [-s, c]])
    cy, sy = math.cos(yaw_rad), math.sin(yaw_rad)
    return corners @ np.array([[cy, -sy], [sy, cy]])


def inside_footprint(box: Cuboid, xy_m: np.ndarray) -> np.ndarray:
    """(N,) whether each upright-frame (N, 2) point lies over ``box``'s floor rectangle."""
    c, s = math.cos(box.yaw_rad), math.sin(box.yaw_rad)
    d = np.asarray(xy_m, np.float64).reshape(-1, 2) - box.center_m[:2]
    along, side = d @ np.array([c, s]), d @ np.array([-s, c])
    return (np.abs(along) <= box.size_m[0] / 2) & (np.abs(side) <= box.size_m[1] / 2)


def window_grids(
    scene: SceneFeatures,
    templates: SizeTemplates,
    floor_z_m: float,
    *,
    params: CogParams = CogParams(),
    hypothesis_params: HypothesisParams = HypothesisParams(),
) -> Iterator[WindowGrid]:
    """One :class:`WindowGrid` per (yaw, size template). Order: for each yaw of the first
    half turn, its grids (one per size) and then those of the opposite yaw, mirrored from them
    (:func:`mirrored_grid`; odd ``num_yaws``: every yaw binned, in yaw order). The per-point
    work of a binned yaw (:func:`yaw_points`) is done once and shared by its sizes."""
    yaws = hypothesis_params.yaws_rad()
    for i, opposite in opposite_yaws(len(yaws)):
        points = yaw_points(scene, float(yaws[i]))
        grids = [
            window_grid(
                scene,
                float(yaws[i]),
                size,
                floor_z_m,
                template=k,
                params=params,
                hypothesis_params=hypothesis_params,
                points=points,
            )
            for k, size in enumerate(templates.sizes_m)
        ]
        yield from grids
        if opposite is not None:
            for grid in grids:
                yield mirrored_grid(grid, float(yaws[opposite]))


def generate_windows(
    scene: SceneFeatures,
    templates: SizeTemplates,
    *,
    params: CogParams = CogParams(),
    hypothesis_params: HypothesisParams = HypothesisParams(),
    floor_z_m: float | None = None,
    chunk: int = 4096,
) -> Iterator[tuple[list[Cuboid], np.ndarray]]:
    """All kept hypotheses as ``(cuboids, (m, D) features)`` chunks of at most ``chunk``.

    ``floor_z_m`` None: estimated from the points (:func:`scene_floor_z`). Slow path (builds
    descriptors); scoring should use :meth:`WindowGrid.scores`.
    """
    if chunk < 1:
        raise InputError(f'chunk: expected >= 1, got {chunk}')
    if floor_z_m is None:
        floor_z_m = scene_floor_z(scene, quantile=hypothesis_params.floor_quantile)
    grids = window_grids(
        scene, templates, floor_z_m, params=params, hypothesis_params=hypothesis_params
    )
    for grid in grids:
        for lo in range(0, len(grid), chunk):
            index = np.arange(lo, min(lo + chunk, len(grid)))
            yield grid.cuboids(index, templates.category), grid.features(index, params=params)
