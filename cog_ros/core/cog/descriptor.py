"""COG + point-density + normal descriptors of oriented cuboid hypotheses (thesis Sec. 3.2.1).

:func:`cuboid_features` is the general path: any cuboids, grouped by yaw so that the per-point
bins (:func:`cog_ros.core.cog.binning.yaw_bins`) are computed once per yaw; each hypothesis then
only counts the points the floor-plane index returns for its footprint. The descriptor layout is
documented in :mod:`cog_ros.core.cog.params`. For many same-yaw, same-size hypotheses on a grid
see :mod:`cog_ros.core.cog.cell_volume`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from cog_ros.core.cog.binning import YawBins, grid_cell_areas, yaw_axes, yaw_bins
from cog_ros.core.cog.layout_features import scene_room, window_extras
from cog_ros.core.cog.params import CELL_CHANNELS, COG_BINS, NORMAL_BINS, CogParams
from cog_ros.core.cog.point_index import BucketGridIndex, build_bucket_grid_index
from cog_ros.core.cog.scene_features import SceneFeatures, check_scene_params
from cog_ros.core.errors import InputError
from cog_ros.core.scene3d import Cuboid, RoomLayout

_CHUNK = 64
_SHARED_BINS_MIN = 16


def assemble_cell_features(
    counts: np.ndarray,
    normal_counts: np.ndarray,
    cog: np.ndarray,
    area_px: np.ndarray,
    *,
    point_weight: float,
    params: CogParams,
) -> np.ndarray:
    """(..., 35) float32 cell blocks from raw (...,) counts, (..., 25) normal counts,
    (..., 9) magnitude-weighted COG sums and (...,) silhouette areas."""
    area = np.maximum(area_px, params.min_cell_area_px)
    out = np.empty((*counts.shape, CELL_CHANNELS), np.float32)
    out[..., 0] = counts * point_weight / area
    out[..., 1 : 1 + NORMAL_BINS] = normal_counts * (point_weight / area)[..., None]
    norm = np.sqrt(np.sum(cog * cog, axis=-1, keepdims=True) + params.cog_eps)
    out[..., 1 + NORMAL_BINS :] = cog / norm
    return out


def finish_descriptors(
    cells: np.ndarray,
    centers_m: np.ndarray,
    yaw_rad: np.ndarray,
    *,
    params: CogParams,
    room: RoomLayout | None = None,
) -> np.ndarray:
    """(M, D) float32: flattened (M, n³, 35) cell blocks, view-to-camera RBFs, the scene-layout
    RBFs of ``room`` (``params.layout_rbf``; zeros without a room), bias 1."""
    m = len(cells)
    out = np.empty((m, params.descriptor_dim), np.float32)
    split = params.cells * CELL_CHANNELS
    out[:, :split] = cells.reshape(m, split)
    out[:, split:-1] = window_extras(centers_m, yaw_rad, room, params=params)
    out[:, -1] = 1.0
    return out


def _upright_candidates(scene: SceneFeatures, center: np.ndarray, size: np.ndarray, yaw: float):
    c, s = abs(np.cos(yaw)), abs(np.sin(yaw))
    half = np.array([c * size[0] + s * size[1], s * size[0] + c * size[1], size[2]]) / 2
    return scene.index.query_box(center - half, center + half)


@dataclass(frozen=True, slots=True, eq=False)
class _SharedYawBins:
    """All points binned for one yaw, sorted by a yaw-frame bucket grid (hypotheses of that yaw
    are axis-aligned there, so their candidate sets are tight and nearly contiguous)."""

    bins: YawBins
    index: BucketGridIndex


def _shared_yaw_bins(scene: SceneFeatures, yaw: float, *, params: CogParams) -> _SharedYawBins:
    bins = yaw_bins(scene, yaw)
    index, order = build_bucket_grid_index(bins.points_q.T, cell_m=params.index_cell_m)
    return _SharedYawBins(bins.take(order), index)


def _gather(
    scene: SceneFeatures,
    yaw: float,
    shared: _SharedYawBins | None,
    lower_q: np.ndarray,
    centers: np.ndarray,
    sizes: np.ndarray,
) -> tuple[YawBins, np.ndarray]:
    """Bins of every hypothesis' candidate points, concatenated, and the (B,) run lengths."""
    if shared is None:
        runs = [_upright_candidates(scene, c, s, yaw) for c, s in zip(centers, sizes)]
    else:
        runs = [shared.index.query_box(lo, lo + s) for lo, s in zip(lower_q, sizes)]
    lengths = np.array([len(r) for r in runs])
    ids = np.concatenate(runs)
    return (yaw_bins(scene, yaw, ids) if shared is None else shared.bins.take(ids)), lengths


def _accumulate(
    scene: SceneFeatures,
    yaw: float,
    shared: _SharedYawBins | None,
    centers: np.ndarray,
    sizes: np.ndarray,
    shape: tuple[int, int, int],
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Raw per-cell counts (B, C), normal counts (B, C, 25), COG sums (B, C, 9) for C = the
    product of ``shape``'s cells per axis (cell order x, y, z; z fastest)."""
    b_count, cells = len(centers), int(np.prod(shape))
    n = np.asarray(shape, np.float64)
    lower_q = centers @ yaw_axes(yaw).T - sizes / 2
    bins, lengths = _gather(scene, yaw, shared, lower_q, centers, sizes)
    scale = n / sizes
    offset = lower_q * scale
    inside = np.ones(len(bins.normal_bin), bool)
    local_cell = np.zeros(len(bins.normal_bin))
    for axis in range(3):
        f = np.floor(
            bins.points_q[axis] * np.repeat(scale[:, axis], lengths)
            - np.repeat(offset[:, axis], lengths)
        )
        inside &= (f >= 0) & (f < shape[axis])
        local_cell = local_cell * shape[axis] + f
    # Points outside their hypothesis go to one extra bin past the end, dropped below.
    dump = b_count * cells
    cell = np.where(inside, np.repeat(np.arange(b_count) * cells, lengths) + local_cell, dump)
    cell = cell.astype(np.int64)
    counts = np.bincount(cell, minlength=dump + 1)[:dump].astype(np.float64)
    normal_counts = np.bincount(
        cell * NORMAL_BINS + bins.normal_bin, minlength=(dump + 1) * NORMAL_BINS
    )[: dump * NORMAL_BINS].astype(np.float64)
    low = cell * COG_BINS + bins.cog_low
    high = cell * COG_BINS + (bins.cog_low + 1) % COG_BINS
    length = (dump + 1) * COG_BINS
    cog = np.bincount(low, bins.cog_weight_low, minlength=length)
    cog += np.bincount(high, bins.cog_weight_high, minlength=length)
    cog = cog[: dump * COG_BINS]
    return (
        counts.reshape(b_count, cells),
        normal_counts.reshape(b_count, cells, NORMAL_BINS),
        cog.reshape(b_count, cells, COG_BINS),
    )


def hypothesis_cell_areas(
    scene: SceneFeatures,
    centers_m: np.ndarray,
    sizes_m: np.ndarray,
    yaw_rad: np.ndarray,
    n: int | tuple[int, int, int],
    *,
    params: CogParams,
) -> np.ndarray:
    """(M, C) silhouette areas (px²) of the cells of M cuboids, in descriptor cell order; ``n``
    cells per axis, or per axis (x, y, z)."""
    shape = (n, n, n) if isinstance(n, int) else tuple(n)
    out = np.empty((len(centers_m), int(np.prod(shape))))
    for start in range(0, len(centers_m), 256):
        part = slice(start, start + 256)
        c, s = np.cos(yaw_rad[part]), np.sin(yaw_rad[part])
        center_q = np.column_stack(
            [
                c * centers_m[part, 0] + s * centers_m[part, 1],
                -s * centers_m[part, 0] + c * centers_m[part, 1],
                centers_m[part, 2],
            ]
        )
        lower = center_q - sizes_m[part] / 2
        area = grid_cell_areas(
            lower,
            sizes_m[part] / np.asarray(shape, np.float64),
            shape,
            yaw_rad[part],
            scene.camera,
            scene.r_upright_optical,
            params=params,
        )
        out[part] = area.reshape(len(lower), -1)
    return out


def _as_cuboids(cuboids: Sequence[Cuboid]) -> list[Cuboid]:
    items = list(cuboids)
    for i, c in enumerate(items):
        if not isinstance(c, Cuboid):
            raise InputError(f'cuboids[{i}]: expected a Cuboid, got {type(c).__name__}')
    return items


def cuboid_cells(
    scene: SceneFeatures,
    cuboids: Sequence[Cuboid],
    shape: tuple[int, int, int],
    *,
    params: CogParams = CogParams(),
) -> np.ndarray:
    """(M, C, 35) float32 cell blocks of M cuboids divided into ``shape`` (x, y, z) cells,
    C = their product, cell order x, y, z (z fastest) — the cells of :func:`cuboid_features`
    for ``params.cell_shape``, any other division (e.g. finer in height) otherwise."""
    if not isinstance(scene, SceneFeatures):
        raise InputError(f'scene: expected SceneFeatures, got {type(scene).__name__}')
    check_scene_params(scene, params)
    items = _as_cuboids(cuboids)
    shape = tuple(int(v) for v in shape)
    if len(shape) != 3 or min(shape) < 1:
        raise InputError(f'shape: expected 3 positive cell counts, got {shape}')
    cells = int(np.prod(shape))
    if not items:
        return np.zeros((0, cells, CELL_CHANNELS), np.float32)
    centers = np.array([c.center_m for c in items])
    sizes = np.array([c.size_m for c in items])
    yaws = np.array([c.yaw_rad for c in items], dtype=np.float64)
    counts = np.empty((len(items), cells))
    normal_counts = np.empty((len(items), cells, NORMAL_BINS))
    cog = np.empty((len(items), cells, COG_BINS))
    unique_yaws, group = np.unique(yaws, return_inverse=True)
    for g, yaw in enumerate(unique_yaws):
        members = np.flatnonzero(group == g)
        # Bin every point once when many hypotheses share the yaw, else only their candidates.
        shared = None
        if len(members) >= _SHARED_BINS_MIN:
            shared = _shared_yaw_bins(scene, float(yaw), params=params)
        for start in range(0, len(members), _CHUNK):
            part = members[start : start + _CHUNK]
            counts[part], normal_counts[part], cog[part] = _accumulate(
                scene, float(yaw), shared, centers[part], sizes[part], shape
            )
    area = hypothesis_cell_areas(scene, centers, sizes, yaws, shape, params=params)
    return assemble_cell_features(
        counts, normal_counts, cog, area, point_weight=scene.point_weight, params=params
    )


def cuboid_features(
    scene: SceneFeatures, cuboids: Sequence[Cuboid], *, params: CogParams = CogParams()
) -> np.ndarray:
    """(M, D) float32 descriptors of M cuboid hypotheses (layout: :mod:`cog_ros.core.cog.params`).

    A hypothesis with no points gets zero cell features (its view-to-camera RBFs and bias stay).
    Points are assigned to cells with half-open intervals, so neighbouring cells never share one.
    With ``params.layout_rbf`` the room box is estimated from the scene's points here.
    """
    items = _as_cuboids(cuboids)
    cells = cuboid_cells(scene, items, params.cell_shape, params=params)
    if not items:
        return np.zeros((0, params.descriptor_dim), np.float32)
    centers = np.array([c.center_m for c in items])
    yaws = np.array([c.yaw_rad for c in items], dtype=np.float64)
    room = scene_room(scene) if params.layout_rbf else None
    return finish_descriptors(cells, centers, yaws, params=params, room=room)
