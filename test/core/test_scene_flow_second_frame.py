"""The second frame's own segmentation and its link through the flow (thesis §4.3's temporal
segmentation terms)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from test_scene_flow_cascade import SMALL  # the procedural frames' small-image parameters

from cog_ros.core.errors import InputError
from cog_ros.core.scene_flow.cascade import estimate_scene_flow
from cog_ros.core.scene_flow.second_frame import second_frame_cue
from cog_ros.core.synthetic.stereo_scenes import StereoSceneParams, render_stereo_scene


def test_the_cue_reads_the_second_segmentation_at_each_flow_match() -> None:
    rng = np.random.default_rng(0)
    moving_next = np.zeros((40, 60), bool)
    moving_next[10:20, 30:45] = True
    flow = np.zeros((40, 60, 2), np.float32)
    flow[..., 0], flow[..., 1] = 5.0, 2.0
    left_1 = rng.integers(0, 255, (40, 60, 3)).astype(np.uint8)
    left_0 = np.roll(left_1, (-2, -5), axis=(0, 1))  # I_0(p) = I_1(p + f)
    cue = second_frame_cue(moving_next, flow, left_0, left_1, sigma_img=30.0)
    np.testing.assert_array_equal(cue.segmentation[:38, :55], moving_next[2:, 5:].astype(np.int8))
    assert (cue.segmentation[38:, :] == -1).all() and (cue.segmentation[:, 55:] == -1).all()
    assert np.abs(cue.match_cost[:38, :55]).max() < 1e-5  # a perfect match costs nothing
    other = second_frame_cue(moving_next, flow, left_0, left_1[::-1].copy(), sigma_img=30.0)
    assert other.match_cost[:38, :55].mean() > 0.5
    flow[0, 0] = np.nan  # no flow estimate: no match
    assert (
        second_frame_cue(moving_next, flow, left_0, left_1, sigma_img=30.0).segmentation[0, 0]
        == -1
    )
    with pytest.raises(InputError, match='flow'):
        second_frame_cue(moving_next, flow[:, :10], left_0, left_1, sigma_img=30.0)


def test_the_cascade_segments_the_second_frame_where_the_objects_went() -> None:
    scene = render_stereo_scene(StereoSceneParams(), rng=np.random.default_rng(7))
    result = estimate_scene_flow(
        scene.left_0, scene.right_0, scene.left_1, scene.right_1, scene.stereo,
        params=SMALL, rng=np.random.default_rng(0),
    )  # fmt: skip
    assert result.moving_next is not None and result.moving_next.shape == scene.left_0.shape[:2]
    # Where the objects' pixels went: the true object map moved by the true flow.
    truth = scene.ground_truth
    ys, xs = np.nonzero(truth['obj_map'] > 0)
    flow = truth['flow_occ'][ys, xs]
    ok = np.isfinite(flow).all(axis=-1)
    qx = np.rint(xs[ok] + flow[ok, 0]).astype(int)
    qy = np.rint(ys[ok] + flow[ok, 1]).astype(int)
    h, w = result.moving_next.shape
    inside = (qx >= 0) & (qx < w) & (qy >= 0) & (qy < h)
    went = np.zeros((h, w), np.uint8)
    went[qy[inside], qx[inside]] = 1
    went = cv2.morphologyEx(went, cv2.MORPH_CLOSE, np.ones((3, 3), np.uint8)).astype(bool)
    found, first = result.moving_next, result.moving
    objects = truth['obj_map'] > 0
    # As much of the objects as the first frame's motion test finds (it misses textureless
    # parts in both frames), and hardly anything else.
    assert (found & went).sum() / went.sum() > 0.75 * (first & objects).sum() / objects.sum()
    assert (found & went).sum() > 0.9 * found.sum() > 0
