"""Temporal consistency (cascade passes 2-3): stereo holes filled from the second pair."""

from __future__ import annotations

import numpy as np
import pytest

from cog_ros.core.camera import StereoCamera
from cog_ros.core.errors import ShapeError
from cog_ros.core.scene_flow.ego_motion import EgoMotion, rigid_flow
from cog_ros.core.scene_flow.temporal import TemporalParams, fill_holes_from_second_pair

STEREO = StereoCamera.from_focal_baseline(720.0, 0.54, 310.0, 95.0, 620, 190)
SHAPE = (190, 620)


def _sideways(tx_m: float) -> EgoMotion:
    return EgoMotion(r=np.eye(3), t=np.array([tx_m, 0.0, 0.0]), inliers=100, matches=100)


def test_a_hole_takes_the_second_pair_disparity_of_its_moved_point() -> None:
    # A wall at 24 px disparity; the camera moves sideways, so the wall keeps its disparity.
    disparity = np.full(SHAPE, 24.0, np.float32)
    motion = _sideways(-0.3)
    flow = rigid_flow(disparity, STEREO, motion).flow
    hole = np.zeros(SHAPE, bool)
    hole[50:90, 200:260] = True
    first = np.where(hole, np.nan, disparity).astype(np.float32)
    everywhere = np.ones(SHAPE, bool)
    filled = fill_holes_from_second_pair(
        first, disparity, flow, [(motion.r, motion.t, everywhere)], STEREO
    )
    np.testing.assert_allclose(filled[hole], 24.0, rtol=1e-4)
    np.testing.assert_array_equal(filled[~hole], first[~hole])  # measurements are kept
    assert filled.dtype == np.float32 and np.isnan(first[hole]).all()  # input untouched


def test_disagreeing_flow_or_motion_leaves_the_hole_and_the_first_mask_wins() -> None:
    disparity = np.full(SHAPE, 24.0, np.float32)
    motion = _sideways(-0.3)
    flow = rigid_flow(disparity, STEREO, motion).flow
    first = disparity.copy()
    first[60:80, 300:340] = np.nan
    everywhere = np.ones(SHAPE, bool)
    wrong = flow + np.array([3.0, 0.0], np.float32)  # 3 px off: the round trip fails
    kept = fill_holes_from_second_pair(
        first, disparity, wrong, [(motion.r, motion.t, everywhere)], STEREO
    )
    assert np.isnan(kept[60:80, 300:340]).all()
    loose = TemporalParams(round_trip_px=5.0)
    taken = fill_holes_from_second_pair(
        first, disparity, wrong, [(motion.r, motion.t, everywhere)], STEREO, params=loose
    )
    assert np.isfinite(taken[60:80, 300:340]).all()
    # A mask listed first (an object) decides its pixels: the static camera does not fit.
    still = _sideways(0.0)
    part = np.zeros(SHAPE, bool)
    part[60:80, 300:320] = True
    mixed = fill_holes_from_second_pair(
        first, disparity, flow, [(still.r, still.t, part), (motion.r, motion.t, everywhere)],
        STEREO,
    )  # fmt: skip
    assert np.isnan(mixed[60:80, 300:320]).all() and np.isfinite(mixed[60:80, 320:340]).all()
    with pytest.raises(ShapeError, match='disparity_1'):
        fill_holes_from_second_pair(first, disparity[1:], flow, [], STEREO)
