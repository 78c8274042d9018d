"""The second frame's own segmentation s⁽²⁾ and its link to the reference frame (thesis §4.3,
temporal segmentation consistency).

The motion test of the fusion stage, run backwards: the second left image's pixels whose
backward optical flow (second → first image) passes the forward-backward check and disagrees
with the flow the inverse camera motion gives their second-pair disparity (filled above the
ground, as the first pair's) are moving; moving pixels flat on the road (shadows) are not.
Each reference pixel i is then linked to its optical-flow match P_f(i) = i + f(i), which reads
s⁽²⁾ there and how well the two pixels' colours agree: the refinement CRF's temporal terms
(:mod:`segment_crf`). It costs one rigid flow and one motion test more (the backward flow is
the one the forward-backward check already computed).
"""

from __future__ import annotations

import cv2
import numpy as np

from cog_ros.core.camera import StereoCamera
from cog_ros.core.errors import check_shape
from cog_ros.core.scene_flow.baseline import flow_targets
from cog_ros.core.scene_flow.ego_motion import EgoMotion, rigid_flow
from cog_ros.core.scene_flow.fusion import FusionParams, forward_backward_error, motion_evidence
from cog_ros.core.scene_flow.ground import GroundParams, fill_above_ground, on_ground
from cog_ros.core.scene_flow.segment_crf import SecondFrameCue


def second_frame_moving(
    disparity_1: np.ndarray,
    backward_flow: np.ndarray,
    forward_flow: np.ndarray,
    motion: EgoMotion,
    floor: np.ndarray | None,
    stereo: StereoCamera,
    *,
    fusion: FusionParams,
    ground: GroundParams,
) -> np.ndarray:
    """(H, W) bool: the second left image's moving pixels (module doc). ``motion``: the camera's,
    first → second frame; ``floor``: the ground plane's (H, W) disparity, or None."""
    check_shape('backward_flow', backward_flow, (*disparity_1.shape, 2))
    filled = fill_above_ground(disparity_1, floor, params=ground)
    inverse = EgoMotion(motion.r.T, -motion.r.T @ motion.t, motion.inliers, motion.matches)
    rigid = rigid_flow(filled, stereo, inverse).flow
    fb_error = forward_backward_error(backward_flow, forward_flow)
    moving = motion_evidence(backward_flow, rigid, fb_error, fusion)[2]
    if floor is not None:
        moving &= ~on_ground(filled, floor, params=ground)
    return moving


def second_frame_cue(
    moving_next: np.ndarray,
    flow: np.ndarray,
    left_0: np.ndarray,
    left_1: np.ndarray,
    *,
    sigma_img: float,
) -> SecondFrameCue:
    """s⁽²⁾ (``moving_next``) and the colour match cost 1 − exp(−|I_0(i) − I_1(P_f(i))| / σ) at
    every reference pixel's match under ``flow`` (nearest pixel for s⁽²⁾, bilinear colour;
    matches outside the image get −1)."""
    check_shape('flow', flow, (*moving_next.shape, 2))
    qx, qy = flow_targets(flow)
    labels = moving_next.astype(np.float32)
    linked = cv2.remap(labels, qx, qy, cv2.INTER_NEAREST, borderValue=-1.0)
    first = left_0.astype(np.float32)
    seen = cv2.remap(left_1.astype(np.float32), qx, qy, cv2.INTER_LINEAR, borderValue=0.0)
    difference = np.abs(first - seen)
    if difference.ndim == 3:
        difference = np.linalg.norm(difference, axis=-1)
    cost = 1.0 - np.exp(-difference / sigma_img)
    return SecondFrameCue(linked.astype(np.int8), cost.astype(np.float32))
