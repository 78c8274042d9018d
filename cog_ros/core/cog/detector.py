"""First-stage COG cuboid detector of one category: S-SVM training and detection (Sec. 3.2.2).

Training: one S-SVM example per ground-truth instance of the category. Instead of removing the
points of the image's other instances (thesis), hypotheses that overlap another instance of the
category more than this one (IoU) are left out of this example's hypothesis set, so a correct
detection of a neighbour is never a violated constraint. The ground truth itself is in the set
(Δ = 0), so the hinge terms are >= 0. The loss Δ of every window is computed once per example
(it does not depend on w); only windows whose footprint circle meets the GT's get a polygon IoU,
all others have Δ = 1.

Detection: score every floor-standing window of every (yaw, size) grid with ``w · φ``, keep the
best ``pre_nms`` overall, then greedy 3D NMS (as ``nms_3d``, stopping at ``max_detections``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from cog_ros.core.cog.descriptor import cuboid_features
from cog_ros.core.cog.hypotheses import (
    HypothesisParams,
    SizeTemplates,
    WindowGrid,
    scene_floor_z,
    window_grids,
)
from cog_ros.core.cog.params import CogParams
from cog_ros.core.cog.scene_features import SceneFeatures, prepare_sunrgbd_scene
from cog_ros.core.cog.ssvm import SsvmExample, SsvmResult, cuboid_loss, train_ssvm
from cog_ros.core.datasets.sunrgbd import SunRgbdFrame
from cog_ros.core.errors import InputError
from cog_ros.core.metrics.sunrgbd import cuboid_iou_matrix, normalize_category
from cog_ros.core.scene3d import Cuboid


@dataclass(frozen=True, slots=True, eq=False)
class CogModel:
    """A trained first-stage detector of one category.

    Attributes:
        category: normalised category name.
        w: (D,) float64 weights (D = ``params.descriptor_dim``).
        templates: the window sizes.
        params: feature tunables the model was trained with.
        hypothesis_params: window placement tunables.
        metadata: JSON-serialisable training description (data, date, gaps, metrics).
    """

    category: str
    w: np.ndarray
    templates: SizeTemplates
    params: CogParams = CogParams()
    hypothesis_params: HypothesisParams = HypothesisParams()
    metadata: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        w = np.array(self.w, dtype=np.float64).reshape(-1)
        if w.shape != (self.params.descriptor_dim,):
            raise InputError(
                f'w: expected {self.params.descriptor_dim} weights (cells_per_axis '
                f'{self.params.cells_per_axis}), got {w.shape[0]}'
            )
        if not np.all(np.isfinite(w)):
            raise InputError('w: expected finite weights')
        w.setflags(write=False)
        object.__setattr__(self, 'w', w)
        object.__setattr__(self, 'category', normalize_category(self.category))

    @property
    def feature_dim(self) -> int:
        return self.params.descriptor_dim


@dataclass(frozen=True, slots=True, eq=False)
class AnnotatedScene:
    """A prepared training image: features, its GT boxes (any categories), its floor height."""

    scene: SceneFeatures
    boxes: tuple[Cuboid, ...]
    floor_z_m: float


def annotate_frame(
    frame: SunRgbdFrame,
    *,
    params: CogParams = CogParams(),
    hypothesis_params: HypothesisParams = HypothesisParams(),
    rng: np.random.Generator | None = None,
    use_layout_floor: bool = True,
) -> AnnotatedScene:
    """Prepare a SUN RGB-D frame (floor from its layout when known)."""
    scene = prepare_sunrgbd_scene(frame, params=params, rng=rng)
    layout_z = frame.layout.floor_z_m if use_layout_floor and frame.layout is not None else None
    floor = scene_floor_z(
        scene, layout_floor_z_m=layout_z, quantile=hypothesis_params.floor_quantile
    )
    return AnnotatedScene(scene, tuple(frame.objects), floor)


def _near_windows(grid: WindowGrid, box: Cuboid, floor_z_m: float) -> np.ndarray:
    """Indices of the windows whose footprint circle and z range meet ``box``'s."""
    reach = (math.hypot(*grid.size_m[:2]) + math.hypot(*box.size_m[:2])) / 2
    gap = np.hypot(*(grid.centers_m[:, :2] - box.center_m[:2]).T)
    z_ok = floor_z_m < box.z_max_m and floor_z_m + grid.size_m[2] > box.z_min_m
    return np.flatnonzero(gap < reach) if z_ok else np.zeros(0, np.int64)


def _instance_oracle(
    grids: list[WindowGrid],
    truth: Cuboid,
    others: list[Cuboid],
    phi_true: np.ndarray,
    floor_z_m: float,
    params: CogParams,
) -> Callable[[np.ndarray], tuple[np.ndarray, float]]:
    losses, allowed = [], []
    for grid in grids:
        loss = np.ones(len(grid))
        ok = np.ones(len(grid), bool)
        near = _near_windows(grid, truth, floor_z_m)
        if len(near):
            boxes = grid.cuboids(near)
            loss[near] = cuboid_loss(truth, boxes)
            if others:
                own = cuboid_iou_matrix(boxes, [truth])[:, 0]
                ok[near] = cuboid_iou_matrix(boxes, others).max(axis=1) <= own
        for other in others:  # windows on a neighbour but not near this instance
            far = np.setdiff1d(_near_windows(grid, other, floor_z_m), near)
            if len(far):
                ok[far] &= cuboid_iou_matrix(grid.cuboids(far), [other])[:, 0] <= 0
        losses.append(loss)
        allowed.append(ok)

    def oracle(w: np.ndarray) -> tuple[np.ndarray, float]:
        best_value, best = float(w @ phi_true), None  # the ground truth: Δ = 0
        for g, grid in enumerate(grids):
            if not len(grid):
                continue
            value = np.where(allowed[g], grid.scores(w, params=params) + losses[g], -np.inf)
            k = int(np.argmax(value))
            if value[k] > best_value:
                best_value, best = float(value[k]), (g, k)
        if best is None:
            return phi_true, 0.0
        g, k = best
        return grids[g].features(np.array([k]), params=params)[0], float(losses[g][k])

    return oracle


def build_examples(
    scenes: Sequence[AnnotatedScene],
    category: str,
    templates: SizeTemplates,
    *,
    params: CogParams = CogParams(),
    hypothesis_params: HypothesisParams = HypothesisParams(),
    on_scene: Callable[[int], None] | None = None,
) -> list[SsvmExample]:
    """One S-SVM example per GT instance of ``category`` in ``scenes`` (module docstring)."""
    category = normalize_category(category)
    examples = []
    for s, item in enumerate(scenes):
        boxes = [b for b in item.boxes if normalize_category(b.category) == category]
        if boxes:
            grids = list(
                window_grids(
                    item.scene,
                    templates,
                    item.floor_z_m,
                    params=params,
                    hypothesis_params=hypothesis_params,
                )
            )
            phis = cuboid_features(item.scene, boxes, params=params).astype(np.float64)
            for i, truth in enumerate(boxes):
                others = boxes[:i] + boxes[i + 1 :]
                oracle = _instance_oracle(grids, truth, others, phis[i], item.floor_z_m, params)
                examples.append(SsvmExample(phis[i], oracle))
        if on_scene is not None:
            on_scene(s)
    return examples


def train_cog_model(
    scenes: Sequence[AnnotatedScene],
    category: str,
    *,
    templates: SizeTemplates | None = None,
    params: CogParams = CogParams(),
    hypothesis_params: HypothesisParams = HypothesisParams(),
    lam: float = 1e-2,
    max_epochs: int = 10,
    gap_tolerance: float = 1e-3,
    rng: np.random.Generator,
    on_scene: Callable[[int], None] | None = None,
    on_epoch: Callable[[int, float], None] | None = None,
) -> tuple[CogModel, SsvmResult]:
    """Train the detector of ``category`` (templates: default quantiles of its GT boxes)."""
    category = normalize_category(category)
    boxes = [b for s in scenes for b in s.boxes if normalize_category(b.category) == category]
    if not boxes:
        raise InputError(f'scenes: expected at least one {category!r} box, got none')
    if templates is None:
        templates = SizeTemplates.from_boxes(category, boxes)
    examples = build_examples(
        scenes,
        category,
        templates,
        params=params,
        hypothesis_params=hypothesis_params,
        on_scene=on_scene,
    )
    result = train_ssvm(
        examples,
        lam=lam,
        max_epochs=max_epochs,
        rng=rng,
        gap_tolerance=gap_tolerance,
        on_epoch=on_epoch,
    )
    metadata = {
        'lam': lam,
        'examples': len(examples),
        'images': sum(
            any(normalize_category(b.category) == category for b in s.boxes) for s in scenes
        ),
        'epochs': result.epochs,
        'duality_gaps': result.duality_gaps.tolist(),
        'converged': result.converged,
    }
    model = CogModel(category, result.w, templates, params, hypothesis_params, metadata)
    return model, result


def greedy_nms(boxes: Sequence[Cuboid], *, iou_threshold: float, limit: int) -> list[int]:
    """The first ``limit`` indices :func:`nms_3d` keeps for ``boxes`` sorted by descending
    score, computing only the IoUs of kept boxes (cheap when ``limit`` << len(boxes))."""
    alive = np.ones(len(boxes), bool)
    kept: list[int] = []
    while len(kept) < limit:
        rest = np.flatnonzero(alive)
        if not len(rest):
            break
        best = int(rest[0])
        kept.append(best)
        alive[best] = False
        others = rest[1:]
        if len(others):
            iou = cuboid_iou_matrix([boxes[best]], [boxes[i] for i in others])[0]
            alive[others[iou > iou_threshold]] = False
    return kept


def detect_cuboids(
    scene: SceneFeatures,
    model: CogModel,
    *,
    floor_z_m: float | None = None,
    max_detections: int = 20,
    nms_iou: float = 0.25,
    score_threshold: float = -math.inf,
    pre_nms: int = 500,
) -> list[Cuboid]:
    """Detections of ``model.category``, highest score first (``Cuboid.score = w · φ``).

    ``floor_z_m`` None: a low quantile of the point heights. ``pre_nms``: best windows kept
    for the NMS.
    """
    if max_detections < 0 or pre_nms < 1:
        raise InputError(
            f'expected max_detections >= 0, pre_nms >= 1, got {max_detections}, {pre_nms}'
        )
    if floor_z_m is None:
        floor_z_m = scene_floor_z(scene, quantile=model.hypothesis_params.floor_quantile)
    scores, grid_of, index = [], [], []
    grids = list(
        window_grids(
            scene,
            model.templates,
            floor_z_m,
            params=model.params,
            hypothesis_params=model.hypothesis_params,
        )
    )
    for g, grid in enumerate(grids):
        s = grid.scores(model.w, params=model.params)
        keep = np.flatnonzero(s > score_threshold)
        if len(keep) > pre_nms:
            keep = keep[np.argpartition(-s[keep], pre_nms - 1)[:pre_nms]]
        scores.append(s[keep])
        grid_of.append(np.full(len(keep), g))
        index.append(keep)
    if not scores or max_detections == 0:
        return []
    all_scores = np.concatenate(scores)
    all_grid, all_index = np.concatenate(grid_of), np.concatenate(index)
    top = np.argsort(-all_scores, kind='stable')[:pre_nms]
    boxes = [
        Cuboid(
            model.category,
            grids[all_grid[t]].centers_m[all_index[t]],
            grids[all_grid[t]].size_m,
            grids[all_grid[t]].yaw_rad,
            float(all_scores[t]),
        )
        for t in top
    ]
    if not boxes:
        return []
    return [boxes[k] for k in greedy_nms(boxes, iou_threshold=nms_iou, limit=max_detections)]


def detect_in_frame(
    frame: SunRgbdFrame,
    models: Sequence[CogModel],
    *,
    rng: np.random.Generator | None = None,
    use_layout_floor: bool = True,
    **detect_kwargs: Any,
) -> list[Cuboid]:
    """Detections of every model in one SUN RGB-D frame (features prepared once per distinct
    ``CogParams``); ``detect_kwargs`` go to :func:`detect_cuboids`."""
    prepared: dict[CogParams, AnnotatedScene] = {}
    out: list[Cuboid] = []
    for model in models:
        if model.params not in prepared:
            prepared[model.params] = annotate_frame(
                frame,
                params=model.params,
                hypothesis_params=model.hypothesis_params,
                rng=rng,
                use_layout_floor=use_layout_floor,
            )
        item = prepared[model.params]
        out.extend(detect_cuboids(item.scene, model, floor_z_m=item.floor_z_m, **detect_kwargs))
    return out
