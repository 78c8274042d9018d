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
from cog_ros.core.cog.detection import DetectionParams, StageClock, detect_models
from cog_ros.core.cog.detector import CogModel
from cog_ros.core.cog.scene_features import prepare_scene, sunrgbd_rgbd, toolbox_depth_m
from cog_ros.core.datasets.sunrgbd import SunRgbdFrame
from cog_ros.core.layout.room_box import estimate_room_box
from cog_ros.core.scene3d import Cuboid, RoomLayout


@dataclass(frozen=True, slots=True, eq=False)
class FrameCandidates:
    """First-stage boxes of one frame (model order, raw S-SVM scores) and the frame's room
    box (None: too few points, or not asked for)."""

    boxes: list[Cuboid]
    room: RoomLayout | None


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
) -> FrameCandidates:
    """The first stage: at most ``max_detections`` boxes per category whose first-stage
    confidence is at least ``min_confidence``; the room box from the same prepared points when
    ``with_room``. Other arguments as :func:`detect_rgbd`."""
    deadline_s = time.monotonic() + params.time_budget_s if params.time_budget_s > 0 else None
    depth = toolbox_depth_m(depth_m, max_depth_m=params.max_depth_m)
    groups: dict[tuple, list[CogModel]] = {}
    for model in models:
        groups.setdefault((model.params, model.hypothesis_params), []).append(model)
    found: dict[str, list[Cuboid]] = {}
    points: np.ndarray | None = None
    for (feature_params, _), members in groups.items():
        clock = StageClock(timings)
        scene = prepare_scene(
            rgb,
            depth,
            camera,
            r_upright_optical,
            params=feature_params,
            rng=np.random.default_rng(0),
        )
        clock.stop('prepare')
        if scene.num_points == 0:
            continue
        points = scene.points_m if points is None else points
        boxes = detect_models(
            scene,
            members,
            max_detections=max_detections,
            nms_iou=params.nms_iou,
            score_threshold=[m.calibration.score_at(min_confidence) for m in members],
            pre_nms=params.pre_nms,
            threads=params.threads,
            refine_iterations=params.refine_iterations,
            timings=timings,
            deadline_s=deadline_s,
            skipped_yaws=skipped_yaws,
        )
        for b in boxes:
            found.setdefault(b.category, []).append(b)
    room = None
    if with_room and points is not None:
        clock = StageClock(timings)
        room = estimate_room_box(points).layout
        clock.stop('room')
    return FrameCandidates([b for m in models for b in found.pop(m.category, [])], room)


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
    listed in ``skipped_yaws``.

    ``depth_m``: metres, NaN / <= 0 invalid; ``camera``: 0-based; ``r_upright_optical``:
    optical -> gravity-aligned upright frame. Deterministic (fixed subsampling seed).
    """
    full = cascade is not None and params.stage == 'full'
    found = first_stage_candidates(
        rgb,
        depth_m,
        camera,
        r_upright_optical,
        models,
        max_detections=params.candidates if full else params.max_detections,
        min_confidence=params.candidate_min_confidence if full else params.min_confidence,
        params=params,
        with_room=full,
        timings=timings,
        skipped_yaws=skipped_yaws,
    )
    calibration = {m.category: m.calibration for m in models}
    first_confidence = [float(calibration[b.category].confidence(b.score)) for b in found.boxes]
    if not full:
        if not confidence:
            return found.boxes
        return [replace(b, score=p) for b, p in zip(found.boxes, first_confidence)]
    assert cascade is not None
    clock = StageClock(timings)
    out = second_stage(
        found.boxes,
        cascade,
        found.room,
        max_detections=params.max_detections,
        min_confidence=params.min_confidence,
        confidence=confidence,
        floor_confidence=np.array(first_confidence) if params.keep_first_stage else None,
    )
    clock.stop('context')
    return out


def detect_sunrgbd_frame(
    frame: SunRgbdFrame,
    models: Sequence[CogModel],
    *,
    params: DetectionParams = DetectionParams(),
    cascade: CascadeModel | None = None,
    confidence: bool = True,
) -> list[Cuboid]:
    """:func:`detect_rgbd` on a SUN RGB-D frame, converted as ``cog-ros convert`` does
    (millimetre depth, 0-based camera, camera rotation from Rtilt)."""
    return detect_rgbd(
        *sunrgbd_rgbd(frame), models, params=params, cascade=cascade, confidence=confidence
    )
