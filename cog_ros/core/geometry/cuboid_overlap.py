"""Overlap volume, 3D IoU and greedy NMS of gravity-aligned cuboids (:class:`Cuboid`).

As the SUN RGB-D toolbox (``bb3dOverlapCloseForm.m``): the overlap of two boxes is the area of
the intersection of their floor rectangles times the overlap of their vertical extents, and
``IoU = overlap / (volume_a + volume_b - overlap)``; boxes that only touch overlap by 0.
Volumes are ``prod(size_m)``. Units: metres, cubic metres.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from cog_ros.core.errors import InputError, ShapeError
from cog_ros.core.geometry.rectangle_overlap import greedy_nms_kernel, quad_pair_areas
from cog_ros.core.scene3d import Cuboid

# Pairs per block of nms_3d's all-pairs IoUs: bounds the temporary arrays to a few tens of MB.
_PAIRS_PER_BATCH = 1 << 16
_CORNER_SIGNS = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], dtype=np.float64)

__all__ = [
    'box_array_iou_matrix',
    'cuboid_iou_3d',
    'cuboid_iou_matrix',
    'cuboid_overlap_volume',
    'cuboid_overlap_volume_matrix',
    'cuboid_volumes',
    'footprint_areas',
    'footprint_overlap_area_matrix',
    'greedy_nms_box_arrays',
    'nms_3d',
]


@dataclass(frozen=True, slots=True)
class _BoxArrays:
    """Cuboids as arrays: (N, 4, 2) floor corners (as ``Cuboid.corners_bev``), (N,) heights,
    volumes, (N, 2) floor centres and (N,) floor circumradii (for cheap rejection)."""

    corners_xy: np.ndarray
    z_min: np.ndarray
    z_max: np.ndarray
    volume: np.ndarray
    center_xy: np.ndarray
    radius: np.ndarray

    @classmethod
    def of(cls, name: str, boxes: Sequence[Cuboid]) -> _BoxArrays:
        if not all(isinstance(b, Cuboid) for b in boxes):
            raise InputError(f'{name}: expected a sequence of Cuboid')
        n = len(boxes)
        center = np.array([b.center_m for b in boxes], dtype=np.float64).reshape(n, 3)
        size = np.array([b.size_m for b in boxes], dtype=np.float64).reshape(n, 3)
        yaw = np.array([b.yaw_rad for b in boxes], dtype=np.float64)
        return cls.from_arrays(center, size, yaw)

    @classmethod
    def from_arrays(cls, center: np.ndarray, size: np.ndarray, yaw: np.ndarray) -> _BoxArrays:
        cos, sin = np.cos(yaw), np.sin(yaw)
        heading = np.stack([cos, sin], axis=1)
        side = np.stack([-sin, cos], axis=1)
        half = size[:, :2] / 2
        along = (_CORNER_SIGNS[None, :, 0] * half[:, None, 0])[..., None] * heading[:, None]
        across = (_CORNER_SIGNS[None, :, 1] * half[:, None, 1])[..., None] * side[:, None]
        return cls(
            corners_xy=center[:, None, :2] + along + across,
            z_min=center[:, 2] - size[:, 2] / 2,
            z_max=center[:, 2] + size[:, 2] / 2,
            volume=np.prod(size, axis=1),
            center_xy=center[:, :2],
            radius=np.hypot(half[:, 0], half[:, 1]),
        )


def _pair_overlaps(
    a: _BoxArrays, ia: np.ndarray, b: _BoxArrays, ib: np.ndarray, *, top_down: bool = False
) -> np.ndarray:
    """(M,) overlap volumes of the box pairs ``(a[ia[m]], b[ib[m]])`` (``top_down``: the
    overlap areas of their floor rectangles, whatever their heights)."""
    if top_down:
        z_overlap = np.ones(ia.shape[0])
    else:
        z_overlap = np.minimum(a.z_max[ia], b.z_max[ib]) - np.maximum(a.z_min[ia], b.z_min[ib])
    gap = np.hypot(*(a.center_xy[ia] - b.center_xy[ib]).T)
    sel = np.flatnonzero((z_overlap > 0) & (gap < a.radius[ia] + b.radius[ib]))
    out = np.zeros(ia.shape[0])
    area = quad_pair_areas(
        a.corners_xy, ia[sel].astype(np.int64), b.corners_xy, ib[sel].astype(np.int64)
    )
    out[sel] = area * z_overlap[sel]
    return out


def _iou_from_overlap(overlap: np.ndarray, vol_a: np.ndarray, vol_b: np.ndarray) -> np.ndarray:
    # Volumes are positive (Cuboid checks sizes), so the union never vanishes.
    return overlap / (vol_a + vol_b - overlap)


def cuboid_volumes(boxes: Sequence[Cuboid]) -> np.ndarray:
    """(N,) box volumes in m³."""
    return _BoxArrays.of('boxes', boxes).volume


def footprint_areas(boxes: Sequence[Cuboid]) -> np.ndarray:
    """(N,) floor-rectangle areas in m²."""
    return np.array([b.size_m[0] * b.size_m[1] for b in boxes], np.float64).reshape(len(boxes))


def cuboid_overlap_volume_matrix(
    boxes_a: Sequence[Cuboid], boxes_b: Sequence[Cuboid]
) -> np.ndarray:
    """(Na, Nb) overlap volumes in m³ of every pair of boxes."""
    return _overlap_matrix(boxes_a, boxes_b, top_down=False)


def footprint_overlap_area_matrix(
    boxes_a: Sequence[Cuboid], boxes_b: Sequence[Cuboid]
) -> np.ndarray:
    """(Na, Nb) top-down overlaps in m²: the intersection areas of the boxes' floor rectangles,
    whatever their vertical extents (a lamp on a table overlaps it by its whole footprint)."""
    return _overlap_matrix(boxes_a, boxes_b, top_down=True)


def _overlap_matrix(
    boxes_a: Sequence[Cuboid], boxes_b: Sequence[Cuboid], *, top_down: bool
) -> np.ndarray:
    a, b = _BoxArrays.of('boxes_a', boxes_a), _BoxArrays.of('boxes_b', boxes_b)
    ia, ib = np.meshgrid(np.arange(len(boxes_a)), np.arange(len(boxes_b)), indexing='ij')
    overlap = _pair_overlaps(a, ia.ravel(), b, ib.ravel(), top_down=top_down)
    return overlap.reshape(len(boxes_a), len(boxes_b))


def cuboid_iou_matrix(boxes_a: Sequence[Cuboid], boxes_b: Sequence[Cuboid]) -> np.ndarray:
    """(Na, Nb) 3D IoU of every pair of boxes (category and score ignored)."""
    overlap = cuboid_overlap_volume_matrix(boxes_a, boxes_b)
    vol_a, vol_b = cuboid_volumes(boxes_a), cuboid_volumes(boxes_b)
    return _iou_from_overlap(overlap, vol_a[:, None], vol_b[None, :])


def box_array_iou_matrix(
    centers_a_m: np.ndarray,
    sizes_a_m: np.ndarray,
    yaws_a_rad: np.ndarray,
    centers_b_m: np.ndarray,
    sizes_b_m: np.ndarray,
    yaws_b_rad: np.ndarray,
) -> np.ndarray:
    """(Na, Nb) 3D IoU of boxes given as arrays: (N, 3) centres, (N, 3) sizes, (N,) yaws
    (same conventions as :class:`Cuboid`, no per-box objects; for many sliding windows)."""
    sides = []
    for name, center, size, yaw in (
        ('a', centers_a_m, sizes_a_m, yaws_a_rad),
        ('b', centers_b_m, sizes_b_m, yaws_b_rad),
    ):
        center = np.asarray(center, np.float64)
        n = len(center)
        size = np.broadcast_to(np.asarray(size, np.float64), (n, 3))
        yaw = np.broadcast_to(np.asarray(yaw, np.float64), (n,))
        if center.shape != (n, 3) or not np.all(size > 0):
            raise InputError(
                f'boxes {name}: expected (N, 3) centres and positive sizes, got {center.shape}'
            )
        sides.append(_BoxArrays.from_arrays(center, size, yaw))
    a, b = sides
    ia, ib = np.meshgrid(np.arange(len(a.volume)), np.arange(len(b.volume)), indexing='ij')
    overlap = _pair_overlaps(a, ia.ravel(), b, ib.ravel()).reshape(ia.shape)
    return _iou_from_overlap(overlap, a.volume[:, None], b.volume[None, :])


def greedy_nms_box_arrays(
    centers_m: np.ndarray,
    sizes_m: np.ndarray,
    yaws_rad: np.ndarray,
    *,
    iou_threshold: float,
    limit: int,
) -> list[int]:
    """The first ``limit`` indices greedy NMS keeps of boxes given as arrays ((N, 3) centres,
    (N, 3) sizes, (N,) yaws), already sorted by descending score: only the IoUs of kept boxes
    with the later live boxes are computed (compiled; cheap when ``limit`` is small)."""
    n = len(centers_m)
    if n == 0 or limit <= 0:
        return []
    boxes = _BoxArrays.from_arrays(
        np.asarray(centers_m, np.float64),
        np.broadcast_to(np.asarray(sizes_m, np.float64), (n, 3)),
        np.broadcast_to(np.asarray(yaws_rad, np.float64), (n,)),
    )
    kept = greedy_nms_kernel(
        boxes.corners_xy, boxes.z_min, boxes.z_max, boxes.volume, boxes.center_xy,
        boxes.radius, float(iou_threshold), int(limit),
    )  # fmt: skip
    return [int(k) for k in kept]


def cuboid_overlap_volume(a: Cuboid, b: Cuboid) -> float:
    """Overlap volume of two boxes in m³."""
    return float(cuboid_overlap_volume_matrix([a], [b])[0, 0])


def cuboid_iou_3d(a: Cuboid, b: Cuboid) -> float:
    """3D IoU of two boxes, in [0, 1]."""
    return float(cuboid_iou_matrix([a], [b])[0, 0])


def nms_3d(
    boxes: Sequence[Cuboid], scores: np.ndarray | None = None, *, iou_threshold: float
) -> np.ndarray:
    """Greedy non-maximum suppression: from the highest score down, keep a box and drop every
    lower-scored box whose IoU with it exceeds ``iou_threshold``.

    Args:
        boxes: N cuboids.
        scores: (N,) confidences; None uses ``Cuboid.score``. Ties keep the input order.
        iou_threshold: suppression threshold in [0, 1] (strict ``>``).

    Returns:
        (K,) int64 indices into ``boxes`` of the kept boxes, highest score first.
    """
    if not 0.0 <= iou_threshold <= 1.0:
        raise InputError(f'iou_threshold: expected a value in [0, 1], got {iou_threshold}')
    arrays = _BoxArrays.of('boxes', boxes)
    n = len(boxes)
    if scores is None:
        scores = np.array([b.score for b in boxes], dtype=np.float64)
    scores = np.asarray(scores, dtype=np.float64)
    if scores.shape != (n,):
        raise ShapeError(f'scores: expected shape ({n},), got {scores.shape}')
    if not np.all(np.isfinite(scores)):
        raise InputError('scores: expected finite values')
    neighbours, starts = _overlapping_pairs(arrays, iou_threshold)
    alive = np.ones(n, dtype=bool)
    kept: list[int] = []
    for idx in np.argsort(-scores, kind='stable'):
        if alive[idx]:
            kept.append(int(idx))
            alive[neighbours[starts[idx] : starts[idx + 1]]] = False
    return np.array(kept, dtype=np.int64)


def _overlapping_pairs(boxes: _BoxArrays, iou_threshold: float) -> tuple[np.ndarray, np.ndarray]:
    """Boxes whose IoU exceeds the threshold, as adjacency lists: the neighbours of box i are
    ``neighbours[starts[i]:starts[i + 1]]``."""
    n = boxes.volume.shape[0]
    rows_per_block = max(1, _PAIRS_PER_BATCH // max(n, 1))
    first, second = [], []
    for lo in range(0, n, rows_per_block):
        rows = np.arange(lo, min(lo + rows_per_block, n))
        ia, ib = np.meshgrid(rows, np.arange(n), indexing='ij')
        upper = ib > ia
        ia, ib = ia[upper], ib[upper]
        iou = _iou_from_overlap(
            _pair_overlaps(boxes, ia, boxes, ib), boxes.volume[ia], boxes.volume[ib]
        )
        hit = iou > iou_threshold
        first.append(ia[hit])
        second.append(ib[hit])
    src = np.concatenate([np.zeros(0, dtype=np.int64), *first, *second])
    dst = np.concatenate([np.zeros(0, dtype=np.int64), *second, *first])
    order = np.argsort(src, kind='stable')
    starts = np.searchsorted(src[order], np.arange(n + 1))
    return dst[order], starts
