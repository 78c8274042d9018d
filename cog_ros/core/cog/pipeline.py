"""The detector pipeline of ``cog_detector`` and ``cog-ros eval detection``, one frame at a time.

:func:`detect_rgbd` is what the node runs on every RGB-D frame and what the evaluation runs on
every dataset frame (:func:`detect_sunrgbd_frame` only converts the frame the way ``cog-ros
convert sunrgbd`` does): depth clamped as the SUN RGB-D toolbox does, the first stage
(:func:`~cog_ros.core.cog.detection.detect_models`: every model on every floor-standing
window, per-category NMS), then — ``detection.stage`` 'full' with a cascade model — the
second stage (:mod:`cog_ros.core.cog.cascade`: every candidate rescored from its context
among the other categories' boxes and in the room box that
:func:`~cog_ros.core.layout.room_box.estimate_room_box` finds in the same points), and the box
count and confidence threshold of :class:`~cog_ros.core.cog.detection.DetectionParams`.
:func:`first_stage_candidates` is the shared first part, also what ``cog-ros train context``
learns from.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from cog_ros.core.camera import PinholeCamera
from cog_ros.core.cog.cascade import CascadeModel, second_stage
from cog_ros.core.cog.detection import (
    SMALL_OBJECT_SEARCHES,
    DetectionParams,
    StageClock,
    detect_models,
)
from cog_ros.core.cog.detector import CogModel
from cog_ros.core.cog.hypotheses import scene_floor_z
from cog_ros.core.cog.latent_surface import surface_scores, surface_slices
from cog_ros.core.cog.layout_features import scene_room
from cog_ros.core.cog.params import scene_key
from cog_ros.core.cog.scene_features import (
    SceneFeatures,
    prepare_scene,
    sunrgbd_rgbd,
    toolbox_depth_m,
)
from cog_ros.core.cog.small_objects import detect_on_supports
from cog_ros.core.cog.support import SupportSurface, room_surfaces
from cog_ros.core.datasets.sunrgbd import SunRgbdFrame
from cog_ros.core.scene3d import Cuboid, RoomLayout


@dataclass(frozen=True, slots=True, eq=False)
class FrameCandidates:
    """First-stage boxes of one frame (model order, raw S-SVM scores) and the frame's room
    box (None: too few points, or not asked for)."""

    boxes: list[Cuboid]
    room: RoomLayout | None


def _model_groups(models: Sequence[CogModel]) -> dict[tuple, list[CogModel]]:
    """The models by (feature, window) parameters: each group is scored together."""
    groups: dict[tuple, list[CogModel]] = {}
    for model in models:
        groups.setdefault((model.params, model.hypothesis_params), []).append(model)
    return groups


def prepare_scenes(
    rgb: np.ndarray,
    depth_m: np.ndarray,
    camera: PinholeCamera,
    r_upright_optical: np.ndarray,
    models: Sequence[CogModel],
    *,
    max_depth_m: float,
    timings: dict[str, float] | None = None,
) -> dict[tuple, SceneFeatures]:
    """One prepared scene per distinct ``scene_key`` of the models' feature parameters (depth
    clamped to ``max_depth_m`` as the SUN RGB-D toolbox does, fixed subsampling seed)."""
    depth = toolbox_depth_m(depth_m, max_depth_m=max_depth_m)
    scenes: dict[tuple, SceneFeatures] = {}
    for model in models:
        key = scene_key(model.params)
        if key not in scenes:
            clock = StageClock(timings)
            scenes[key] = prepare_scene(
                rgb, depth, camera, r_upright_optical, params=model.params,
                rng=np.random.default_rng(0),
            )  # fmt: skip
            clock.stop('prepare')
    return scenes


def first_stage_candidates(
    rgb: np.ndarray,
    depth_m: np.ndarray,
    camera: PinholeCamera,
    r_upright_optical: np.ndarray,
    models: Sequence[CogModel],
    *,
    max_detections: int,
    min_confidence: float,
    params: DetectionParams = DetectionParams(),
    with_room: bool = False,
    timings: dict[str, float] | None = None,
    skipped_yaws: list[float] | None = None,
    scenes: dict[tuple, SceneFeatures] | None = None,
) -> FrameCandidates:
    """The first stage: at most ``max_detections`` boxes per category whose first-stage
    confidence is at least ``min_confidence``; the room box from the same prepared points when
    ``with_room``. Small-object models (``on_supports``) are left out. ``scenes``: the
    :func:`prepare_scenes` of these inputs when the caller has them. Other arguments as
    :func:`detect_rgbd`."""
    deadline_s = time.monotonic() + params.time_budget_s if params.time_budget_s > 0 else None
    models = [m for m in models if not m.on_supports]
    if scenes is None:
        scenes = prepare_scenes(
            rgb, depth_m, camera, r_upright_optical, models, max_depth_m=params.max_depth_m,
            timings=timings,
        )  # fmt: skip
    groups = _model_groups(models)
    found: dict[str, list[Cuboid]] = {}
    room_scene: SceneFeatures | None = None
    for (feature_params, _), members in groups.items():
        scene = scenes[scene_key(feature_params)]
        if scene.num_points == 0:
            continue
        room_scene = scene if room_scene is None else room_scene
        latent = any(m.surface is not None for m in members)
        boxes = detect_models(
            scene,
            members,
            max_detections=max(max_detections, params.candidates) if latent else max_detections,
            nms_iou=params.nms_iou,
            score_threshold=[
                -np.inf if m.surface is not None else m.calibration.score_at(min_confidence)
                for m in members
            ],
            pre_nms=params.pre_nms,
            threads=params.threads,
            refine_iterations=params.refine_iterations,
            timings=timings,
            deadline_s=deadline_s,
            skipped_yaws=skipped_yaws,
        )
        if latent:
            clock = StageClock(timings)
            boxes = latent_surface_boxes(
                scene, boxes, members, max_detections=max_detections,
                min_confidence=min_confidence,
            )  # fmt: skip
            clock.stop('surface')
        for b in boxes:
            found.setdefault(b.category, []).append(b)
    room = None
    if with_room and room_scene is not None:
        clock = StageClock(timings)
        room = scene_room(room_scene)  # shared with layout-feature models of this scene
        clock.stop('room')
    return FrameCandidates([b for m in models for b in found.pop(m.category, [])], room)


def latent_surface_boxes(
    scene: SceneFeatures,
    boxes: Sequence[Cuboid],
    models: Sequence[CogModel],
    *,
    max_detections: int,
    min_confidence: float,
) -> list[Cuboid]:
    """The first stage's boxes of models with a latent surface rescored by it
    (:func:`~cog_ros.core.cog.latent_surface.surface_scores`; best first, at most
    ``max_detections`` per category at the model's ``min_confidence`` score), the other
    models' best ``max_detections`` as they are; model order."""
    out: list[Cuboid] = []
    for m in models:
        mine = [b for b in boxes if b.category == m.category]
        if m.surface is None or not mine:  # already best first and thresholded
            out += mine[:max_detections]
            continue
        slices = surface_slices(scene, mine, params=m.params, slices=m.surface.slices)
        scores, _ = surface_scores(np.array([b.score for b in mine]), slices, m.surface)
        threshold = m.calibration.score_at(min_confidence)
        order = [i for i in np.argsort(-scores, kind='stable') if scores[i] > threshold]
        out += [replace(mine[i], score=float(scores[i])) for i in order[:max_detections]]
    return out


def small_object_boxes(
    scenes: dict[tuple, SceneFeatures],
    models: Sequence[CogModel],
    supports: Sequence[Cuboid],
    *,
    params: DetectionParams = DetectionParams(),
    confidence: bool = True,
    timings: dict[str, float] | None = None,
    surfaces: list[SupportSurface] | None = None,
) -> list[Cuboid]:
    """The small-object models' boxes on the support surfaces of ``supports`` (at most
    ``max_detections`` per category at ``min_confidence``), scores as :func:`detect_rgbd`;
    the categories ``params.small_object_search`` sends to 'room' on every horizontal surface
    of the frame instead (:func:`~cog_ros.core.cog.support.room_surfaces`, ``supports`` unused);
    the surfaces searched are appended to ``surfaces`` (per group of models that share
    feature and window parameters; one group for the packaged models)."""
    out: list[Cuboid] = []
    for (feature_params, hyp), members in _model_groups(models).items():
        scene = scenes[scene_key(feature_params)]
        for search in SMALL_OBJECT_SEARCHES:
            searching = [m for m in members if params.search_of(m.category) == search]
            room = search == 'room'
            if not searching or scene.num_points == 0 or not (supports or room):
                continue
            searched = None
            if room:
                floor_z = scene_floor_z(scene, quantile=hyp.floor_quantile)
                searched = room_surfaces(scene, floor_z, hypothesis_params=hyp)
            boxes = detect_on_supports(
                scene,
                searching,
                supports,
                max_detections=params.max_detections,
                nms_iou=params.nms_iou,
                score_threshold=[m.calibration.score_at(params.min_confidence) for m in searching],
                pre_nms=params.pre_nms,
                threads=params.threads,
                timings=timings,
                surfaces_found=surfaces,
                surfaces=searched,
            )
            if confidence:
                calibration = {m.category: m.calibration for m in searching}
                boxes = [
                    replace(b, score=float(calibration[b.category].confidence(b.score)))
                    for b in boxes
                ]
            out += boxes
    return out


def candidate_params(params: DetectionParams) -> DetectionParams:
    """``params`` with the cascade's candidate count and first-stage threshold as the box count
    and threshold (what a stage hands the cascade)."""
    return replace(
        params, max_detections=params.candidates, min_confidence=params.candidate_min_confidence
    )


def cascade_boxes(
    found: FrameCandidates,
    cascade: CascadeModel,
    models: Sequence[CogModel],
    params: DetectionParams,
    *,
    confidence: bool,
    context: Sequence[Cuboid] = (),
) -> list[Cuboid]:
    """:func:`~cog_ros.core.cog.cascade.second_stage` of a frame's candidates (raw scores;
    ``context``: more of the frame's boxes, context only) with the node's box count, threshold
    and ``keep_first_stage``; ``models`` supply the first-stage confidences."""
    calibration = {m.category: m.calibration for m in models}
    first = np.array([calibration[b.category].confidence(b.score) for b in found.boxes])
    return second_stage(
        found.boxes,
        cascade,
        found.room,
        max_detections=params.max_detections,
        min_confidence=params.min_confidence,
        confidence=confidence,
        first_confidence=first,
        keep_first_stage=params.keep_first_stage,
        context=context,
        nms_iou=params.published_nms_iou,
        floor_inside=params.first_stage_floor_inside,
    )


def cascade_rescores_small(cascade: CascadeModel | None, models: Sequence[CogModel]) -> bool:
    """Whether ``cascade`` was trained for any of the small-object models among ``models``."""
    return cascade is not None and any(
        m.on_supports and m.category in cascade.categories for m in models
    )


def support_boxes(
    found: FrameCandidates,
    cascade: CascadeModel | None,
    large: Sequence[CogModel],
    params: DetectionParams,
    published: Sequence[Cuboid],
) -> list[Cuboid]:
    """The large boxes whose surfaces the small-object models search: the ``published`` ones
    (confidences) at least ``support_min_confidence`` confident — and with the cascade (stage
    'full') and a ``support_min_confidence`` below ``min_confidence``, the candidates it
    rescores to at least that confidence though it does not publish them (at most
    ``max_detections`` per category)."""
    threshold = params.support_min_confidence
    if cascade is None or params.stage != 'full' or threshold >= params.min_confidence:
        return [b for b in published if b.score >= threshold]
    lowered = replace(params, min_confidence=threshold)
    return cascade_boxes(found, cascade, large, lowered, confidence=True)


def small_object_candidates(
    scenes: dict[tuple, SceneFeatures],
    models: Sequence[CogModel],
    found: FrameCandidates,
    cascade: CascadeModel,
    *,
    params: DetectionParams = DetectionParams(),
    published: Sequence[Cuboid] | None = None,
    timings: dict[str, float] | None = None,
    surfaces: list[SupportSurface] | None = None,
) -> list[Cuboid]:
    """The small-object candidates the cascade rescores (raw S-SVM scores; ``params.candidates``
    per category at ``candidate_min_confidence``), found on the support surfaces of the large
    boxes the cascade publishes from ``found`` (``published``: those boxes, confidences, when
    the caller has them). ``models``: the large ones (their first-stage calibrations) and the
    small ones."""
    large = [m for m in models if not m.on_supports]
    if published is None:
        published = cascade_boxes(found, cascade, large, params, confidence=True)
    supports = support_boxes(found, cascade, large, params, published)
    return small_object_boxes(
        scenes,
        [m for m in models if m.on_supports],
        supports,
        params=candidate_params(params),
        confidence=False,
        timings=timings,
        surfaces=surfaces,
    )


def detect_rgbd(
    rgb: np.ndarray,
    depth_m: np.ndarray,
    camera: PinholeCamera,
    r_upright_optical: np.ndarray,
    models: Sequence[CogModel],
    *,
    params: DetectionParams = DetectionParams(),
    cascade: CascadeModel | None = None,
    confidence: bool = True,
    timings: dict[str, float] | None = None,
    skipped_yaws: list[float] | None = None,
    surfaces: list[SupportSurface] | None = None,
) -> list[Cuboid]:
    """The detector pipeline on one registered RGB-D frame (module docstring); box scores are
    confidences in [0, 1] (``confidence`` False: raw scores, S-SVM ``z`` or the cascade's
    ``z + z'``, for calibrating). With ``cascade`` and ``params.stage`` 'full' the first stage
    hands ``params.candidates`` boxes per category (first-stage confidence at least
    ``candidate_min_confidence``) to :func:`~cog_ros.core.cog.cascade.second_stage` (with
    ``keep_first_stage`` every box keeps at least its first-stage confidence); else it keeps
    ``max_detections`` at ``min_confidence`` itself. ``timings``: seconds per stage are
    added to it (``prepare``, :func:`~cog_ros.core.cog.detection.detect_models`' stages,
    ``room``, ``context``). Past ``params.time_budget_s`` the remaining yaws are skipped and
    listed in ``skipped_yaws``. Small-object models (``CogModel.on_supports``) then search the
    support surfaces of the large boxes :func:`support_boxes` names (:func:`small_object_boxes`);
    their boxes come last and the surfaces searched
    are appended to ``surfaces``. A cascade trained for small objects rescores them too
    (:func:`small_object_candidates`; their context is every box of the frame, and the large
    boxes' scores do not change).

    ``depth_m``: metres, NaN / <= 0 invalid; ``camera``: 0-based; ``r_upright_optical``:
    optical -> gravity-aligned upright frame. Deterministic (fixed subsampling seed).
    """
    full = cascade is not None and params.stage == 'full'
    large = [m for m in models if not m.on_supports]
    small = [m for m in models if m.on_supports]
    scenes = prepare_scenes(
        rgb, depth_m, camera, r_upright_optical, models, max_depth_m=params.max_depth_m,
        timings=timings,
    )  # fmt: skip
    found = first_stage_candidates(
        rgb,
        depth_m,
        camera,
        r_upright_optical,
        large,
        params=params,
        max_detections=params.candidates if full else params.max_detections,
        min_confidence=params.candidate_min_confidence if full else params.min_confidence,
        with_room=full,
        timings=timings,
        skipped_yaws=skipped_yaws,
        scenes=scenes,
    )
    if not full:
        calibration = {m.category: m.calibration for m in large}
        published = [
            replace(b, score=float(calibration[b.category].confidence(b.score)))
            for b in found.boxes
        ]
        out = published if confidence else found.boxes
    else:
        assert cascade is not None
        clock = StageClock(timings)
        out = cascade_boxes(found, cascade, large, params, confidence=confidence)
        published = (
            out
            if confidence or not small
            else cascade_boxes(found, cascade, large, params, confidence=True)
        )
        clock.stop('context')
    if not small:
        return out
    if full and cascade_rescores_small(cascade, small):
        assert cascade is not None
        raw = small_object_candidates(
            scenes, models, found, cascade, params=params, published=published, timings=timings,
            surfaces=surfaces,
        )  # fmt: skip
        clock = StageClock(timings)  # the large boxes' scores do not depend on the small ones
        mine = FrameCandidates(raw, found.room)
        out = out + cascade_boxes(
            mine, cascade, small, params, confidence=confidence, context=found.boxes
        )
        clock.stop('context')
        return out
    supports = support_boxes(found, cascade if full else None, large, params, published)
    return out + small_object_boxes(
        scenes,
        small,
        supports,
        params=params,
        confidence=confidence,
        timings=timings,
        surfaces=surfaces,
    )


def detect_sunrgbd_frame(
    frame: SunRgbdFrame,
    models: Sequence[CogModel],
    *,
    params: DetectionParams = DetectionParams(),
    cascade: CascadeModel | None = None,
    confidence: bool = True,
    skipped_yaws: list[float] | None = None,
) -> list[Cuboid]:
    """:func:`detect_rgbd` on a SUN RGB-D frame, converted as ``cog-ros convert`` does
    (millimetre depth, 0-based camera, camera rotation from Rtilt)."""
    return detect_rgbd(
        *sunrgbd_rgbd(frame),
        models,
        params=params,
        cascade=cascade,
        confidence=confidence,
        skipped_yaws=skipped_yaws,
    )
