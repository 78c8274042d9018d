"""First-stage detection with COG models on a prepared scene, and what the pipeline keeps.

:func:`detect_models` scores every model on every floor-standing window (the floor estimated
from the points, never from annotations) and runs the per-category NMS;
:class:`DetectionParams` are the node's and the evaluation's ``detection.*`` parameters. The
whole per-frame pipeline (depth handling, first stage, context cascade) is
:mod:`cog_ros.core.cog.pipeline`.

Models that share feature and window parameters are run yaw-major: the per-point yaw work
(:func:`cog_ros.core.cog.hypotheses.yaw_points`) is done once per yaw for all of them.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from cog_ros.core.cog.detector import CogModel
from cog_ros.core.cog.hypotheses import scene_floor_z, window_grid, yaw_points
from cog_ros.core.cog.refinement import RefinementParams, refine_cuboids
from cog_ros.core.cog.scene_features import SceneFeatures
from cog_ros.core.cog.window_grid import mirrored_grid, opposite_yaws
from cog_ros.core.config import param
from cog_ros.core.datasets.sunrgbd import TOOLBOX_MAX_DEPTH_M
from cog_ros.core.errors import InputError
from cog_ros.core.geometry.cuboid_overlap import greedy_nms_box_arrays as greedy_nms_arrays
from cog_ros.core.scene3d import Cuboid

STAGES = ('full', 'first')
SMALL_OBJECT_SEARCHES = ('supports', 'room')


@dataclass(frozen=True, slots=True)
class DetectionParams:
    """What is kept of the scored windows (shared by the node and the evaluation)."""

    max_detections: int = param(5, 'at most this many boxes per category and frame', (0, 1000))
    nms_iou: float = param(
        0.25, 'boxes of one category overlapping more than this are merged', (0, 1)
    )
    published_nms_iou: float = param(
        0.15,
        'full: after the cascade re-ranks, a box of one category overlapping a more confident '
        'published one by more than this 3D IoU is dropped (the candidates: nms_iou); 1 = off',
        (0, 1),
    )
    min_confidence: float = param(
        0.2,
        "drop boxes less confident than this (each model's calibrated score -> confidence map)",
        (0, 1),
    )
    pre_nms: int = param(500, 'best windows per category entering the NMS', (1, 100000))
    threads: int = param(
        2, 'threads scoring the yaws in parallel (same boxes for any count)', (1, 64)
    )
    max_depth_m: float = param(
        TOOLBOX_MAX_DEPTH_M, 'depth beyond this is clamped to it (SUN RGB-D toolbox)', (0.1, 100)
    )
    refine_iterations: int = param(
        0,
        'local refinement rounds (size, position, yaw) of every kept box; 0 = grid boxes only',
        (0, 50),
    )
    time_budget_s: float = param(
        5.0,
        'past this many seconds in a frame, the yaws not yet scored are skipped (coarse to '
        'fine order, the first always runs): fewer hypotheses instead of a stall; 0 = no limit',
        (0.0, 3600.0),
    )
    stage: str = param(
        'full',
        "'full': first-stage boxes rescored by the context cascade (<model_dir>/cog_context); "
        "'first': the first-stage detectors alone",
    )
    candidates: int = param(
        10,
        'full: first-stage boxes per category the cascade rescores; models with a latent '
        'support surface rescore this many (at least max_detections) in either stage',
        (1, 1000),
    )
    candidate_min_confidence: float = param(
        0.0,
        'full: first-stage boxes below this first-stage confidence are not candidates',
        (0, 1),
    )
    keep_first_stage: bool = param(
        True,
        "full: a box's confidence is at least its first-stage one, so the cascade re-ranks and "
        'adds but never drops a box the first stage alone would publish',
    )
    first_stage_floor_inside: float = param(
        0.5,
        'full, keep_first_stage: a box lying at least this share of its volume inside a box of '
        'another category more confident than it loses its first-stage floor (the cascade '
        'decides); 1 = every box keeps the floor',
        (0, 1),
    )
    support_min_confidence: float = param(
        0.2,
        'small-object models (pillow, lamp, ...) search the support surfaces of the large boxes '
        'at least this confident; below min_confidence (stage full) also those the cascade '
        'rescores to it without publishing them',
        (0, 1),
    )
    small_object_search: str = param(
        'lamp:room,monitor:room',
        "'supports': small objects on the surfaces of the large boxes (thesis §3.3.2); 'room': "
        'on every horizontal surface of the frame, without support reasoning; or per category '
        "as 'category:search' pairs (the categories not named: supports; the default was "
        'chosen on validation frames)',
    )

    def __post_init__(self) -> None:
        if self.stage not in STAGES:
            raise InputError(f'stage: expected one of {STAGES}, got {self.stage!r}')
        parse_small_object_search(self.small_object_search)

    def search_of(self, category: str) -> str:
        """Where the small-object model of ``category`` searches: 'supports' or 'room'."""
        default, named = parse_small_object_search(self.small_object_search)
        return named.get(category, default)


def parse_small_object_search(spec: str) -> tuple[str, dict[str, str]]:
    """``small_object_search`` as (the search of the categories not named, {category: search}):
    'room' -> ('room', {}); 'lamp:room,monitor:room' -> ('supports', {'lamp': 'room', ...})."""
    text = spec.strip()
    if text in SMALL_OBJECT_SEARCHES:
        return text, {}
    named: dict[str, str] = {}
    for item in text.split(','):
        category, _, search = (part.strip() for part in item.partition(':'))
        if not category or search not in SMALL_OBJECT_SEARCHES or category in named:
            raise InputError(
                f'small_object_search: expected one of {SMALL_OBJECT_SEARCHES} or '
                f"'category:search' pairs separated by commas (each category once), got {spec!r}"
            )
        named[category] = search
    return 'supports', named


class StageClock:
    """Adds the seconds since the last mark to ``timings[stage]`` (no-op without a dict)."""

    def __init__(self, timings: dict[str, float] | None) -> None:
        self.timings = timings
        self.last = time.perf_counter()

    def start(self) -> None:
        self.last = time.perf_counter()

    def stop(self, stage: str) -> None:
        if self.timings is not None:
            now = time.perf_counter()
            self.timings[stage] = self.timings.get(stage, 0.0) + now - self.last
            self.last = now


class BestWindows:
    """The ``limit`` best windows of one model seen so far, as arrays (no box objects)."""

    def __init__(self, limit: int) -> None:
        self.limit = limit
        self.scores = np.zeros(0)
        self.centers = np.zeros((0, 3))
        self.sizes = np.zeros((0, 3))
        self.yaws = np.zeros(0)
        # Once the pool has held ``limit`` windows, the worst of them: a later window scoring
        # no higher can never be among the best (ties keep the earlier), so it is not stored.
        self.floor = -np.inf

    def offer(self, scores: np.ndarray, centers: np.ndarray, size: np.ndarray, yaw: float) -> None:
        if self.floor > -np.inf:
            better = scores > self.floor
            scores, centers = scores[better], centers[better]
        if len(scores) > self.limit:
            top = np.argpartition(-scores, self.limit - 1)[: self.limit]
            scores, centers = scores[top], centers[top]
        self.scores = np.concatenate([self.scores, scores])
        self.centers = np.concatenate([self.centers, centers])
        self.sizes = np.concatenate([self.sizes, np.broadcast_to(size, (len(scores), 3))])
        self.yaws = np.concatenate([self.yaws, np.full(len(scores), yaw)])
        if len(self.scores) > 4 * self.limit:
            self._trim()

    def _trim(self) -> None:
        order = np.argsort(-self.scores, kind='stable')[: self.limit]
        self.scores, self.centers = self.scores[order], self.centers[order]
        self.sizes, self.yaws = self.sizes[order], self.yaws[order]
        if len(self.scores) == self.limit:
            self.floor = float(self.scores[-1])

    def kept(self, category: str, *, iou_threshold: float, limit: int) -> list[Cuboid]:
        """Greedy NMS (:func:`greedy_nms_arrays`); only the kept become boxes."""
        self._trim()
        kept = greedy_nms_arrays(
            self.centers, self.sizes, self.yaws, iou_threshold=iou_threshold, limit=limit
        )
        return [
            Cuboid(category, self.centers[k], self.sizes[k], self.yaws[k], float(self.scores[k]))
            for k in kept
        ]


def shared_parameters(models: Sequence[CogModel]) -> CogModel:
    """The first model, once every model is known to share its feature and window parameters
    (one prepared scene and one set of windows serve them all)."""
    first = models[0]
    for model in models[1:]:
        if (model.params, model.hypothesis_params) != (first.params, first.hypothesis_params):
            raise InputError(
                f'models: {model.category!r} was trained with other feature or window '
                f'parameters than {first.category!r}; run them separately'
            )
    return first


def detect_models(
    scene: SceneFeatures,
    models: Sequence[CogModel],
    *,
    floor_z_m: float | None = None,
    max_detections: int = 20,
    nms_iou: float = 0.25,
    score_threshold: float | Sequence[float] = -math.inf,
    pre_nms: int = 500,
    threads: int = 1,
    refine_iterations: int = 0,
    timings: dict[str, float] | None = None,
    deadline_s: float | None = None,
    skipped_yaws: list[float] | None = None,
) -> list[Cuboid]:
    """Detections of every model (model order, highest score first within a model;
    ``Cuboid.score = w · φ``; windows scoring at most ``score_threshold``, one for all models or
    one per model, are dropped).
    ``floor_z_m`` None: a low quantile of the point heights. The models must share ``params``
    and ``hypothesis_params`` (the scene was prepared with them). ``threads``: yaws scored in
    parallel (results do not depend on it). ``refine_iterations`` > 0: every kept box is
    refined (:func:`~cog_ros.core.cog.refinement.refine_cuboids`) and the NMS runs again on the
    refined boxes. ``timings``: seconds per stage (``yaw_bins``, ``grids``, ``scores`` summed
    over threads, ``nms``, ``refine``) are added to it (for benchmarks). ``deadline_s``
    (``time.monotonic()``): yaws not started by then are skipped, in the coarse-to-fine order of
    :func:`coarse_to_fine`, the first one always runs; their angles are appended to
    ``skipped_yaws``. A yaw and its opposite (+ π, :func:`~cog_ros.core.cog.window_grid.
    mirrored_grid`) are scored together from one binning.
    """
    clock = StageClock(timings)
    if max_detections < 0 or pre_nms < 1:
        raise InputError(
            f'expected max_detections >= 0, pre_nms >= 1, got {max_detections}, {pre_nms}'
        )
    if not models or max_detections == 0:
        return []
    first = shared_parameters(models)
    params, hyp = first.params, first.hypothesis_params
    if first.on_supports:
        raise InputError(
            f'models: {first.category!r} searches support surfaces (detect_on_supports)'
        )
    if floor_z_m is None:
        floor_z_m = scene_floor_z(scene, quantile=hyp.floor_quantile)
    thresholds = np.broadcast_to(np.asarray(score_threshold, np.float64), (len(models),))
    best = [BestWindows(pre_nms) for _ in models]

    yaws = [float(y) for y in hyp.yaws_rad()]

    def one_yaw(i: int, first: bool) -> dict[int, tuple[list[list[tuple]], dict[str, float]]]:
        """The windows above threshold of yaw ``i`` and of its opposite (mirrored)."""
        if not first and deadline_s is not None and time.monotonic() > deadline_s:
            return {}
        opposite = partner[i]
        stages: dict[str, float] = {}
        yaw_clock = StageClock(stages)
        points = yaw_points(scene, yaws[i])
        yaw_clock.stop('yaw_bins')
        found: dict[int, list[list[tuple]]] = {i: []} | (
            {} if opposite is None else {opposite: []}
        )
        for model, threshold in zip(models, thresholds):
            for lists in found.values():
                lists.append([])
            for k, size in enumerate(model.templates.sizes_m):
                grid = window_grid(
                    scene,
                    yaws[i],
                    size,
                    floor_z_m,
                    template=k,
                    params=params,
                    hypothesis_params=hyp,
                    points=points,
                )
                yaw_clock.stop('grids')
                if not len(grid):
                    continue
                grids = [(i, grid)]
                if opposite is not None:
                    grids.append((opposite, mirrored_grid(grid, yaws[opposite])))
                for index, g in grids:
                    s = g.scores(model.w, params=params)
                    above = s > threshold
                    found[index][-1].append((s[above], g.centers_m[above], g.size_m, g.yaw_rad))
                yaw_clock.stop('scores')
        return {index: (lists, stages if index == i else {}) for index, lists in found.items()}

    pairs = opposite_yaws(len(yaws))
    partner = dict(pairs)
    binned = [i for i, _ in pairs]
    order = [binned[j] for j in coarse_to_fine(len(binned))]
    firsts = [i == order[0] for i in order]
    if threads > 1:
        with ThreadPoolExecutor(threads) as pool:  # the compiled kernels release the GIL
            done = list(pool.map(one_yaw, order, firsts))
    else:
        done = [one_yaw(i, f) for i, f in zip(order, firsts)]
    per_yaw: list = [None] * len(yaws)
    for result in done:
        for index, value in result.items():
            per_yaw[index] = value
    for index, result in enumerate(per_yaw):  # in yaw order: the same boxes for any thread count
        if result is None:
            if skipped_yaws is not None:
                skipped_yaws.append(yaws[index])
            continue
        found, stages = result
        for keep, offers in zip(best, found):
            for offer in offers:
                keep.offer(*offer)
        if timings is not None:
            for stage, seconds in stages.items():
                timings[stage] = timings.get(stage, 0.0) + seconds
    clock.start()
    out: list[Cuboid] = []
    for model, keep in zip(models, best):
        kept = keep.kept(model.category, iou_threshold=nms_iou, limit=max_detections)
        clock.stop('nms')
        if refine_iterations and kept:
            kept = _refined(scene, model, kept, refine_iterations, nms_iou)
            clock.stop('refine')
        out += kept
    return out


def coarse_to_fine(n: int) -> list[int]:
    """0..n-1 so that every prefix spreads over the range (bit-reversed order for powers of
    two: 16 yaws -> 0, 8, 4, 12, 2, 10, ...), so a cut-off leaves evenly spaced yaws."""
    bits = max(1, (n - 1).bit_length())
    reversed_index = [int(f'{i:0{bits}b}'[::-1], 2) for i in range(2**bits)]
    return [i for i in reversed_index if i < n]


def _refined(
    scene: SceneFeatures, model: CogModel, kept: list[Cuboid], iterations: int, nms_iou: float
) -> list[Cuboid]:
    boxes = refine_cuboids(scene, model, kept, params=RefinementParams(iterations=iterations))
    boxes.sort(key=lambda b: -b.score)
    survivors = greedy_nms_arrays(
        np.array([b.center_m for b in boxes]),
        np.array([b.size_m for b in boxes]),
        np.array([b.yaw_rad for b in boxes]),
        iou_threshold=nms_iou,
        limit=len(boxes),
    )
    return [boxes[k] for k in survivors]


def detect_cuboids(scene: SceneFeatures, model: CogModel, **kwargs) -> list[Cuboid]:
    """:func:`detect_models` with one model."""
    return detect_models(scene, [model], **kwargs)
