"""Tests of the procedural stereo scene-flow generator against its own exact geometry."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from cog_ros.core.errors import InputError
from cog_ros.core.synthetic.stereo_scenes import (
    StereoSceneParams,
    SyntheticStereoScene,
    render_stereo_scene,
)

GT_KEYS = {
    'disp_occ_0',
    'disp_noc_0',
    'disp_occ_1',
    'disp_noc_1',
    'flow_occ',
    'flow_noc',
    'obj_map',
}
SMALL = {'width_px': 160, 'height_px': 64, 'focal_px': 96.0}
STATIC = {
    'ego_speed_mps': 0.0,
    'ego_yaw_rate_rad_s': 0.0,
    'max_object_speed_mps': 0.0,
    'max_object_yaw_rate_rad_s': 0.0,
}


@pytest.fixture(scope='module')
def scene() -> SyntheticStereoScene:
    return render_stereo_scene(StereoSceneParams(n_objects=3), rng=np.random.default_rng(7))


def _grey(image: np.ndarray) -> np.ndarray:
    return cv2.cvtColor(image, cv2.COLOR_RGB2GRAY).astype(np.float32)


def _sample(image: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Bilinear lookup of a grey image at float pixel coordinates (edges replicated)."""
    return cv2.remap(
        _grey(image),
        x.astype(np.float32),
        y.astype(np.float32),
        cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_REPLICATE,
    )


def _pixel_grid(shape: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray]:
    return np.meshgrid(np.arange(shape[1], dtype=float), np.arange(shape[0], dtype=float))


def test_same_seed_gives_byte_identical_scene() -> None:
    params = StereoSceneParams(**SMALL, n_objects=3)
    first = render_stereo_scene(params, rng=np.random.default_rng(7))
    again = render_stereo_scene(params, rng=np.random.default_rng(7))
    for name in ('left_0', 'right_0', 'left_1', 'right_1'):
        assert getattr(again, name).tobytes() == getattr(first, name).tobytes()
    for key, value in first.ground_truth.items():
        assert again.ground_truth[key].tobytes() == value.tobytes()
    other = render_stereo_scene(params, rng=np.random.default_rng(8))
    assert not np.array_equal(other.left_0, first.left_0)


def test_outputs_have_kitti_keys_shapes_and_dtypes(scene: SyntheticStereoScene) -> None:
    h, w = 128, 384
    assert set(scene.ground_truth) == GT_KEYS
    for name in ('left_0', 'right_0', 'left_1', 'right_1'):
        image = getattr(scene, name)
        assert image.shape == (h, w, 3) and image.dtype == np.uint8
        assert image.std() > 20  # textured, not flat
    for key in GT_KEYS - {'obj_map'}:
        value = scene.ground_truth[key]
        assert value.dtype == np.float32
        assert value.shape == ((h, w, 2) if key.startswith('flow') else (h, w))
    assert scene.ground_truth['obj_map'].dtype == np.uint8
    # Every pixel hits a surface (the far wall closes the scene).
    assert np.all(np.isfinite(scene.ground_truth['disp_occ_0']))
    assert scene.stereo.baseline_m == pytest.approx(0.54)
    assert scene.stereo.focal_px == pytest.approx(224.0)
    assert scene.dt_s == pytest.approx(0.1)
    disparity = scene.ground_truth['disp_occ_0']
    depth = scene.stereo.disparity_to_depth(disparity)
    assert np.nanmin(depth) > 5.0 and np.nanmax(depth) <= 60.0 + 1e-3


def test_noc_maps_are_subsets_of_occ_maps_and_stay_in_the_image(
    scene: SyntheticStereoScene,
) -> None:
    gt = scene.ground_truth
    for noc, occ in (
        ('disp_noc_0', 'disp_occ_0'),
        ('disp_noc_1', 'disp_occ_1'),
        ('flow_noc', 'flow_occ'),
    ):
        valid_noc, valid_occ = np.isfinite(gt[noc]), np.isfinite(gt[occ])
        assert np.all(valid_occ[valid_noc])
        assert 0.7 < valid_noc.mean() < valid_occ.mean()
    uu, _ = _pixel_grid(gt['obj_map'].shape)
    end_u = uu + gt['flow_occ'][..., 0]
    inside = (end_u >= -0.5) & (end_u <= 383.5)
    # The camera yaws, so some points leave the image: occ keeps them, noc drops them.
    assert np.any(~inside)
    assert not np.any(np.isfinite(gt['flow_noc'][..., 0]) & ~inside)
    assert np.all(np.isfinite(gt['flow_noc'][..., 0])[np.isfinite(gt['disp_noc_1'])])


def test_stereo_occlusions_match_the_pixels_hidden_by_nearer_ones(
    scene: SyntheticStereoScene,
) -> None:
    disparity = scene.ground_truth['disp_occ_0'].astype(np.float64)
    occluded = ~np.isfinite(scene.ground_truth['disp_noc_0'])
    h, w = disparity.shape
    uu, _ = _pixel_grid((h, w))
    # Only nearer pixels to the right can cover u in the right view: u + k lands at u + k - d'.
    # The margins skip ambiguous pixels: box faces seen so obliquely that the right camera is
    # behind their plane, and occluders that are only a sliver at a top or bottom edge.
    hidden_by = np.zeros((h, w), dtype=bool)
    clear_of = np.ones((h, w), dtype=bool)
    for k in range(1, int(np.ceil(disparity.max())) + 2):
        shifted = np.full((h, w), -np.inf)
        shifted[:, :-k] = disparity[:, k:] - k
        hidden_by |= shifted > disparity + 1.0
        clear_of &= shifted < disparity - 2.0
    hidden_by[1:-1] &= hidden_by[:-2] & hidden_by[2:]
    in_view, out_of_view = uu - disparity >= 0.5, uu - disparity < -0.5
    assert np.any(occluded & hidden_by & in_view)
    assert np.all(occluded[1:-1][hidden_by[1:-1]])
    assert np.all(~occluded[clear_of & in_view])
    assert np.all(occluded[out_of_view])


def test_right_image_matches_left_at_gt_disparity(scene: SyntheticStereoScene) -> None:
    disparity = scene.ground_truth['disp_noc_0']
    valid = np.isfinite(disparity)
    uu, vv = _pixel_grid(disparity.shape)
    left = _grey(scene.left_0)
    errors = {}
    for shift_px in (0.0, 3.0):
        warped = _sample(scene.right_0, uu - np.nan_to_num(disparity) - shift_px, vv)
        errors[shift_px] = float(np.mean(np.abs(warped - left)[valid]))
    assert errors[0.0] < 4.0
    assert errors[3.0] > 5 * errors[0.0]


def test_next_left_image_matches_at_gt_flow(scene: SyntheticStereoScene) -> None:
    flow = scene.ground_truth['flow_noc']
    valid = np.isfinite(flow[..., 0])
    uu, vv = _pixel_grid(valid.shape)
    left = _grey(scene.left_0)
    errors = {}
    for shift_px in (0.0, 3.0):
        warped = _sample(
            scene.left_1,
            uu + np.nan_to_num(flow[..., 0]) + shift_px,
            vv + np.nan_to_num(flow[..., 1]),
        )
        errors[shift_px] = float(np.mean(np.abs(warped - left)[valid]))
    assert errors[0.0] < 4.0
    assert errors[3.0] > 5 * errors[0.0]
    # The right image at t1 agrees too, at the t1 disparity of the same points.
    disparity_1 = scene.ground_truth['disp_noc_1']
    valid_1 = np.isfinite(disparity_1)
    warped = _sample(
        scene.right_1,
        uu + np.nan_to_num(flow[..., 0] - disparity_1),
        vv + np.nan_to_num(flow[..., 1]),
    )
    assert float(np.mean(np.abs(warped - left)[valid_1])) < 4.0


def test_flow_is_the_rigid_motion_of_each_object(scene: SyntheticStereoScene) -> None:
    gt = scene.ground_truth
    obj_map = gt['obj_map']
    assert [box.object_id for box in scene.objects] == [1, 2, 3]
    assert set(np.unique(obj_map)) == {0, 1, 2, 3}
    cam = scene.stereo.left
    uu, vv = _pixel_grid(obj_map.shape)
    depth = scene.stereo.disparity_to_depth(gt['disp_occ_0'])
    points = np.stack(
        [(uu - cam.cx) * depth / cam.fx, (vv - cam.cy) * depth / cam.fy, depth], axis=-1
    )
    moved = points.copy()
    for box in scene.objects:
        on_box = obj_map == box.object_id
        moved[on_box] = box.move_points(points[on_box], scene.dt_s)
    rotation, origin = scene.camera_motion[:3, :3], scene.camera_motion[:3, 3]
    in_cam_1 = (moved - origin) @ rotation
    expected_u = cam.fx * in_cam_1[..., 0] / in_cam_1[..., 2] + cam.cx - uu
    expected_v = cam.fy * in_cam_1[..., 1] / in_cam_1[..., 2] + cam.cy - vv
    np.testing.assert_allclose(gt['flow_occ'][..., 0], expected_u, atol=2e-3)
    np.testing.assert_allclose(gt['flow_occ'][..., 1], expected_v, atol=2e-3)
    np.testing.assert_allclose(
        gt['disp_occ_1'],
        scene.stereo.focal_px * scene.stereo.baseline_m / in_cam_1[..., 2],
        rtol=1e-5,
    )
    # The objects really move relative to the background.
    for box in scene.objects:
        assert np.linalg.norm(box.velocity_mps) > 0 or box.yaw_rate_rad_s != 0


def test_static_scene_has_zero_flow_and_unchanged_disparity() -> None:
    params = StereoSceneParams(**SMALL, **STATIC, n_objects=2)
    scene = render_stereo_scene(params, rng=np.random.default_rng(3))
    gt = scene.ground_truth
    assert np.all(gt['flow_occ'] == 0) and np.all(gt['flow_noc'] == 0)
    assert np.array_equal(gt['disp_occ_1'], gt['disp_occ_0'])
    assert np.array_equal(gt['disp_noc_1'], gt['disp_noc_0'], equal_nan=True)
    assert np.array_equal(scene.left_1, scene.left_0)
    assert np.array_equal(scene.right_1, scene.right_0)
    assert set(np.unique(gt['obj_map'])) == {0, 1, 2}


def test_forward_ego_motion_makes_ground_disparities_grow() -> None:
    speed_mps = 10.0
    params = StereoSceneParams(
        **SMALL, ego_speed_mps=speed_mps, ego_yaw_rate_rad_s=0.0, n_objects=0
    )
    scene = render_stereo_scene(params, rng=np.random.default_rng(4))
    gt = scene.ground_truth
    ground = slice(48, 64)  # below every static panel's foot: only the ground plane
    disp_0, disp_1 = gt['disp_occ_0'][ground], gt['disp_occ_1'][ground]
    assert np.all(disp_1 > disp_0)
    assert not np.any(gt['obj_map'])
    fb = scene.stereo.focal_px * scene.stereo.baseline_m
    step_m = speed_mps * params.dt_s
    np.testing.assert_allclose(disp_1, fb / (fb / disp_0 - step_m), rtol=1e-5)
    # Ground points move down and away from the centre column.
    assert np.all(gt['flow_occ'][ground][..., 1] > 0)


def test_sgbm_recovers_most_non_occluded_disparities(scene: SyntheticStereoScene) -> None:
    truth = scene.ground_truth['disp_noc_0']
    num_disparities = 16 * math.ceil((np.nanmax(truth) + 1) / 16)
    block_px = 5
    sgbm = cv2.StereoSGBM_create(
        minDisparity=0,
        numDisparities=num_disparities,
        blockSize=block_px,
        P1=8 * 3 * block_px**2,
        P2=32 * 3 * block_px**2,
        uniquenessRatio=5,
    )
    estimate = sgbm.compute(scene.left_0, scene.right_0).astype(np.float32) / 16.0
    valid = np.isfinite(truth)
    good = (estimate >= 0) & (np.abs(estimate - np.nan_to_num(truth)) < 3.0)
    assert good[valid].mean() > 0.7


def test_cast_shadows_darken_only_the_road_and_move_with_the_boxes() -> None:
    plain = render_stereo_scene(StereoSceneParams(), rng=np.random.default_rng(7))
    shaded = render_stereo_scene(StereoSceneParams(shadow_gain=0.5), rng=np.random.default_rng(7))
    for key in GT_KEYS:  # appearance only: the geometry and its ground truth are the same
        np.testing.assert_array_equal(shaded.ground_truth[key], plain.ground_truth[key])
    for before, after in ((plain.left_0, shaded.left_0), (plain.left_1, shaded.left_1)):
        darker = (_grey(after) < _grey(before) - 10).astype(np.uint8)
        assert 200 < darker.sum() < 0.3 * darker.size  # a shadow, not the whole road
        brighter = _grey(after) > _grey(before) + 1
        assert not brighter.any()
    # The shadow moved between the frames (the boxes move, the road does not).
    moved_0 = _grey(shaded.left_0) < _grey(plain.left_0) - 10
    moved_1 = _grey(shaded.left_1) < _grey(plain.left_1) - 10
    assert not np.array_equal(moved_0, moved_1)
    # Only the road darkens: no box pixel (obj_map, off its edges, where supersamples of the
    # road mix in) changes at t0.
    boxes = (plain.ground_truth['obj_map'] > 0).astype(np.uint8)
    on_boxes = cv2.erode(boxes, np.ones((3, 3), np.uint8)).astype(bool)
    np.testing.assert_array_equal(shaded.left_0[on_boxes], plain.left_0[on_boxes])


@pytest.mark.parametrize(
    ('field', 'value', 'message'),
    [
        ('n_objects', 5, r'n_objects in \[0, 3\], got 5'),
        ('width_px', 8, r'width_px in \[16, 4096\], got 8'),
        ('height_px', 100.5, r'height_px in \[16, 4096\], got 100.5'),
        ('focal_px', -1.0, r'focal_px > 0, got -1.0'),
        ('max_object_speed_mps', -2.0, r'max_object_speed_mps >= 0, got -2.0'),
        ('object_depth_range_m', (20.0, 10.0), r'6 <= near <= far, got \(20.0, 10.0\)'),
        ('static_plane_depth_range_m', (10.0, 30.0), r'wall_depth_m=60.0, got \(10.0, 30.0\)'),
        ('supersampling', 0, r'supersampling in \[1, 4\], got 0'),
        ('texture_max_cycles_per_px', 0.9, r'texture_max_cycles_per_px in \[0.05, 0.5\], got 0.9'),
        ('shadow_gain', 1.5, r'shadow_gain in \[0, 1\], got 1.5'),
        ('sun_elevation_deg', 2.0, r'sun_elevation_deg in \[5, 90\], got 2.0'),
        (
            'ego_yaw_rate_rad_s',
            5.0,
            r'\|ego_yaw_rate_rad_s \* dt_s\| <= 0.2 rad per frame, got 5.0',
        ),
    ],
)
def test_invalid_params_raise_input_error(field: str, value: object, message: str) -> None:
    with pytest.raises(InputError, match=message):
        StereoSceneParams(**{field: value})


def test_crowded_object_placement_raises_input_error() -> None:
    params = StereoSceneParams(**SMALL, n_objects=3, object_depth_range_m=(6.0, 6.0))
    with pytest.raises(InputError, match=r'could not place 3 non-overlapping objects'):
        render_stereo_scene(params, rng=np.random.default_rng(0))
