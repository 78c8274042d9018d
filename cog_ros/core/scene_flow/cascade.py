"""The scene-flow cascade (thesis Ch. 4), as far as it is built: initializer, ego-motion, fusion,
per-object rigid motions.

1. Initializer: SGBM disparity of both pairs and DIS flow forward and backward
   (:mod:`cog_ros.core.scene_flow.baseline`).
2. Ground and ego-motion: the ground plane in disparity space
   (:mod:`cog_ros.core.scene_flow.ground`) is a floor for the first-frame disparity (holes
   filled by background interpolation, as the KITTI devkit would, then nothing below the
   road); the camera motion (:mod:`cog_ros.core.scene_flow.ego_motion`) from first-frame
   points and the forward flow, applied to that dense disparity, gives a rigid flow and
   second-frame disparity for a static scene.
3. Motion segmentation and fusion: a pixel is *moving* where DIS flow is forward-backward
   consistent (so it can be trusted) yet disagrees with the rigid flow by more than KITTI's
   outlier threshold; small specks are opened away. Moving pixels keep DIS flow and the
   disparity of the second pair sampled along it; every other pixel takes the rigid flow and
   rigid second-frame disparity, which are far less noisy wherever the scene is static.
4. Objects (:mod:`cog_ros.core.scene_flow.object_motion`): one rigid motion per large moving
   segment, or, given an instance map (a segmenter's, or ground truth), per moving instance;
   the object's pixels take its motion flow and second-frame disparity. In the last pass the
   segments' masks are refined on the image (GrabCut, then the thesis' S-SVM-learned CRF,
   §4.2.1, inferred jointly with the segment's second-frame mask through its temporal terms,
   §4.3: :mod:`cog_ros.core.scene_flow.segment_refinement`, :mod:`cog_ros.core.scene_flow.
   joint_segmentation`, the second frame's own motion segmentation from :mod:`cog_ros.core.
   scene_flow.second_frame`; a segmenter's instances only on request), motions whose
   projected shape disagrees with that second-frame mask are refitted to it (Eq. 4.10,
   :mod:`cog_ros.core.scene_flow.silhouette`), objects the optical flow lost get
   their motions from keypoint matches (:mod:`cog_ros.core.scene_flow.recovery`, thesis §4.3)
   and every object (or instance) has its disparity re-estimated by its own stereo CRF with
   the temporal term of Eq. 4.9 (:mod:`cog_ros.core.scene_flow.segment_stereo`, §4.2.2).
   Last of all, the motion flow is refined per segment by the flow CRF (the out-of-frame fusion
   of Eq. 4.8 is built but off by default)
   (:mod:`cog_ros.core.scene_flow.flow_crf`, §4.2.4; ``flow_refinement``).
5. Further passes (``iterations`` 2-3, thesis §4.3): the first-frame stereo holes are filled
   from the second pair through the optical flow and the previous pass's motions
   (:mod:`cog_ros.core.scene_flow.temporal`), then stages 2-4 run again on that disparity (the
   initial flows are reused).

The result carries the estimate after each stage (``SceneFlow.stages``) for per-stage
evaluation.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np

from cog_ros.core.camera import StereoCamera
from cog_ros.core.config import param
from cog_ros.core.errors import InputError
from cog_ros.core.scene_flow.baseline import (
    BaselineSceneFlow,
    compute_optical_flow,
    estimate_baseline_scene_flow,
)
from cog_ros.core.scene_flow.ego_motion import (
    EgoMotion,
    EgoMotionParams,
    estimate_ego_motion,
    rigid_flow,
)
from cog_ros.core.scene_flow.flow_crf import FlowRefinementParams
from cog_ros.core.scene_flow.fusion import (
    FusionParams,
    forward_backward_error,
    motion_evidence,
)
from cog_ros.core.scene_flow.ground import (
    GroundParams,
    fill_above_ground,
    fit_ground_plane,
    on_ground,
)
from cog_ros.core.scene_flow.object_motion import (
    ObjectMotionParams,
)
from cog_ros.core.scene_flow.objects_stage import LastPass, with_objects
from cog_ros.core.scene_flow.params import BaselineSceneFlowParams, FlowParams, StereoParams
from cog_ros.core.scene_flow.recovery import RecoveryParams
from cog_ros.core.scene_flow.result import SceneFlow, StageEstimate
from cog_ros.core.scene_flow.segment_stereo import (
    SegmentStereoParams,
)
from cog_ros.core.scene_flow.silhouette import SilhouetteParams
from cog_ros.core.scene_flow.temporal import TemporalParams, fill_holes_from_second_pair

METHODS = ('baseline', 'ego_motion', 'cascade')
MAX_ITERATIONS = 3


@dataclass(frozen=True, slots=True)
class SceneFlowParams:
    """``method``: baseline (initializer only), ego_motion (+ ego-motion and fusion) or cascade
    (+ per-object rigid motions)."""

    method: str = param('cascade', 'baseline, ego_motion or cascade')
    stereo: StereoParams = StereoParams()
    flow: FlowParams = FlowParams()
    ground: GroundParams = GroundParams()
    ego_motion: EgoMotionParams = EgoMotionParams()
    fusion: FusionParams = FusionParams()
    objects: ObjectMotionParams = ObjectMotionParams()
    recovery: RecoveryParams = RecoveryParams()
    silhouette: SilhouetteParams = SilhouetteParams()
    segment_stereo: SegmentStereoParams = SegmentStereoParams()
    iterations: int = param(
        2,
        'cascade passes; from the second on, stereo holes are filled from the second pair '
        'through the previous pass (temporal consistency, thesis 4.3); 1 = single pass',
        (1, MAX_ITERATIONS),
    )
    temporal: TemporalParams = TemporalParams()
    flow_refinement: FlowRefinementParams = FlowRefinementParams()

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise InputError(f'method must be one of {METHODS}, got {self.method!r}')
        if not 1 <= self.iterations <= MAX_ITERATIONS:
            raise InputError(f'iterations must be 1..{MAX_ITERATIONS}, got {self.iterations}')

    @property
    def initializer(self) -> BaselineSceneFlowParams:
        return BaselineSceneFlowParams(stereo=self.stereo, flow=self.flow)


STAGES = ('initializer', 'ego_motion', 'objects')


def method_stages(method: str, iterations: int = 1) -> tuple[str, ...]:
    """The stages ``method`` runs, in order (baseline: the initializer alone; the cascade's
    passes after the first are ``iteration_2``, ``iteration_3``)."""
    if method not in METHODS:
        raise InputError(f'method must be one of {METHODS}, got {method!r}')
    stages = STAGES[: METHODS.index(method) + 1]
    if method == 'cascade':
        stages += tuple(f'iteration_{k}' for k in range(2, iterations + 1))
    return stages


def _from_baseline(result: BaselineSceneFlow, stage: StageEstimate) -> SceneFlow:
    return SceneFlow(
        disparity_0=result.disparity_0,
        disparity_1=result.disparity_1,
        disparity_1_ref=result.disparity_1_ref,
        flow=result.flow,
        moving=np.zeros(result.disparity_0.shape, dtype=bool),
        ego_motion=None,
        stages=(stage,),
    )


def check_instance_map(instances: np.ndarray, shape: tuple[int, int]) -> None:
    """InputError unless ``instances`` is an integer (H, W) map of the image's size."""
    if not isinstance(instances, np.ndarray) or instances.dtype.kind not in 'iu':
        found = getattr(instances, 'dtype', type(instances).__name__)
        raise InputError(f'instances: expected an integer id map, got {found}')
    if instances.shape != tuple(shape):
        raise InputError(
            f'instances: expected shape {tuple(shape)} (the image), got {instances.shape}'
        )


def estimate_scene_flow(
    left_0: np.ndarray,
    right_0: np.ndarray,
    left_1: np.ndarray,
    right_1: np.ndarray,
    stereo: StereoCamera,
    *,
    params: SceneFlowParams = SceneFlowParams(),
    rng: np.random.Generator,
    disparity_0: np.ndarray | None = None,
    disparity_1: np.ndarray | None = None,
    instances: np.ndarray | None = None,
) -> SceneFlow:
    """Scene flow of two consecutive rectified stereo pairs with ``params.method``.

    ``disparity_0`` / ``disparity_1`` may be passed when already computed (they must equal
    :func:`compute_disparity` with ``params.stereo``); ``rng`` seeds the ego-motion RANSAC.
    ``instances``: an optional (H, W) integer instance map of the reference image (ids <= 0 =
    no object, e.g. from a segmenter): the cascade then fits one motion per moving instance
    instead of per moving segment. Without an ego-motion (too few matches) the cascade returns
    the initializer's estimate.
    """
    if instances is not None:
        check_instance_map(instances, left_0.shape[:2])
    started = time.perf_counter()
    initial = estimate_baseline_scene_flow(
        left_0,
        right_0,
        left_1,
        right_1,
        params=params.initializer,
        disparity_0=disparity_0,
        disparity_1=disparity_1,
    )
    first = StageEstimate(
        'initializer',
        initial.disparity_0,
        initial.disparity_1_ref,
        initial.flow,
        time.perf_counter() - started,
    )
    if params.method == 'baseline':
        return _from_baseline(initial, first)
    stages = [first]
    fb_error, backward, result = None, None, None
    started = time.perf_counter()
    floor = _ground_disparity(initial.disparity_0, params.ground, rng)
    ground_seconds = time.perf_counter() - started
    disparity = initial.disparity_0
    rounds = params.iterations if params.method == 'cascade' else 1
    for iteration in range(1, rounds + 1):
        started = time.perf_counter()
        if iteration == 1:
            started -= ground_seconds  # the ground fit is timed with the ego-motion stage
        if result is not None:
            disparity = fill_holes_from_second_pair(
                disparity, initial.disparity_1, initial.flow, _motions(result), stereo,
                params=params.temporal,
            )  # fmt: skip
        motion = estimate_ego_motion(
            disparity, initial.flow, stereo, params=params.ego_motion, rng=rng
        )
        if motion is None:
            break
        if fb_error is None:
            backward = compute_optical_flow(left_1, left_0, params=params.flow)
            fb_error = forward_backward_error(initial.flow, backward)
        fused, evidence = _fuse(initial, disparity, floor, motion, fb_error, stereo, params)
        if iteration == 1:
            stages.append(
                StageEstimate(
                    'ego_motion', fused.disparity_0, fused.disparity_1_ref, fused.flow,
                    time.perf_counter() - started,
                )
            )  # fmt: skip
            started = time.perf_counter()
        result = fused
        if params.method == 'cascade':
            # The masks are refined on the image in the last pass only: earlier passes' objects
            # serve the hole filling, which needs their motions far more than exact masks.
            last = None
            if iteration == rounds:
                last = LastPass(left_0, right_0, left_1, backward, floor)
            result = with_objects(fused, evidence, initial, stereo, params, rng, instances, last)
            name = 'objects' if iteration == 1 else f'iteration_{iteration}'
            stages.append(
                StageEstimate(
                    name, result.disparity_0, result.disparity_1_ref, result.flow,
                    time.perf_counter() - started,
                )
            )  # fmt: skip
    if result is None:
        return _from_baseline(initial, first)
    return replace(result, stages=tuple(stages))


def _ground_disparity(
    disparity: np.ndarray, params: GroundParams, rng: np.random.Generator
) -> np.ndarray | None:
    """The (H, W) disparity of the ground plane fitted to ``disparity``, or None (disabled,
    or no plane that can be the ground)."""
    plane = fit_ground_plane(disparity, params=params, rng=rng) if params.enabled else None
    return None if plane is None else plane.disparity(disparity.shape)


def _motions(result: SceneFlow) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """(r, t, mask) of every pixel's current motion: its object's, else the camera's."""
    assert result.ego_motion is not None
    everywhere = np.ones(result.disparity_0.shape, dtype=bool)
    objects = [(o.r, o.t, o.mask) for o in result.objects]
    return [*objects, (result.ego_motion.r, result.ego_motion.t, everywhere)]


def _fuse(
    initial: BaselineSceneFlow,
    disparity_0: np.ndarray,
    floor: np.ndarray | None,
    motion: EgoMotion,
    fb_error: np.ndarray,
    stereo: StereoCamera,
    params: SceneFlowParams,
) -> tuple[SceneFlow, tuple[np.ndarray, ...]]:
    """Stages 2-3 with ``disparity_0``: its holes filled above the ground (``floor``: the
    plane's (H, W) disparity, if one was found), the ego-motion's rigid flow wherever the scene
    is not judged moving, the initial flow elsewhere (the result's ``disparity_0`` is the
    filled one). Also returns what stage 4 needs: the measured and the filled disparity, the
    trusted and the explained pixels."""
    filled = fill_above_ground(disparity_0, floor, params=params.ground)
    rigid = rigid_flow(filled, stereo, motion)
    trusted, explained, moving = motion_evidence(initial.flow, rigid.flow, fb_error, params.fusion)
    if floor is not None:
        moving &= ~on_ground(filled, floor, params=params.ground)
    use_rigid = ~moving & np.isfinite(rigid.flow).all(axis=-1)
    flow = np.where(use_rigid[..., None], rigid.flow, initial.flow).astype(np.float32)
    rigid_d1 = use_rigid & np.isfinite(rigid.disparity_1_ref) & (rigid.disparity_1_ref > 0)
    disparity_1_ref = np.where(rigid_d1, rigid.disparity_1_ref, initial.disparity_1_ref)
    fused = SceneFlow(
        disparity_0=filled,
        disparity_1=initial.disparity_1,
        disparity_1_ref=disparity_1_ref.astype(np.float32),
        flow=flow,
        moving=moving,
        ego_motion=motion,
    )
    return fused, (disparity_0, filled, trusted, explained)
