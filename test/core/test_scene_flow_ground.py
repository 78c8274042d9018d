"""The ground plane in disparity space and the disparity floor it sets (cascade stage 2)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cog_ros.core.datasets.kitti import find_kitti_frames, read_kitti_frame
from cog_ros.core.errors import ShapeError
from cog_ros.core.metrics.interpolate import interpolate_background_disparity
from cog_ros.core.metrics.kitti import disparity_for_scoring, disparity_outliers
from cog_ros.core.scene_flow.baseline import compute_disparity
from cog_ros.core.scene_flow.ground import (
    GroundParams,
    GroundPlane,
    fill_above_ground,
    fit_ground_plane,
    on_ground,
)

DATA = Path(__file__).resolve().parents[3] / 'shared' / 'data'
SHAPE = (190, 620)
FOCAL_PX, BASELINE_M, CY = 360.0, 0.54, 95.0


def _road(height_m: float = 1.6, roll: float = 0.01) -> GroundPlane:
    """The ground of a camera ``height_m`` above it, level but for a slight roll:
    d = (B / h) * ((y - cy) + roll * x) (see the module doc)."""
    k = BASELINE_M / height_m
    return GroundPlane(a=k * roll, b=k, c=-k * CY, inlier_fraction=1.0)


def _scene(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Ground disparities below the horizon, a far wall above it, a near box, noise, 15 %
    outliers and holes; returns (measured disparity, true ground disparity)."""
    ground = _road().disparity(SHAPE)
    truth = np.where(ground > 2.0, ground, 2.0).astype(np.float32)
    truth[120:170, 300:360] = 30.0  # a box standing on the road
    measured = truth + rng.normal(0.0, 0.2, SHAPE).astype(np.float32)
    wrong = rng.random(SHAPE) < 0.15
    measured[wrong] = rng.uniform(1.0, 60.0, wrong.sum())
    measured[rng.random(SHAPE) < 0.1] = np.nan
    return measured, ground


def test_the_plane_of_a_noisy_road_with_outliers_and_an_obstacle_is_recovered() -> None:
    rng = np.random.default_rng(3)
    measured, ground = _scene(rng)
    plane = fit_ground_plane(measured, rng=rng)
    assert plane is not None
    fitted = plane.disparity(SHAPE)
    lower = slice(SHAPE[0] // 2, None)
    assert np.abs(fitted[lower] - ground[lower]).max() < 0.1  # px, over the fitted rows
    assert 0.5 < plane.inlier_fraction < 0.9  # the box, outliers and noise are not ground
    assert BASELINE_M / plane.b == pytest.approx(1.6, abs=0.02)  # the camera height, m


def test_planes_that_cannot_be_the_ground_are_refused() -> None:
    rng = np.random.default_rng(4)
    wall = np.full(SHAPE, 12.0, np.float32) + rng.normal(0, 0.1, SHAPE).astype(np.float32)
    assert fit_ground_plane(wall, rng=rng) is None  # fronto-parallel: no slope
    ceiling = -_road().disparity(SHAPE) + 5.0  # disparity grows towards the top
    assert fit_ground_plane(ceiling, rng=rng) is None
    steep = GroundPlane(a=0.5, b=0.2, c=-20.0, inlier_fraction=1.0).disparity(SHAPE)
    assert fit_ground_plane(steep, rng=rng) is None  # rolled past 45 degrees
    assert fit_ground_plane(np.full(SHAPE, np.nan, np.float32), rng=rng) is None
    scattered = rng.uniform(1.0, 60.0, SHAPE).astype(np.float32)
    strict = GroundParams(min_inlier_fraction=0.5)
    assert fit_ground_plane(scattered, params=strict, rng=rng) is None
    with pytest.raises(ShapeError, match='disparity'):
        fit_ground_plane(np.zeros((4, 5, 2), np.float32), rng=rng)


def test_holes_and_estimates_below_the_ground_are_raised_to_it() -> None:
    ground = _road().disparity(SHAPE)
    row = 150
    disparity = np.where(ground > 2.0, ground + 0.3, 2.0).astype(np.float32)
    disparity[row, 100:500] = np.nan  # a hole ...
    disparity[row, 99] = disparity[row, 500] = 3.0  # ... between two far-background pixels
    disparity[row + 5, 200:220] = 4.0  # a wrong match far below the road
    disparity[row + 10, 300:320] = 40.0  # an obstacle in front of the road
    filled = fill_above_ground(disparity, ground)
    floor = ground - GroundParams().floor_margin_px
    np.testing.assert_allclose(filled[row, 100:500], floor[row, 100:500], atol=1e-4)
    np.testing.assert_allclose(filled[row + 5, 200:220], floor[row + 5, 200:220], atol=1e-4)
    assert (filled[row + 10, 300:320] == 40.0).all()  # nearer than the ground: kept
    above = ground <= 0  # no ground above the horizon: nothing raised there
    np.testing.assert_array_equal(filled[above], disparity[above])
    # The devkit alone takes the far background for the hole.
    assert (interpolate_background_disparity(disparity)[row, 100:500] == 3.0).all()
    assert filled.dtype == np.float32 and np.isnan(disparity[row, 100:500]).all()


def test_without_a_ground_the_fill_is_the_devkit_interpolation() -> None:
    rng = np.random.default_rng(5)
    measured, _ = _scene(rng)
    np.testing.assert_array_equal(
        fill_above_ground(measured, None), interpolate_background_disparity(measured)
    )
    with pytest.raises(ShapeError, match='ground'):
        fill_above_ground(measured, np.zeros((3, 3), np.float32))


def test_pixels_on_the_plane_are_road_those_above_it_are_not() -> None:
    ground = _road().disparity(SHAPE)
    disparity = ground.copy()
    disparity[150:170, 100:140] += 0.5  # a shadow on the road: still the road's depth
    disparity[120:170, 300:360] = 30.0  # a car standing on it
    road = on_ground(disparity, ground)
    assert road[150:170, 100:140].all() and not road[120:160, 300:360].any()
    assert not road[ground <= 0].any()  # nothing above the horizon is road
    assert not on_ground(disparity, ground, params=GroundParams(shadow_px=0.0)).any()
    with pytest.raises(ShapeError, match='ground'):
        on_ground(disparity, ground[1:])


@pytest.mark.skipif(not (DATA / 'kitti_scene_flow_2015').is_dir(), reason='no KITTI samples')
def test_on_real_kitti_frames_the_plane_is_the_road_and_the_floor_beats_the_devkit_fill() -> None:
    from cog_ros.core.scene_flow.params import StereoParams

    root = DATA / 'kitti_scene_flow_2015'
    rng = np.random.default_rng(0)
    for name in find_kitti_frames(root):
        frame = read_kitti_frame(root, name)
        disparity = compute_disparity(frame.left_0, frame.right_0, params=StereoParams())
        plane = fit_ground_plane(disparity, rng=rng)
        assert plane is not None, name
        # KITTI's cameras sit 1.65 m above the road (Geiger et al. 2013); d ~ (B / h) * y.
        height_m = frame.stereo.baseline_m / plane.b
        assert 1.45 < height_m < 1.85, (name, height_m)
        truth = frame.ground_truth['disp_occ_0']
        devkit = disparity_outliers(truth, disparity_for_scoring(disparity)).sum()
        floored = fill_above_ground(disparity, plane.disparity(disparity.shape))
        ours = disparity_outliers(truth, disparity_for_scoring(floored)).sum()
        assert ours < 0.95 * devkit, (name, devkit, ours)
