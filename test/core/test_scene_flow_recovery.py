"""Objects the optical flow lost, recovered from keypoint matches (thesis §4.3, first form)."""

from __future__ import annotations

import cv2
import numpy as np

from cog_ros.core.camera import StereoCamera
from cog_ros.core.scene_flow.ego_motion import EgoMotion, project_points
from cog_ros.core.scene_flow.recovery import RecoveryParams, _keypoints, recover_lost_objects

STEREO = StereoCamera.from_focal_baseline(720.0, 0.54, 310.0, 95.0, 620, 190)
SHAPE = (190, 620)
BOX = (slice(70, 150), slice(200, 320))  # rows, columns of the object at t
SHIFT_PX = 60  # the object's image motion: far more than coarse-to-fine flow follows
BACKGROUND_PX, OBJECT_PX = 10.0, 30.0  # disparities


def _texture(rng: np.random.Generator, shape: tuple[int, int]) -> np.ndarray:
    noise = cv2.GaussianBlur(rng.uniform(0, 255, shape).astype(np.float32), (0, 0), 1.5)
    return cv2.normalize(noise, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)


def _scene(rng: np.random.Generator):
    """A static camera; a textured wall; a textured box in front of it moving SHIFT_PX to the
    right. Returns (left_0, left_1, disparity, box mask)."""
    wall = _texture(rng, SHAPE)
    box = _texture(rng, (BOX[0].stop - BOX[0].start, BOX[1].stop - BOX[1].start))
    left_0, left_1 = wall.copy(), wall.copy()
    left_0[BOX] = box
    moved = (BOX[0], slice(BOX[1].start + SHIFT_PX, BOX[1].stop + SHIFT_PX))
    left_1[moved] = box
    disparity = np.full(SHAPE, BACKGROUND_PX, np.float32)
    disparity[BOX] = OBJECT_PX
    mask = np.zeros(SHAPE, bool)
    mask[BOX] = True
    rgb = [cv2.cvtColor(image, cv2.COLOR_GRAY2RGB) for image in (left_0, left_1)]
    return rgb[0], rgb[1], disparity, mask


def _lost(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The flow that lost the object (zero everywhere: the static wall's) and trust everywhere
    but on the object and where it goes."""
    flow = np.zeros((*SHAPE, 2), np.float32)
    trusted = ~(mask | np.roll(mask, SHIFT_PX, axis=1))
    return flow, trusted


def test_a_fast_object_the_flow_lost_is_recovered_with_its_motion() -> None:
    rng = np.random.default_rng(11)
    left_0, left_1, disparity, mask = _scene(rng)
    flow, trusted = _lost(mask)
    found = recover_lost_objects(
        left_0, left_1, disparity, flow, trusted, [], STEREO, rng=np.random.default_rng(0)
    )
    assert len(found) == 1
    obj = found[0]
    assert obj.instance_id == 1
    inside = np.count_nonzero(obj.mask & mask)
    assert inside > 0.8 * mask.sum() and inside > 0.9 * obj.mask.sum()
    motion = EgoMotion(r=obj.r, t=obj.t, inliers=obj.inliers, matches=obj.points)
    moved, _ = project_points(disparity, STEREO, motion, mask)
    np.testing.assert_allclose(np.median(moved, axis=0), [SHIFT_PX, 0.0], atol=0.5)
    # The box is 0.54 * 720 / 30 = 12.96 m away; 60 px to the right there is 1.08 m.
    np.testing.assert_allclose(obj.t, [SHIFT_PX * 12.96 / 720.0, 0.0, 0.0], atol=0.05)


def test_an_instance_map_keeps_its_id_and_mask() -> None:
    rng = np.random.default_rng(12)
    left_0, left_1, disparity, mask = _scene(rng)
    flow, trusted = _lost(mask)
    instances = np.where(mask, 7, 0).astype(np.int32)
    found = recover_lost_objects(
        left_0, left_1, disparity, flow, trusted, [], STEREO, instances=instances,
        rng=np.random.default_rng(0),
    )  # fmt: skip
    assert [o.instance_id for o in found] == [7]
    np.testing.assert_array_equal(found[0].mask, mask)


def test_untrusted_regions_the_current_flow_explains_stay_as_they_are() -> None:
    rng = np.random.default_rng(13)
    wall = cv2.cvtColor(_texture(rng, SHAPE), cv2.COLOR_GRAY2RGB)
    disparity = np.full(SHAPE, BACKGROUND_PX, np.float32)
    untrusted = np.zeros(SHAPE, bool)
    untrusted[BOX] = True  # e.g. an occlusion the forward-backward check rejected
    flow = np.zeros((*SHAPE, 2), np.float32)
    none = recover_lost_objects(
        wall, wall, disparity, flow, ~untrusted, [], STEREO, rng=np.random.default_rng(0)
    )
    assert none == []


def test_border_regions_small_regions_and_a_disabled_stage_recover_nothing() -> None:
    rng = np.random.default_rng(14)
    left_0, left_1, disparity, mask = _scene(rng)
    flow, trusted = _lost(mask)
    args = (left_0, left_1, disparity, flow, trusted, [], STEREO)
    off = RecoveryParams(enabled=False)
    assert recover_lost_objects(*args, params=off, rng=np.random.default_rng(0)) == []
    large = RecoveryParams(min_region_px=int(mask.sum()) * 3)
    assert recover_lost_objects(*args, params=large, rng=np.random.default_rng(0)) == []
    edge = np.zeros(SHAPE, bool)
    edge[60:160, :150] = True  # touches the left border: pixels leaving the view
    at_border = recover_lost_objects(
        left_0, left_1, disparity, flow, ~edge, [], STEREO, rng=np.random.default_rng(0)
    )
    assert at_border == []


def test_a_crop_without_keypoints_gives_empty_arrays() -> None:
    """OpenCV returns an empty (0, 128) descriptor array (not None) for a featureless crop; that
    once stopped the cascade on a frame with a coarse initial flow."""
    flat = np.full(SHAPE, 100, np.uint8)
    positions, descriptors = _keypoints(cv2.SIFT_create(), flat, BOX, None)
    assert positions.shape == (0, 2) and descriptors.shape == (0, 128)
