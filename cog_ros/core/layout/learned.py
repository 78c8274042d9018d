"""The learned Manhattan-voxel layout: S-SVM training over hypotheses, the model, prediction.

Thesis Sec. 3.2.2: the S-SVM of Eq. 3.1 over the layout hypotheses of a frame
(:mod:`cog_ros.core.layout.hypotheses`) with Manhattan-voxel features
(:mod:`cog_ros.core.layout.manhattan_voxels`). The training target of a frame is its hypothesis
with the largest free-space IoU to the annotated room (annotations need not be Manhattan);
the loss of hypothesis k is ``1 - IoU_fs(k, target) / 100`` (orientation is identifiable modulo
90°: the same box at θ and θ + 90° has loss 0). The solver is the detector's n-slack working-set
S-SVM (:class:`cog_ros.core.cog.working_set.WorkingSetSsvm`): each round is an exact
loss-augmented pass over every hypothesis of every frame (the true duality gap; scores by
:func:`~cog_ros.core.layout.manhattan_scores.manhattan_voxel_scores`, features only for the
target and the mined hypotheses), whose most
violating hypotheses join the working sets, then BCFW epochs. A training example keeps only its
subsampled points + normals, its hypotheses and their losses (about 1 MB), never the frame.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from cog_ros.core.camera import PinholeCamera
from cog_ros.core.cog.training import OrderedMap
from cog_ros.core.cog.working_set import WorkingSetSsvm
from cog_ros.core.config import param, to_flat
from cog_ros.core.errors import InputError
from cog_ros.core.layout.hypotheses import (
    LayoutHypotheses,
    LayoutHypothesisParams,
    enumerate_layouts,
    hypothesis_free_space_ious,
    orientation_axes,
)
from cog_ros.core.layout.manhattan_scores import manhattan_voxel_scores
from cog_ros.core.layout.manhattan_voxels import (
    FEATURE_DIM,
    LayoutPoints,
    ManhattanVoxelParams,
    layout_points,
    manhattan_voxel_features,
)
from cog_ros.core.layout.object_layout import (
    ObjectContext,
    object_feature_dim,
    object_layout_features,
)
from cog_ros.core.layout.visibility import (
    VISIBILITY_DIM,
    observed_free_voxels,
    visibility_features,
)
from cog_ros.core.metrics.layout import FreeSpaceParams, visible_voxels
from cog_ros.core.scene3d import Cuboid, RoomLayout


@dataclass(frozen=True, slots=True)
class LayoutTrainingParams:
    lam: float = param(1e-3, 'S-SVM regulariser lambda = 1 / C', (1e-9, 1e6))
    rounds: int = param(4, 'mining passes (the last one only measures)', (1, 1000))
    epochs_per_round: int = param(8, 'BCFW epochs over the working sets per round', (1, 10000))
    steps_per_visit: int = param(3, 'BCFW steps on one working set per visit', (1, 100))
    top_k: int = param(8, 'most violating hypotheses added per frame and pass', (1, 1000))
    max_constraints: int = param(24, 'working-set size per frame', (2, 10000))


@dataclass(frozen=True, slots=True, eq=False)
class LayoutExample:
    """One training frame, compact: points, hypotheses, each hypothesis' loss, the target."""

    name: str
    points: LayoutPoints
    hyps: LayoutHypotheses
    loss: np.ndarray  # (K,) in [0, 1]
    target: int
    target_iou: float  # the target's free-space IoU to the annotation (percent)
    visibility: np.ndarray  # (K, 8) visibility features, or (K, 0) without them
    behind_camera_m: float = 0.0  # how far the annotated room reaches behind the camera
    # Second stage (thesis 3.5.2): the frame's best detected boxes and the first-stage scores.
    objects: ObjectContext | None = None
    first_scores: np.ndarray | None = None  # (K,)
    room_height_m: float = 0.0  # the annotated room's floor-to-ceiling height


def room_behind_camera_m(room: RoomLayout, yaw_rad: float) -> float:
    """How far ``room`` extends behind the camera (the origin) along the forward axis of the
    orientation ``yaw_rad`` (0 when it does not reach behind it)."""
    _, forward = orientation_axes(yaw_rad)
    return max(0.0, -float(np.min(room.floor_polygon_xy_m @ forward)))


def layout_feature_dim(params: ManhattanVoxelParams) -> int:
    """Length of a hypothesis' feature vector: the Manhattan voxels (+ the visibility ones)."""
    return FEATURE_DIM + (VISIBILITY_DIM if params.visibility else 0)


def _visibility(
    hyps: LayoutHypotheses, depth_m: np.ndarray, camera: PinholeCamera,
    r_upright_optical: np.ndarray, params: ManhattanVoxelParams,
) -> np.ndarray:  # fmt: skip
    if not params.visibility:
        return np.zeros((len(hyps), 0), np.float32)
    return visibility_features(hyps, observed_free_voxels(depth_m, camera, r_upright_optical))


def layout_scores_of(
    points: LayoutPoints, hyps: LayoutHypotheses, visibility: np.ndarray, w: np.ndarray,
    params: ManhattanVoxelParams,
) -> np.ndarray:  # fmt: skip
    """(K,) ``w · φ`` of every hypothesis (Manhattan voxels + visibility)."""
    scores = manhattan_voxel_scores(points, hyps, w[:FEATURE_DIM], params=params)
    dim = layout_feature_dim(params)
    return scores + visibility.astype(np.float64) @ w[FEATURE_DIM:dim]


def example_scores(example: LayoutExample, w: np.ndarray, params: ManhattanVoxelParams):
    """(K,) scores of an example's hypotheses, with the object-layout features when it has
    them (``w`` then also holds their weights, after the first stage's)."""
    dim = layout_feature_dim(params)
    scores = layout_scores_of(example.points, example.hyps, example.visibility, w, params)
    if example.objects is None:
        return scores
    assert example.first_scores is not None
    psi = object_layout_features(example.hyps, example.first_scores, example.objects)
    return scores + psi @ w[dim:]


def example_features(
    example: LayoutExample, rows: np.ndarray, params: ManhattanVoxelParams
) -> np.ndarray:
    """(len(rows), D) features of an example's hypotheses ``rows`` (as :func:`example_scores`)."""
    phi = layout_features_of(example.points, example.hyps, example.visibility, rows, params)
    if example.objects is None:
        return phi
    assert example.first_scores is not None
    psi = object_layout_features(example.hyps, example.first_scores, example.objects, rows)
    return np.concatenate([phi, psi.astype(np.float32)], axis=1)


def layout_features_of(
    points: LayoutPoints, hyps: LayoutHypotheses, visibility: np.ndarray, rows: np.ndarray,
    params: ManhattanVoxelParams,
) -> np.ndarray:  # fmt: skip
    """(len(rows), D) float32 features of the hypotheses ``rows``."""
    phi = manhattan_voxel_features(points, hyps, params=params, rows=rows)
    return np.concatenate([phi, visibility[rows]], axis=1)


def layout_example(
    name: str,
    depth_m: np.ndarray,
    camera: PinholeCamera,
    r_upright_optical: np.ndarray,
    room: RoomLayout,
    *,
    hypothesis_params: LayoutHypothesisParams = LayoutHypothesisParams(),
    voxel_params: ManhattanVoxelParams = ManhattanVoxelParams(),
    free_space: FreeSpaceParams = FreeSpaceParams(),
) -> LayoutExample:
    """The training example of one annotated frame (module docstring)."""
    points = layout_points(depth_m, camera, r_upright_optical, params=voxel_params)
    hyps = enumerate_layouts(points.points_m, params=hypothesis_params)
    if not len(hyps):
        raise InputError(f'{name}: no layout hypothesis holds enough of the points')
    voxels = visible_voxels(depth_m, camera, r_upright_optical, params=free_space)
    to_room = hypothesis_free_space_ious(hyps, voxels, room)
    target = int(np.argmax(to_room))
    to_target = hypothesis_free_space_ious(hyps, voxels, hyps.layout(target))
    loss = 1.0 - to_target / 100.0
    visibility = _visibility(hyps, depth_m, camera, r_upright_optical, voxel_params)
    behind = room_behind_camera_m(room, float(hyps.yaw_rad[target]))
    return LayoutExample(
        name, points, hyps, loss, target, float(to_room[target]), visibility, behind,
        room_height_m=room.ceiling_z_m - room.floor_z_m,
    )  # fmt: skip


@dataclass(frozen=True, slots=True, eq=False)
class Mined:
    psi: np.ndarray  # (m, D) φ(target) − φ(k)
    losses: np.ndarray
    keys: np.ndarray
    hinge: float
    seconds: float


def mine_layout_example(
    example: LayoutExample, *, w: np.ndarray, voxel_params: ManhattanVoxelParams, top_k: int
) -> Mined:
    """Exact loss-augmented inference over every hypothesis of one frame under ``w``."""
    t0 = time.perf_counter()
    scores = example_scores(example, w, voxel_params)
    augmented = example.loss + scores
    hinge = max(0.0, float(augmented.max() - scores[example.target]))
    order = np.argsort(-augmented, kind='stable')
    top = order[order != example.target][:top_k]
    top = top[augmented[top] > scores[example.target]]  # violating only
    phi = example_features(example, np.r_[example.target, top], voxel_params)
    psi = phi[:1] - phi[1:]
    return Mined(psi, example.loss[top], top.astype(np.int64), hinge, time.perf_counter() - t0)


@dataclass(frozen=True, slots=True, eq=False)
class LayoutModel:
    """Weights over the Manhattan-voxel features and the parameters they were trained with. A
    second-stage model (thesis 3.5.2) also weighs the object-layout features of
    ``context_categories`` and keeps the first stage's weights ``first_w`` (they give z' and
    the prediction when no detections are at hand)."""

    w: np.ndarray
    hypothesis_params: LayoutHypothesisParams = LayoutHypothesisParams()
    voxel_params: ManhattanVoxelParams = ManhattanVoxelParams()
    metadata: dict[str, Any] | None = None
    # The back wall of a prediction whose back wall is at the camera goes this far behind it:
    # the median of the training rooms (the hypotheses end at the camera, annotated rooms rarely).
    behind_camera_m: float = 0.0
    context_categories: tuple[str, ...] = ()
    first_w: np.ndarray | None = None
    # A prediction's ceiling is at least this far above its floor: the median of the training
    # rooms (the hypotheses' ceiling is the top of the points, and cameras seldom see a ceiling).
    room_height_m: float = 0.0

    def __post_init__(self) -> None:
        w = np.asarray(self.w, np.float64)
        first = layout_feature_dim(self.voxel_params)
        dim = first + object_feature_dim(self.context_categories)
        if w.shape != (dim,):
            raise InputError(f'w: expected {dim} weights, got shape {w.shape}')
        object.__setattr__(self, 'w', w)
        if self.context_categories:
            if self.first_w is None or np.shape(self.first_w) != (first,):
                raise InputError(
                    f'first_w: a second-stage model needs the {first} first-stage weights, got '
                    f'{None if self.first_w is None else np.shape(self.first_w)}'
                )
            object.__setattr__(self, 'first_w', np.asarray(self.first_w, np.float64))


@dataclass(frozen=True, slots=True, eq=False)
class LayoutPrediction:
    layout: RoomLayout | None
    score: float = float('-inf')
    hypotheses: int = 0
    reason: str = ''


def predict_layout(
    depth_m: np.ndarray,
    camera: PinholeCamera,
    r_upright_optical: np.ndarray,
    model: LayoutModel,
    objects: Sequence[Cuboid] | None = None,
) -> LayoutPrediction:
    """The best-scoring hypothesis of a depth frame under ``model``; a second-stage model uses
    the detected ``objects`` (upright frame) as context, and its first stage without them."""
    points = layout_points(depth_m, camera, r_upright_optical, params=model.voxel_params)
    if len(points.points_m) < 3:
        return LayoutPrediction(None, reason=f'{len(points.points_m)} valid points')
    try:
        hyps = enumerate_layouts(points.points_m, params=model.hypothesis_params)
    except InputError as exc:
        return LayoutPrediction(None, reason=str(exc))
    if not len(hyps):
        return LayoutPrediction(None, reason='no hypothesis holds enough of the points')
    visibility = _visibility(hyps, depth_m, camera, r_upright_optical, model.voxel_params)
    if model.context_categories and model.first_w is not None:
        scores = layout_scores_of(points, hyps, visibility, model.first_w, model.voxel_params)
        if objects is not None:
            context = ObjectContext.of(objects, model.context_categories)
            example = LayoutExample('', points, hyps, scores, 0, 0.0, visibility, 0.0)
            example = replace(example, objects=context, first_scores=scores)
            scores = example_scores(example, model.w, model.voxel_params)
    else:
        scores = layout_scores_of(points, hyps, visibility, model.w, model.voxel_params)
    best = int(np.argmax(scores))
    layout = hyps.layout(
        best, behind_camera_m=model.behind_camera_m, min_height_m=model.room_height_m
    )
    return LayoutPrediction(layout, float(scores[best]), len(hyps))


def _layout_solver(
    directory: Path, fingerprint: dict[str, Any], n: int, dim: int,
    training: LayoutTrainingParams, resume: bool,
) -> WorkingSetSsvm:  # fmt: skip
    if resume and (directory / 'solver.npz').exists():
        solver = WorkingSetSsvm.open(directory)
        if solver.info.get('fingerprint') != fingerprint or solver.n != n:
            solver.close()
            raise InputError(
                f'{directory}: the checkpoint there was made for other frames or parameters; '
                'use another work folder or start without --resume'
            )
        return solver
    solver = WorkingSetSsvm.create(
        directory, num_examples=n, dim=dim, lam=training.lam,
        max_constraints=training.max_constraints,
    )  # fmt: skip
    solver.info = {'fingerprint': fingerprint, 'round': 0, 'passes': [], 'seconds': 0.0}
    return solver


def train_layout(
    examples: Sequence[LayoutExample],
    directory: Path,
    *,
    training: LayoutTrainingParams = LayoutTrainingParams(),
    voxel_params: ManhattanVoxelParams = ManhattanVoxelParams(),
    seed: int = 0,
    parallel_map: OrderedMap = map,
    on_pass: Callable[[dict[str, Any]], None] | None = None,
    resume: bool = False,
) -> tuple[np.ndarray, dict[str, Any]]:
    """Weights and the training log (passes with primal, dual, gap) for ``examples``; the
    solver's state lives in ``directory``, checkpointed after every round, so ``resume``
    continues a stopped run from its last finished round (same examples and parameters; more
    ``rounds`` continue a finished run).
    ``parallel_map`` as in the detector's training."""
    if not examples:
        raise InputError('examples: expected at least one layout example, got none')
    fingerprint = {
        'frames': [e.name for e in examples],
        'training': {k: v for k, v in to_flat(training).items() if k != 'rounds'},
        'voxel_params': to_flat(voxel_params),
        'seed': seed,
    }
    context = examples[0].objects
    categories = () if context is None else context.categories
    if any((e.objects is None) != (context is None) for e in examples):
        raise InputError('examples: either all or none carry object context')
    fingerprint['context'] = list(categories)
    dim = layout_feature_dim(voxel_params) + object_feature_dim(categories)
    solver = _layout_solver(Path(directory), fingerprint, len(examples), dim, training, resume)
    info = solver.info
    passes: list[dict[str, Any]] = info['passes']

    def solve(r: int) -> None:  # the BCFW epochs after mining pass r
        for e in range(training.epochs_per_round):
            solver.solve_epoch(
                np.random.default_rng([seed, r, e]), steps_per_visit=training.steps_per_visit
            )
        solver.recompute()

    if 0 < info['round'] < training.rounds and info.get('unsolved'):
        # A finished run resumed with more rounds: its last pass only measured; solve it now.
        t0 = time.perf_counter()
        solve(info['round'] - 1)
        info.update(unsolved=False, seconds=info['seconds'] + time.perf_counter() - t0)
        solver.save()
    for r in range(info['round'], training.rounds):
        t0 = time.perf_counter()
        mine = partial(
            mine_layout_example, w=solver.w.copy(), voxel_params=voxel_params, top_k=training.top_k
        )
        hinges = np.zeros(len(examples))
        for i, mined in enumerate(parallel_map(mine, examples)):
            hinges[i] = mined.hinge
            if len(mined.keys):
                solver.add(i, mined.psi, mined.losses, mined.keys)
        primal, dual = solver.primal(hinges), solver.dual()
        entry = {
            'round': r,
            'primal': primal,
            'dual': dual,
            'duality_gap': primal - dual,
            'constraints': int(solver.count.sum()),
            'seconds': time.perf_counter() - t0,
        }
        passes.append(entry)
        if on_pass is not None:
            on_pass(entry)
        last = r + 1 == training.rounds
        if not last:
            solve(r)
        info.update(round=r + 1, unsolved=last, seconds=info['seconds'] + time.perf_counter() - t0)
        solver.save()
    log = {
        'passes': passes,
        'duality_gap': passes[-1]['duality_gap'],
        'frames': len(examples),
        'train_seconds': info['seconds'],
        'mean_target_iou': float(np.mean([e.target_iou for e in examples])),
        'behind_camera_m': behind_camera_prior_m(examples),
        'room_height_m': room_height_prior_m(examples),
    }
    solver.close()
    return solver.w.copy(), log


def behind_camera_prior_m(examples: Sequence[LayoutExample]) -> float:
    """The median reach of the training rooms behind the camera (metres, 0.05 m steps)."""
    return _median_on_grid_m([e.behind_camera_m for e in examples])


def room_height_prior_m(examples: Sequence[LayoutExample]) -> float:
    """The median floor-to-ceiling height of the training rooms (metres, 0.05 m steps)."""
    return _median_on_grid_m([e.room_height_m for e in examples])


def _median_on_grid_m(values: Sequence[float], step_m: float = 0.05) -> float:
    return round(round(float(np.median(values)) / step_m) * step_m, 2)
