"""SUN RGB-D 3D detection and total-scene-understanding metrics, as the MATLAB toolbox.

Average precision follows ``computePRCurveTightBB.m`` + ``get_average_precision.m``:

* per category, the detections of all images are sorted by confidence (stable, descending);
* each detection's best match is the same-image, same-category GT box of maximal 3D IoU
  (over *all* such GT boxes, matched or not); it is a candidate TP if that IoU is ``>=
  iou_threshold`` (``strict=True``: ``>``, as VoteNet's ``eval_det.py``) and positive;
* each GT box goes to its first (highest-scoring) candidate; every other detection is a FP,
  so duplicates and detections on images without GT are FPs;
* ``recall = cumsum(tp) / #GT``, ``precision = cumsum(tp) / (cumsum(tp) + cumsum(fp))``; AP is
  the area under the right-max precision envelope with sentinels ``recall = [0, r, 1]``,
  ``precision = [0, p, 0]`` (VOC2010+ "all points"). A category without GT has AP NaN and is
  left out of the mAP. The toolbox's "difficult" flags are not supported (SUN RGB-D has none).

Total scene understanding follows ``eval_holisticScencePR.m``: class-agnostic greedy 1-to-1
matching by global maximum IoU, then at threshold t (strict ``>`` as the toolbox) with ``M_t``
the matched pairs above t: ``Pg = |M_t| / #pred``, ``Rg = |M_t| / #GT``, ``Rr = #same-class
pairs in M_t / #GT`` and ``Pr = #same-class pairs in M_t / #pred`` (0 when a count is 0).

Category names are compared after :func:`normalize_category` ('Night Stand' -> 'night_stand').
Per-image inputs are either equal-length sequences (image i of both) or mappings from an image
id to its boxes (a missing id has no boxes).
"""

from __future__ import annotations

from collections.abc import Hashable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from cog_ros.core.errors import InputError
from cog_ros.core.geometry.cuboid_overlap import (
    cuboid_iou_3d,
    cuboid_iou_matrix,
    cuboid_overlap_volume,
    cuboid_overlap_volume_matrix,
    nms_3d,
)
from cog_ros.core.scene3d import Cuboid

SUNRGBD_10_CLASSES: tuple[str, ...] = (
    'bed', 'table', 'sofa', 'chair', 'toilet', 'desk', 'dresser', 'night_stand', 'bookshelf',
    'bathtub',
)  # fmt: skip
SUNRGBD_19_CLASSES: tuple[str, ...] = (
    'bathtub', 'bed', 'bookshelf', 'box', 'chair', 'counter', 'desk', 'door', 'dresser',
    'garbage_bin', 'lamp', 'monitor', 'night_stand', 'pillow', 'sink', 'sofa', 'table', 'tv',
    'toilet',
)  # fmt: skip

# MATLAB's eps: the toolbox never assigns a GT box whose IoU is below it.
_MIN_MATCH_IOU = float(np.finfo(np.float64).eps)

BoxesPerImage = Sequence[Sequence[Cuboid]] | Mapping[Hashable, Sequence[Cuboid]]

__all__ = [
    'SUNRGBD_10_CLASSES',
    'SUNRGBD_19_CLASSES',
    'APResult',
    'average_precision',
    'cuboid_iou_3d',
    'cuboid_iou_matrix',
    'cuboid_overlap_volume',
    'cuboid_overlap_volume_matrix',
    'greedy_iou_matching',
    'mean_average_precision',
    'mean_scene_understanding_metrics',
    'nms_3d',
    'normalize_category',
    'scene_understanding_metrics',
    'voc_average_precision',
]


def normalize_category(name: str) -> str:
    """SUN RGB-D class name in canonical form: lower case, whitespace runs as one '_'."""
    return '_'.join(name.strip().lower().split())


def _check_threshold(iou_threshold: float) -> None:
    if not 0.0 <= iou_threshold <= 1.0:
        raise InputError(f'iou_threshold: expected a value in [0, 1], got {iou_threshold}')


def _paired_images(
    detections: BoxesPerImage, ground_truth: BoxesPerImage
) -> list[tuple[Hashable, Sequence[Cuboid], Sequence[Cuboid]]]:
    """(image id, detections, ground truth) per image, GT images first."""
    if isinstance(detections, Mapping) and isinstance(ground_truth, Mapping):
        ids = list(ground_truth) + [k for k in detections if k not in ground_truth]
        return [(k, detections.get(k, ()), ground_truth.get(k, ())) for k in ids]
    if isinstance(detections, Mapping) or isinstance(ground_truth, Mapping):
        raise InputError(
            'expected detections and ground truth both as sequences or both as '
            f'mappings, got {type(detections).__name__} and '
            f'{type(ground_truth).__name__}'
        )
    if len(detections) != len(ground_truth):
        raise InputError(
            f'expected one detection list per GT image ({len(ground_truth)}), '
            f'got {len(detections)}'
        )
    return [(i, d, g) for i, (d, g) in enumerate(zip(detections, ground_truth))]


def voc_average_precision(precision: np.ndarray, recall: np.ndarray) -> float:
    """Area under the right-max precision envelope (``get_average_precision.m``).

    Args:
        precision: (D,) precision after each detection, by descending confidence.
        recall: (D,) recall after each detection (non-decreasing).
    """
    precision = np.asarray(precision, dtype=np.float64).reshape(-1)
    recall = np.asarray(recall, dtype=np.float64).reshape(-1)
    if precision.shape != recall.shape:
        raise InputError(
            f'precision and recall: expected equal lengths, got {precision.size} and {recall.size}'
        )
    mrec = np.concatenate([[0.0], recall, [1.0]])
    mpre = np.concatenate([[0.0], precision, [0.0]])
    envelope = np.maximum.accumulate(mpre[::-1])[::-1]
    step = np.flatnonzero(mrec[1:] != mrec[:-1]) + 1
    return float(np.sum((mrec[step] - mrec[step - 1]) * envelope[step]))


@dataclass(frozen=True, slots=True, eq=False)
class APResult:
    """Average precision of one category; per-detection arrays by descending confidence.

    Attributes:
        category: normalised category name.
        ap: average precision in [0, 1]; NaN without GT boxes.
        precision: (D,) precision after each detection.
        recall: (D,) recall after each detection (NaN without GT boxes).
        scores: (D,) detection confidences, descending.
        is_tp: (D,) whether each detection is a true positive.
        image_ids: D image ids (sequence positions or mapping keys) of the detections.
        box_indices: (D,) index of each detection in its image's detection list.
        num_gt: number of GT boxes of the category.
    """

    category: str
    ap: float
    precision: np.ndarray
    recall: np.ndarray
    scores: np.ndarray
    is_tp: np.ndarray
    image_ids: tuple[Hashable, ...]
    box_indices: np.ndarray
    num_gt: int


def average_precision(
    detections_per_image: BoxesPerImage,
    ground_truth_per_image: BoxesPerImage,
    *,
    category: str,
    iou_threshold: float = 0.25,
    strict: bool = False,
) -> APResult:
    """SUN RGB-D toolbox AP of one category (rules in the module docstring).

    Args:
        detections_per_image: detected cuboids per image (``Cuboid.score`` = confidence);
            other categories are ignored.
        ground_truth_per_image: GT cuboids per image.
        category: class name (normalised before comparison).
        iou_threshold: 3D IoU a match needs.
        strict: require IoU > threshold (VoteNet) instead of >= (toolbox).
    """
    _check_threshold(iou_threshold)
    category = normalize_category(category)
    scores, ids, box_idx, best_iou, best_gt = [], [], [], [], []
    num_gt = 0
    for image_id, dets, gts in _paired_images(detections_per_image, ground_truth_per_image):
        det_idx = [i for i, d in enumerate(dets) if normalize_category(d.category) == category]
        gt_boxes = [g for g in gts if normalize_category(g.category) == category]
        if det_idx and gt_boxes:
            iou = cuboid_iou_matrix([dets[i] for i in det_idx], gt_boxes)
            best_iou.append(iou.max(axis=1))
            best_gt.append(num_gt + iou.argmax(axis=1))
        elif det_idx:
            best_iou.append(np.zeros(len(det_idx)))
            best_gt.append(np.full(len(det_idx), -1))
        scores.extend(float(dets[i].score) for i in det_idx)
        ids.extend([image_id] * len(det_idx))
        box_idx.extend(det_idx)
        num_gt += len(gt_boxes)
    scores_arr = np.array(scores, dtype=np.float64)
    order = np.argsort(-scores_arr, kind='stable')
    iou_sorted = np.concatenate([np.zeros(0), *best_iou])[order]
    gt_sorted = np.concatenate([np.zeros(0, dtype=np.int64), *best_gt])[order]
    passes = iou_sorted > iou_threshold if strict else iou_sorted >= iou_threshold
    candidate = passes & (iou_sorted >= _MIN_MATCH_IOU)
    is_tp = np.zeros(order.size, dtype=bool)
    cand_idx = np.flatnonzero(candidate)
    _, first = np.unique(gt_sorted[cand_idx], return_index=True)
    is_tp[cand_idx[first]] = True
    tp = np.cumsum(is_tp, dtype=np.float64)
    precision = tp / np.arange(1, order.size + 1, dtype=np.float64)
    if num_gt > 0:
        recall = tp / num_gt
        ap = voc_average_precision(precision, recall)
    else:
        recall, ap = np.full(order.size, np.nan), float('nan')
    return APResult(
        category=category,
        ap=ap,
        precision=precision,
        recall=recall,
        scores=scores_arr[order],
        is_tp=is_tp,
        image_ids=tuple(ids[i] for i in order),
        box_indices=np.array(box_idx, dtype=np.int64).reshape(-1)[order],
        num_gt=num_gt,
    )


def mean_average_precision(
    detections_per_image: BoxesPerImage,
    ground_truth_per_image: BoxesPerImage,
    *,
    categories: Sequence[str] = SUNRGBD_10_CLASSES,
    iou_threshold: float = 0.25,
    strict: bool = False,
) -> dict[str, float]:
    """AP per (normalised) category plus ``'mAP'``, their mean over categories with GT boxes
    (NaN if none has any)."""
    out: dict[str, float] = {}
    for name in categories:
        result = average_precision(
            detections_per_image,
            ground_truth_per_image,
            category=name,
            iou_threshold=iou_threshold,
            strict=strict,
        )
        out[result.category] = result.ap
    scored = [ap for ap in out.values() if not np.isnan(ap)]
    out['mAP'] = float(np.mean(scored)) if scored else float('nan')
    return out


def greedy_iou_matching(iou: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """1-to-1 matching by repeatedly taking the globally largest positive entry of a
    (P, G) IoU matrix (ties: first in column-major order, as MATLAB's ``max``).

    Returns:
        (M, 2) int64 (row, column) pairs in the order taken, and their (M,) IoUs.
    """
    work = np.array(iou, dtype=np.float64)
    if work.ndim != 2:
        raise InputError(f'iou: expected a 2-D matrix, got shape {work.shape}')
    pairs, values = [], []
    while work.size and work.max() > 0:
        flat = int(np.argmax(work.T))
        col, row = divmod(flat, work.shape[0])
        pairs.append((row, col))
        values.append(work[row, col])
        work[row, :] = 0.0
        work[:, col] = 0.0
    return np.array(pairs, dtype=np.int64).reshape(-1, 2), np.array(values, dtype=np.float64)


def scene_understanding_metrics(
    pred: Sequence[Cuboid],
    gt: Sequence[Cuboid],
    *,
    iou_threshold: float = 0.25,
    strict: bool = True,
    categories: Sequence[str] | None = None,
) -> dict[str, float]:
    """Total scene understanding scores of one image (``eval_holisticScencePR.m``).

    Args:
        pred: predicted cuboids.
        gt: GT cuboids.
        iou_threshold: a matched pair counts if its IoU passes this.
        strict: IoU > threshold (toolbox) instead of >=.
        categories: when given, a pair is same-class only if its GT class is in this list
            (the toolbox passes its 19-class list); None compares names only.

    Returns:
        ``Pg``, ``Rg``, ``Rr``, ``Pr`` in [0, 1] and the counts ``num_pred``, ``num_gt``,
        ``num_matched`` (|M_t|), ``num_same_class``.
    """
    _check_threshold(iou_threshold)
    allowed = None if categories is None else {normalize_category(c) for c in categories}
    pairs, ious = greedy_iou_matching(cuboid_iou_matrix(pred, gt))
    passes = ious > iou_threshold if strict else ious >= iou_threshold
    same_class = 0
    for p, g in pairs[passes]:
        gt_class = normalize_category(gt[g].category)
        if normalize_category(pred[p].category) == gt_class and (
            allowed is None or gt_class in allowed
        ):
            same_class += 1
    matched = int(passes.sum())
    n_pred, n_gt = len(pred), len(gt)
    return {
        'Pg': matched / n_pred if n_pred else 0.0,
        'Rg': matched / n_gt if n_gt else 0.0,
        'Rr': same_class / n_gt if n_gt else 0.0,
        'Pr': same_class / n_pred if n_pred else 0.0,
        'num_pred': float(n_pred),
        'num_gt': float(n_gt),
        'num_matched': float(matched),
        'num_same_class': float(same_class),
    }


def mean_scene_understanding_metrics(
    pred_per_image: BoxesPerImage,
    gt_per_image: BoxesPerImage,
    *,
    iou_threshold: float = 0.25,
    strict: bool = True,
    categories: Sequence[str] | None = None,
) -> dict[str, float]:
    """:func:`scene_understanding_metrics` averaged over images (Pg, Rg, Rr, Pr), counts
    summed; NaN scores and zero counts for no images."""
    per_image = [
        scene_understanding_metrics(
            p, g, iou_threshold=iou_threshold, strict=strict, categories=categories
        )
        for _, p, g in _paired_images(pred_per_image, gt_per_image)
    ]
    out: dict[str, float] = {}
    for key in ('Pg', 'Rg', 'Rr', 'Pr'):
        out[key] = float(np.mean([m[key] for m in per_image])) if per_image else float('nan')
    for key in ('num_pred', 'num_gt', 'num_matched', 'num_same_class'):
        out[key] = float(sum(m[key] for m in per_image))
    return out
