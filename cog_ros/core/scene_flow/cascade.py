"""The scene-flow cascade (thesis Ch. 4), as far as it is built: initializer, ego-motion, fusion,
per-object rigid motions.

1. Initializer: SGBM disparity of both pairs and DIS flow forward and backward
   (:mod:`cog_ros.core.scene_flow.baseline`).
2. Ego-motion (:mod:`cog_ros.core.scene_flow.ego_motion`): the camera motion from first-frame
   points and the forward flow; applied to the first-frame disparity (holes filled by background
   interpolation, as the KITTI devkit would) it gives a dense rigid flow and second-frame
   disparity for a static scene.
3. Motion segmentation and fusion: a pixel is *moving* where DIS flow is forward-backward
   consistent (so it can be trusted) yet disagrees with the rigid flow by more than KITTI's
   outlier threshold; small specks are opened away. Moving pixels keep DIS flow and the
   disparity of the second pair sampled along it; every other pixel takes the rigid flow and
   rigid second-frame disparity, which are far less noisy wherever the scene is static.
4. Objects (:mod:`cog_ros.core.scene_flow.object_motion`): one rigid motion per large moving
   segment, or, given an instance map (a segmenter's, or ground truth), per moving instance;
   the object's pixels take its motion flow and second-frame disparity.

Still to come (issue 9): segmentation refinement, per-segment stereo, flow CRF, temporal stages.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from cog_ros.core.camera import StereoCamera
from cog_ros.core.config import param
from cog_ros.core.errors import InputError
from cog_ros.core.metrics.interpolate import interpolate_background_disparity
from cog_ros.core.scene_flow.baseline import (
    BaselineSceneFlow,
    compute_optical_flow,
    estimate_baseline_scene_flow,
    warp_to_reference,
)
from cog_ros.core.scene_flow.ego_motion import (
    EgoMotion,
    EgoMotionParams,
    estimate_ego_motion,
    rigid_flow,
)
from cog_ros.core.scene_flow.object_motion import (
    ObjectMotion,
    ObjectMotionParams,
    apply_object_motions,
    estimate_instance_motions,
    estimate_object_motions,
)
from cog_ros.core.scene_flow.params import BaselineSceneFlowParams, FlowParams, StereoParams

METHODS = ('baseline', 'ego_motion', 'cascade')


@dataclass(frozen=True, slots=True)
class FusionParams:
    """Which pixels keep their optical flow instead of the ego-motion's rigid flow."""

    moving_residual_px: float = param(
        2.0, 'flow further than this from the rigid flow marks a moving pixel', (0.0, 1000.0)
    )
    forward_backward_px: float = param(
        2.0, 'a flow is trusted when forward + backward flow returns within this', (0.0, 1000.0)
    )
    moving_open_px: int = param(
        5, 'morphological opening of the moving mask (removes specks); 0 off', (0, 101)
    )


@dataclass(frozen=True, slots=True)
class SceneFlowParams:
    """``method``: baseline (initializer only), ego_motion (+ ego-motion and fusion) or cascade
    (+ per-object rigid motions)."""

    method: str = param('cascade', 'baseline, ego_motion or cascade')
    stereo: StereoParams = StereoParams()
    flow: FlowParams = FlowParams()
    ego_motion: EgoMotionParams = EgoMotionParams()
    fusion: FusionParams = FusionParams()
    objects: ObjectMotionParams = ObjectMotionParams()

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise InputError(f'method must be one of {METHODS}, got {self.method!r}')

    @property
    def initializer(self) -> BaselineSceneFlowParams:
        return BaselineSceneFlowParams(stereo=self.stereo, flow=self.flow)


@dataclass(frozen=True, slots=True, eq=False)
class SceneFlow:
    """One frame pair, everything in the reference (first left) image.

    Attributes:
        disparity_0, disparity_1: (H, W) float32 disparities of the two pairs, NaN invalid.
        disparity_1_ref: (H, W) float32 second-frame disparity of each reference pixel (KITTI
            ``disp_1``).
        flow: (H, W, 2) float32 flow from the first to the second left image.
        moving: (H, W) bool pixels judged to move independently (cascade), else all False.
        ego_motion: the camera motion (cascade, when one was found), else None.
        objects: the rigid motions of the large moving segments (cascade).
    """

    disparity_0: np.ndarray
    disparity_1: np.ndarray
    disparity_1_ref: np.ndarray
    flow: np.ndarray
    moving: np.ndarray
    ego_motion: EgoMotion | None
    objects: tuple[ObjectMotion, ...] = ()


def _from_baseline(result: BaselineSceneFlow) -> SceneFlow:
    return SceneFlow(
        disparity_0=result.disparity_0,
        disparity_1=result.disparity_1,
        disparity_1_ref=result.disparity_1_ref,
        flow=result.flow,
        moving=np.zeros(result.disparity_0.shape, dtype=bool),
        ego_motion=None,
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


def forward_backward_error(forward: np.ndarray, backward: np.ndarray) -> np.ndarray:
    """(H, W) |f(p) + b(p + f(p))| in pixels (NaN where p + f(p) leaves the image)."""
    back_u = warp_to_reference(backward[..., 0], forward)
    back_v = warp_to_reference(backward[..., 1], forward)
    return np.hypot(forward[..., 0] + back_u, forward[..., 1] + back_v)


def motion_evidence(
    flow: np.ndarray, rigid: np.ndarray, fb_error: np.ndarray, params: FusionParams
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(trusted, explained, moving) pixels: flow that passes the forward-backward check; trusted
    flow within ``moving_residual_px`` of the rigid flow; trusted flow further from it, with
    specks opened away (see the module doc)."""
    with np.errstate(invalid='ignore'):
        residual = np.hypot(flow[..., 0] - rigid[..., 0], flow[..., 1] - rigid[..., 1])
        trusted = fb_error < params.forward_backward_px
        explained = trusted & (residual <= params.moving_residual_px)
        moving = trusted & (residual > params.moving_residual_px)
    if params.moving_open_px > 1:
        kernel = np.ones((params.moving_open_px, params.moving_open_px), np.uint8)
        moving = cv2.morphologyEx(moving.astype(np.uint8), cv2.MORPH_OPEN, kernel).astype(bool)
    return trusted, explained, moving


def moving_mask(
    flow: np.ndarray, rigid: np.ndarray, fb_error: np.ndarray, params: FusionParams
) -> np.ndarray:
    """Trusted flow that the ego-motion does not explain (see the module doc)."""
    return motion_evidence(flow, rigid, fb_error, params)[2]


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
    initial = estimate_baseline_scene_flow(
        left_0,
        right_0,
        left_1,
        right_1,
        params=params.initializer,
        disparity_0=disparity_0,
        disparity_1=disparity_1,
    )
    if params.method == 'baseline':
        return _from_baseline(initial)
    motion = estimate_ego_motion(
        initial.disparity_0, initial.flow, stereo, params=params.ego_motion, rng=rng
    )
    if motion is None:
        return _from_baseline(initial)
    filled = interpolate_background_disparity(initial.disparity_0)
    rigid = rigid_flow(filled, stereo, motion)
    backward = compute_optical_flow(left_1, left_0, params=params.flow)
    fb_error = forward_backward_error(initial.flow, backward)
    trusted, explained, moving = motion_evidence(initial.flow, rigid.flow, fb_error, params.fusion)
    use_rigid = ~moving & np.isfinite(rigid.flow).all(axis=-1)
    flow = np.where(use_rigid[..., None], rigid.flow, initial.flow).astype(np.float32)
    rigid_d1 = use_rigid & np.isfinite(rigid.disparity_1_ref) & (rigid.disparity_1_ref > 0)
    disparity_1_ref = np.where(rigid_d1, rigid.disparity_1_ref, initial.disparity_1_ref)
    objects: list[ObjectMotion] = []
    if params.method == 'cascade':
        if instances is None:
            objects = estimate_object_motions(
                moving, explained, initial.disparity_0, filled, initial.flow, trusted, stereo,
                params=params.objects, rng=rng,
            )  # fmt: skip
        else:
            objects = estimate_instance_motions(
                instances, moving, initial.disparity_0, initial.flow, trusted, stereo,
                params=params.objects, rng=rng,
            )  # fmt: skip
        flow, disparity_1_ref = apply_object_motions(
            objects, filled, stereo, flow, disparity_1_ref
        )
    return SceneFlow(
        disparity_0=initial.disparity_0,
        disparity_1=initial.disparity_1,
        disparity_1_ref=disparity_1_ref.astype(np.float32),
        flow=flow,
        moving=moving,
        ego_motion=motion,
        objects=tuple(objects),
    )
