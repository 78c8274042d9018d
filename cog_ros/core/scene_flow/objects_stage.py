"""Stage 4 of the scene-flow cascade: per-object rigid motions, and in the last pass the mask
refinement, lost-object recovery and per-segment stereo (see :mod:`cascade`)."""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from cog_ros.core.camera import StereoCamera
from cog_ros.core.scene_flow.baseline import BaselineSceneFlow, to_grey
from cog_ros.core.scene_flow.ego_motion import project_points
from cog_ros.core.scene_flow.flow_crf import refine_flow, segment_labels
from cog_ros.core.scene_flow.joint_segmentation import second_frame
from cog_ros.core.scene_flow.object_motion import (
    ObjectMotion,
    apply_object_motions,
    estimate_instance_motions,
    estimate_object_motions,
)
from cog_ros.core.scene_flow.recovery import recover_lost_objects
from cog_ros.core.scene_flow.result import SceneFlow
from cog_ros.core.scene_flow.second_frame import second_frame_cue, second_frame_moving
from cog_ros.core.scene_flow.segment_refinement import refine_instance_map
from cog_ros.core.scene_flow.segment_stereo import refine_segment_disparities
from cog_ros.core.scene_flow.silhouette import fit_to_silhouette

if TYPE_CHECKING:  # the cascade's params; a runtime import would be circular
    from cog_ros.core.scene_flow.cascade import SceneFlowParams


@dataclass(frozen=True, slots=True, eq=False)
class LastPass:
    """What only the cascade's last pass uses: the images, the backward optical flow (second →
    first left image) and the ground plane's (H, W) disparity (None: no plane)."""

    left_0: np.ndarray
    right_0: np.ndarray
    left_1: np.ndarray
    backward_flow: np.ndarray
    floor: np.ndarray | None


def with_objects(
    fused: SceneFlow,
    evidence: tuple[np.ndarray, ...],
    initial: BaselineSceneFlow,
    stereo: StereoCamera,
    params: SceneFlowParams,
    rng: np.random.Generator,
    instances: np.ndarray | None,
    last: LastPass | None,
) -> SceneFlow:
    """Stage 4: the fused estimate with every moving object's pixels moved by its own motion.
    In the ``last`` pass, motion segments are refined on the reference image jointly with their
    second-frame masks (a segmenter's instances only with ``refine.instances``, without that
    link), motions whose projected shape misses the second-frame mask are checked by the
    silhouette cost, objects the optical flow lost are recovered from keypoint matches and
    every segment's disparity is re-estimated by its own stereo CRF (the objects', or every
    instance's), with its motion linking it to the second pair; last, the flow CRF refines the
    motion flow of every segment (``flow_refinement``)."""
    disparity_0, filled, trusted, explained = evidence
    moving, moving_next = fused.moving, None
    if instances is None:
        frame_2 = None
        if last is not None and moving.any():  # nothing moves: no segment to refine
            assert fused.ego_motion is not None
            moving_next = second_frame_moving(
                initial.disparity_1, last.backward_flow, initial.flow, fused.ego_motion,
                last.floor, stereo, fusion=params.fusion, ground=params.ground,
            )  # fmt: skip
            frame_2 = second_frame(
                last.left_1, initial.disparity_1, moving_next, initial.flow,
                second_frame_cue(
                    moving_next, initial.flow, last.left_0, last.left_1,
                    sigma_img=params.objects.refine.crf_sigma_img,
                ),
            )  # fmt: skip
        objects = estimate_object_motions(
            moving, explained, disparity_0, filled, initial.flow, trusted, stereo,
            params=params.objects, rng=rng, image=None if last is None else last.left_0,
            second_frame=frame_2,
        )  # fmt: skip
        if last is not None:
            greys = (to_grey(last.left_0), to_grey(last.left_1))
            objects = [_silhouette_checked(o, filled, greys, stereo, params) for o in objects]
    else:
        if last is not None and params.objects.refine.instances:
            instances = refine_instance_map(
                last.left_0, instances, filled, params=params.objects.refine,
                min_px=params.objects.min_object_px,
            )  # fmt: skip
        objects = estimate_instance_motions(
            instances, moving, disparity_0, initial.flow, trusted, stereo,
            params=params.objects, rng=rng,
        )  # fmt: skip
    flow, disparity_1_ref = fused.flow, fused.disparity_1_ref
    if last is not None:
        objects += recover_lost_objects(
            last.left_0, last.left_1, filled, fused.flow, trusted, objects, stereo,
            instances=instances, params=params.recovery, object_params=params.objects, rng=rng,
        )  # fmt: skip
        assert fused.ego_motion is not None
        camera = (fused.ego_motion.r, fused.ego_motion.t)
        segments = [o.mask for o in objects]
        motions = [(o.r, o.t) for o in objects]
        if instances is not None:
            own = {o.instance_id: (o.r, o.t) for o in objects}
            ids = np.unique(instances[instances > 0])
            segments = [instances == i for i in ids]
            motions = [own.get(int(i), camera) for i in ids]
        filled = refine_segment_disparities(
            last.left_0, last.right_0, filled, segments, stereo, params=params.segment_stereo,
            motions=motions, disparity_1=initial.disparity_1, flow=fused.flow,
        )  # fmt: skip
        flow, disparity_1_ref = _rigid_where_static(
            fused, filled, segments, objects, stereo
        )  # fmt: skip
    flow, disparity_1_ref = apply_object_motions(objects, filled, stereo, flow, disparity_1_ref)
    if last is not None and params.flow_refinement.enabled:  # thesis 4.2.4, every segment
        labels = segment_labels(filled.shape, [*segments, *(o.mask for o in objects)])
        flow = refine_flow(
            last.left_0, last.left_1, flow, labels, disparity=filled, params=params.flow_refinement
        )
    return replace(
        fused,
        disparity_0=filled,
        flow=flow,
        disparity_1_ref=disparity_1_ref.astype(np.float32),
        objects=tuple(objects),
        moving_next=moving_next,
    )


def _rigid_where_static(
    fused: SceneFlow,
    filled: np.ndarray,
    segments: list[np.ndarray],
    objects: list[ObjectMotion],
    stereo: StereoCamera,
) -> tuple[np.ndarray, np.ndarray]:
    """The fused flow and second-frame disparity, with the static segments' pixels (a parked
    car's) moved by the camera's motion from their refined disparity."""
    flow, disparity_1_ref = fused.flow.copy(), fused.disparity_1_ref.copy()
    static = np.zeros(filled.shape, dtype=bool)
    for segment in segments:
        static |= segment
    for obj in objects:
        static &= ~obj.mask
    static &= ~fused.moving
    if fused.ego_motion is None or not static.any():
        return flow, disparity_1_ref
    moved, moved_d1 = project_points(filled, stereo, fused.ego_motion, static)
    ok = np.isfinite(moved).all(axis=-1) & np.isfinite(moved_d1) & (moved_d1 > 0)
    target = np.zeros(static.shape, dtype=bool)
    target[static] = ok
    flow[target] = moved[ok]
    disparity_1_ref[target] = moved_d1[ok]
    return flow, disparity_1_ref


def _silhouette_checked(
    obj: ObjectMotion,
    filled: np.ndarray,
    greys: tuple[np.ndarray, np.ndarray],
    stereo: StereoCamera,
    params: SceneFlowParams,
) -> ObjectMotion:
    """``obj`` with its motion refitted to its second-frame mask when the silhouette cost says
    the flow fit is wrong (thesis Eq. 4.10, :mod:`silhouette`); unchanged without that mask."""
    if obj.mask_next is None or not params.silhouette.enabled:
        return obj
    fit = fit_to_silhouette(
        obj.mask, filled, obj.mask_next, obj.r, obj.t, stereo, greys=greys,
        params=params.silhouette,
    )  # fmt: skip
    return replace(obj, r=fit.r, t=fit.t) if fit.refitted else obj
