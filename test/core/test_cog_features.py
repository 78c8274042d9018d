"""COG + point-density + normal cuboid features (cog_ros.core.cog)."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import pytest

from cog_ros.core.camera import PinholeCamera
from cog_ros.core.cog.binning import (
    cog_bin_coordinate,
    grid_cell_areas,
    image_angle_bins,
    yaw_bins,
)
from cog_ros.core.cog.cell_volume import accumulate_cell_volume, window_features
from cog_ros.core.cog.descriptor import cuboid_features
from cog_ros.core.cog.params import (
    CELL_CHANNELS,
    COG_CHANNELS,
    DENSITY_CHANNEL,
    NORMAL_CHANNELS,
    CogParams,
)
from cog_ros.core.cog.scene_features import (
    SceneFeatures,
    cog_terms,
    image_gradients,
    prepare_scene,
    prepare_sunrgbd_scene,
)
from cog_ros.core.cog.synthetic_box import render_box_scene
from cog_ros.core.datasets.sunrgbd import read_sunrgbd_frame
from cog_ros.core.errors import InputError, ShapeError
from cog_ros.core.scene3d import Cuboid

REPO = Path(__file__).resolve().parents[2]
DATA = REPO.parent / 'shared' / 'data'
FRAME = DATA / 'sunrgbd' / 'SUNRGBD' / 'kv1' / 'b3dodata' / 'img_0063'

CAMERA = PinholeCamera.from_intrinsics(
    np.array([[300.0, 0.0, 159.5], [0.0, 300.0, 119.5], [0.0, 0.0, 1.0]]), 320, 240
)
# optical (x right, y down, z forward) -> level upright (x right, y forward, z up)
OPTICAL_TO_LEVEL = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
N_CELLS = 6**3


def rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rot_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def camera_rotation(pitch: float, yaw: float = 0.0, roll: float = 0.0) -> np.ndarray:
    """upright = R @ optical for a camera pitched (about upright x), yawed, rolled (optical z)."""
    return rot_z(yaw) @ rot_x(pitch) @ OPTICAL_TO_LEVEL @ rot_z(roll)


BOX = Cuboid('box', [0.3, 2.2, -0.8], [0.6, 0.45, 0.7], 1.0)


def grown(box: Cuboid, *, yaw_offset: float = 0.0) -> Cuboid:
    """A hypothesis 4 % larger than the box (surface points sit strictly inside)."""
    size = box.size_m * 1.04
    if yaw_offset:
        size = size[[1, 0, 2]]
    return Cuboid('hyp', box.center_m, size, box.yaw_rad + yaw_offset)


def rendered_scene(box: Cuboid, r: np.ndarray, **kwargs) -> SceneFeatures:
    rgb, depth = render_box_scene(box, CAMERA, r, **kwargs)
    return prepare_scene(rgb, depth, CAMERA, r, params=CogParams())


def cells(descriptor: np.ndarray) -> np.ndarray:
    return descriptor[: N_CELLS * CELL_CHANNELS].reshape(N_CELLS, CELL_CHANNELS)


def cosine(a: np.ndarray, b: np.ndarray) -> float:
    return float(a.ravel() @ b.ravel() / (np.linalg.norm(a) * np.linalg.norm(b)))


@pytest.fixture(scope='module')
def box_scene() -> SceneFeatures:
    return rendered_scene(BOX, camera_rotation(-0.35))


@pytest.fixture(scope='module')
def box_views(box_scene: SceneFeatures) -> tuple[SceneFeatures, SceneFeatures, Cuboid]:
    """The box from a level-roll camera, and the whole scene turned 0.9 rad about the camera's
    vertical with the camera rolled 0.5 rad: same relative geometry, different image."""
    phi = 0.9
    box_b = Cuboid('box', rot_z(phi) @ BOX.center_m, BOX.size_m, BOX.yaw_rad + phi)
    scene_b = rendered_scene(box_b, camera_rotation(-0.35, yaw=phi, roll=0.5))
    return box_scene, scene_b, box_b


def test_dimension_and_layout(box_scene: SceneFeatures) -> None:
    params = CogParams()
    assert params.descriptor_dim == 216 * 35 + 11 + 1 == 7572
    assert CogParams(cells_per_axis=5).descriptor_dim == 125 * 35 + 12
    scene = box_scene
    features = cuboid_features(scene, [grown(BOX), BOX], params=params)
    assert features.shape == (2, 7572) and features.dtype == np.float32
    assert np.all(np.isfinite(features))
    assert np.all(features[:, -1] == 1.0)
    block = cells(features[0])
    # The 25 normal bins split the density; COG blocks have norm < 1 after normalisation.
    np.testing.assert_allclose(block[:, NORMAL_CHANNELS].sum(1), block[:, DENSITY_CHANNEL], 1e-5)
    assert np.all(np.linalg.norm(block[:, COG_CHANNELS], axis=1) < 1.0)
    small = cuboid_features(scene, [grown(BOX)], params=CogParams(cells_per_axis=5))
    assert small.shape == (1, 125 * 35 + 12)
    assert cuboid_features(scene, []).shape == (0, 7572)


def test_invariant_to_camera_pose_when_aligned_and_orientation_aware(box_views) -> None:
    scene_a, scene_b, box_b = box_views
    ya, y90 = cuboid_features(scene_a, [grown(BOX), grown(BOX, yaw_offset=math.pi / 2)])
    (yb,) = cuboid_features(scene_b, [grown(box_b)])
    a, b, r = cells(ya), cells(yb), cells(y90)
    assert cosine(a[:, 0], b[:, 0]) > 0.98
    assert cosine(a[:, NORMAL_CHANNELS], b[:, NORMAL_CHANNELS]) > 0.98
    assert cosine(a[:, COG_CHANNELS], b[:, COG_CHANNELS]) > 0.85
    assert cosine(a, b) > 0.9
    # Same volume, hypothesis turned by 90 degrees: clearly different.
    assert cosine(a, r) < 0.5 and cosine(b, r) < 0.5
    assert cosine(a[:, COG_CHANNELS], r[:, COG_CHANNELS]) < 0.5

    def cog_histogram(scene: SceneFeatures, yaw: float) -> np.ndarray:
        bins = yaw_bins(scene, yaw)
        low = np.bincount(bins.cog_low, bins.cog_weight_low, 9)
        return low + np.bincount((bins.cog_low + 1) % 9, bins.cog_weight_high, 9)

    def image_orientation_histogram(scene: SceneFeatures) -> np.ndarray:
        angle = np.arctan2(scene.gradient[:, 1], scene.gradient[:, 0]) % math.pi
        return np.bincount((angle / (math.pi / 9)).astype(int) % 9, scene.gradient_magnitude, 9)

    # The images' own orientation statistics differ (HOG in the image is pose dependent) ...
    assert cosine(image_orientation_histogram(scene_a), image_orientation_histogram(scene_b)) < 0.8
    # ... while the COG bins are the same.
    assert (
        cosine(cog_histogram(scene_a, BOX.yaw_rad), cog_histogram(scene_b, box_b.yaw_rad)) > 0.95
    )


def test_image_angle_bins_are_hog_bins() -> None:
    gradient = np.array([[1, 0], [-2, 0], [0, 1], [1, 1], [1, -1], [0, 0]], np.float32)
    magnitude = np.hypot(gradient[:, 0], gradient[:, 1])
    low, w_low, w_high = image_angle_bins(gradient, magnitude)
    # 0°, 180° = 0°, 90° (t 4.5), 45° (t 2.25), -45° = 135° (t 6.75), no gradient.
    np.testing.assert_array_equal(low, [0, 0, 4, 2, 6, 0])
    np.testing.assert_allclose(w_low, magnitude * [1, 1, 0.5, 0.75, 0.25, 0], atol=1e-6)
    np.testing.assert_allclose(w_high, magnitude * [0, 0, 0.5, 0.25, 0.75, 0], atol=1e-6)
    assert image_angle_bins(np.array([[1.0, -1e-12]]), np.ones(1))[0][0] == 8  # wraps below 180°


def test_image_orientation_bins_ignore_the_pose(
    box_views: tuple[SceneFeatures, SceneFeatures, Cuboid],
) -> None:
    """The Geom+HOG ablation's bins: the same for every yaw and, unlike COG, not aligned
    between two views of the same box."""
    scene_a, scene_b, box_b = box_views
    hog_a, hog_b = (replace(s, orientation_bins='image') for s in (scene_a, scene_b))

    def histogram(scene: SceneFeatures, yaw: float) -> np.ndarray:
        bins = yaw_bins(scene, yaw)
        low = np.bincount(bins.cog_low, bins.cog_weight_low, 9)
        return low + np.bincount((bins.cog_low + 1) % 9, bins.cog_weight_high, 9)

    np.testing.assert_array_equal(yaw_bins(hog_a, 0.0).cog_low, yaw_bins(hog_a, 1.3).cog_low)
    np.testing.assert_array_equal(
        yaw_bins(hog_a, 0.0).cog_weight_high, yaw_bins(hog_a, 1.3).cog_weight_high
    )
    assert cosine(histogram(hog_a, BOX.yaw_rad), histogram(hog_b, box_b.yaw_rad)) < 0.8
    assert cosine(histogram(scene_a, BOX.yaw_rad), histogram(scene_b, box_b.yaw_rad)) > 0.95
    # Everything but the orientation channels is unchanged.
    image_params = CogParams(orientation_bins='image')
    (cog_box,) = cuboid_features(scene_a, [grown(BOX)])
    (hog_box,) = cuboid_features(hog_a, [grown(BOX)], params=image_params)
    np.testing.assert_array_equal(
        cells(cog_box)[:, : COG_CHANNELS.start], cells(hog_box)[:, : COG_CHANNELS.start]
    )
    assert cosine(cells(cog_box)[:, COG_CHANNELS], cells(hog_box)[:, COG_CHANNELS]) < 0.99
    with pytest.raises(InputError, match="prepared with orientation_bins 'image'"):
        cuboid_features(hog_a, [grown(BOX)])
    with pytest.raises(InputError, match="prepared with orientation_bins 'cog'"):
        accumulate_cell_volume(scene_a, 0.0, np.full(3, 0.1), params=image_params)
    with pytest.raises(InputError, match='orientation_bins'):
        CogParams(orientation_bins='hog')


def test_planted_vertical_stripes_land_in_vertical_cog_bins(box_scene: SceneFeatures) -> None:
    scene = box_scene
    bins = yaw_bins(scene, BOX.yaw_rad)
    local = (scene.points_m - BOX.center_m) @ np.array(
        [
            [math.cos(BOX.yaw_rad), math.sin(BOX.yaw_rad), 0.0],
            [-math.sin(BOX.yaw_rad), math.cos(BOX.yaw_rad), 0.0],
            [0.0, 0.0, 1.0],
        ]
    ).T
    # Interior of a face normal to the heading axis: only its vertical stripe edges.
    on_face = (np.abs(np.abs(local[:, 0]) - BOX.size_m[0] / 2) < 1e-6) & np.all(
        np.abs(local[:, 1:]) < BOX.size_m[1:] / 2 - 0.03, axis=1
    )
    assert on_face.sum() > 300
    weight = np.bincount(bins.cog_low[on_face], bins.cog_weight_low[on_face], 9)
    weight += np.bincount((bins.cog_low[on_face] + 1) % 9, bins.cog_weight_high[on_face], 9)
    assert weight[4] + weight[5] > 0.9 * weight.sum()  # 90 degrees is between bins 4 and 5


def test_cog_bin_is_the_projected_3d_direction() -> None:
    rng = np.random.default_rng(3)
    for _ in range(20):
        r = camera_rotation(rng.uniform(-0.8, 0.2), rng.uniform(-3, 3), rng.uniform(-0.6, 0.6))
        optical = np.array([rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(1, 4)])
        point = r @ optical
        yaw, alpha = rng.uniform(-math.pi, math.pi), rng.uniform(0, math.pi)
        side = np.array([-math.sin(yaw), math.cos(yaw), 0.0])
        direction = math.cos(alpha) * side + math.sin(alpha) * np.array([0.0, 0.0, 1.0])
        step = 1e-6
        ends = CAMERA.project(np.vstack([point, point + step * direction]) @ r)
        edge = ends[1] - ends[0]
        gradient = np.array([[edge[1], -edge[0]]]) * rng.uniform(0.1, 5)  # normal to the edge
        t = cog_bin_coordinate(cog_terms(point[None], gradient, CAMERA, r), yaw)[0]
        assert abs((t * 20 - math.degrees(alpha) + 90) % 180 - 90) < 1e-3


def test_cell_areas_match_convex_hull_of_projected_corners() -> None:
    rng = np.random.default_rng(5)
    r = camera_rotation(-0.4, 0.3, 0.2)
    yaw = rng.uniform(-3, 3, size=4)
    axes = [
        np.array([[math.cos(y), math.sin(y), 0.0], [-math.sin(y), math.cos(y), 0.0], [0, 0, 1.0]])
        for y in yaw
    ]
    # Grid corners in front of the camera (upright), expressed in each grid's yaw frame.
    corner_up = rng.uniform([-0.6, 1.8, -1.2], [0.2, 2.5, -0.6], size=(4, 3))
    lower = np.stack([a @ c for a, c in zip(axes, corner_up)])
    cell = rng.uniform(0.05, 0.2, size=(4, 3))
    areas = grid_cell_areas(lower, cell, (3, 2, 4), yaw, CAMERA, r, params=CogParams())
    for b in range(4):
        for idx in np.ndindex(3, 2, 4):
            corners_q = lower[b] + (np.array(idx) + np.array(list(np.ndindex(2, 2, 2)))) * cell[b]
            optical = corners_q @ axes[b] @ r
            assert np.all(optical[:, 2] > 0.5)
            pixels = CAMERA.project(optical).astype(np.float32)
            hull = cv2.contourArea(cv2.convexHull(pixels))
            assert areas[(b, *idx)] == pytest.approx(hull, rel=1e-4)


def test_density_is_robust_to_distance() -> None:
    r = camera_rotation(-0.3)
    near_box = Cuboid('box', [0.2, 1.8, -0.5], [0.5, 0.4, 0.6], 2.0)
    far_box = Cuboid('box', near_box.center_m * 1.8, near_box.size_m, near_box.yaw_rad)
    near = rendered_scene(near_box, r, supersample=2)
    far = rendered_scene(far_box, r, supersample=2)
    (f_near,), (f_far,) = (
        cuboid_features(near, [grown(near_box)]),
        cuboid_features(far, [grown(far_box)]),
    )
    count_near = grown(near_box).contains(near.points_m).sum()
    count_far = grown(far_box).contains(far.points_m).sum()
    assert count_far < 0.4 * count_near  # raw counts fall with distance ...
    d_near, d_far = cells(f_near)[:, 0], cells(f_far)[:, 0]
    assert d_far.sum() == pytest.approx(d_near.sum(), rel=0.15)  # ... densities do not
    assert cosine(d_near, d_far) > 0.95
    assert cosine(cells(f_near)[:, NORMAL_CHANNELS], cells(f_far)[:, NORMAL_CHANNELS]) > 0.95


def test_empty_hypothesis_gives_zero_cells(box_scene: SceneFeatures) -> None:
    scene = box_scene
    far_away = Cuboid('hyp', [5.0, 9.0, 3.0], [0.5, 0.5, 0.5], 0.2)
    behind = Cuboid('hyp', [0.0, -2.0, 0.0], [0.5, 0.5, 0.5], 0.0)
    features = cuboid_features(scene, [far_away, behind])
    assert np.all(np.isfinite(features))
    assert np.all(features[:, : N_CELLS * CELL_CHANNELS] == 0)
    assert np.all(features[:, -12:-1] > 0) and np.all(features[:, -1] == 1)


def test_scene_without_depth_gives_zero_cells() -> None:
    rgb = np.full((240, 320, 3), 128, np.uint8)
    scene = prepare_scene(rgb, np.full((240, 320), np.nan), CAMERA, camera_rotation(-0.3))
    assert scene.num_points == 0
    features = cuboid_features(scene, [BOX] * 20 + [grown(BOX)])
    assert np.all(np.isfinite(features)) and np.all(features[:, : N_CELLS * CELL_CHANNELS] == 0)
    volume = accumulate_cell_volume(scene, 0.0, np.array([0.1, 0.1, 0.1]))
    assert volume.shape == (1, 1, 1) and np.all(volume.cells == 0)


def test_shared_yaw_path_matches_single_hypotheses(box_scene: SceneFeatures) -> None:
    rng = np.random.default_rng(11)
    hypotheses = [
        Cuboid(
            'hyp', BOX.center_m + rng.normal(0, 0.15, 3), BOX.size_m * rng.uniform(0.7, 1.3), 0.4
        )
        for _ in range(20)
    ]
    together = cuboid_features(box_scene, hypotheses)  # one yaw, >= 16: binned once, shared
    alone = np.vstack([cuboid_features(box_scene, [h]) for h in hypotheses])
    assert np.count_nonzero(together[:, 0 : N_CELLS * CELL_CHANNELS : CELL_CHANNELS]) > 500
    np.testing.assert_allclose(together, alone, rtol=1e-5, atol=1e-6)


def test_view_to_camera_feature(box_scene: SceneFeatures) -> None:
    scene = box_scene
    center = np.array([0.0, 2.0, -0.5])
    facing_camera = Cuboid('hyp', center, [0.5, 0.5, 0.5], -math.pi / 2)  # heading towards -y
    facing_away = Cuboid('hyp', center, [0.5, 0.5, 0.5], math.pi / 2)
    view = cuboid_features(scene, [facing_camera, facing_away])[:, -12:-1]
    centers = np.linspace(-1, 1, 11)
    np.testing.assert_allclose(view[0], np.exp(-((-1 - centers) ** 2) / 0.5), atol=1e-6)
    np.testing.assert_allclose(view[1], np.exp(-((1 - centers) ** 2) / 0.5), atol=1e-6)


@pytest.mark.parametrize('method', ['knn', 'organized'])
def test_horizontal_plane_normals_land_in_up_bin(method: str) -> None:
    r = camera_rotation(-0.6, 0.4)
    far = Cuboid('nothing', [0.0, 30.0, 5.0], [0.1, 0.1, 0.1], 0.0)
    rgb, depth = render_box_scene(far, CAMERA, r, floor_z_m=-1.3, supersample=1)
    depth += np.random.default_rng(4).normal(0.0, 0.002, depth.shape)  # sensor-like noise
    params = CogParams(normal_method=method, max_points=20_000)
    scene = prepare_scene(rgb, depth, CAMERA, r, params=params, rng=np.random.default_rng(2))
    assert np.median(scene.normals[:, 2]) > 0.95
    patch = Cuboid('patch', [0.3, 2.0, -1.3], [1.0, 0.8, 0.2], 0.7)
    block = cells(cuboid_features(scene, [patch])[0])
    normal_mass = block[:, NORMAL_CHANNELS].sum(axis=0)
    assert normal_mass.sum() > 0
    assert normal_mass[0] > 0.97 * normal_mass.sum()


@pytest.mark.parametrize(
    'params', [CogParams(), CogParams(cells_per_axis=3, heading_cells=1)], ids=['6x6x6', '1x3x3']
)
def test_fast_cell_volume_path_matches_per_hypothesis_path(params: CogParams) -> None:
    r = camera_rotation(-0.5, 0.2, 0.1)
    scene = rendered_scene(BOX, r, floor_z_m=-1.16, supersample=2)
    volume = accumulate_cell_volume(scene, 0.7, np.array([0.11, 0.09, 0.13]), params=params)
    starts = volume.window_starts(params.cell_shape, stride=2)
    assert len(starts) > 20
    starts = starts[np.random.default_rng(1).choice(len(starts), 40, replace=False)]
    fast = window_features(volume, starts, params=params)
    windows = volume.window_cuboids(starts, params.cell_shape)
    np.testing.assert_allclose(windows[0].size_m, np.array(params.cell_shape) * volume.cell_m)
    slow = cuboid_features(scene, windows, params=params)
    assert fast.shape == (40, params.descriptor_dim)
    occupied = np.count_nonzero(fast[:, 0 : params.cells * CELL_CHANNELS : CELL_CHANNELS])
    assert occupied > (100 if params.cells == N_CELLS else 20)  # of 40 · (216 or 9) cells
    np.testing.assert_allclose(fast, slow, rtol=1e-4, atol=1e-5)
    with pytest.raises(InputError, match=r'expected 0 <= start'):
        window_features(volume, np.array([[-1, 0, 0]]), params=params)


def test_subsampling_keeps_density_scale() -> None:
    r = camera_rotation(-0.35)
    rgb, depth = render_box_scene(BOX, CAMERA, r, supersample=2)
    full = prepare_scene(rgb, depth, CAMERA, r)
    sub = prepare_scene(
        rgb, depth, CAMERA, r, params=CogParams(max_points=3000), rng=np.random.default_rng(7)
    )
    assert sub.num_points == 3000 and sub.point_weight == pytest.approx(full.num_points / 3000)
    d_full = cells(cuboid_features(full, [grown(BOX)])[0])[:, 0]
    d_sub = cells(cuboid_features(sub, [grown(BOX)])[0])[:, 0]
    assert d_sub.sum() == pytest.approx(d_full.sum(), rel=0.05)


def test_gradients_take_the_strongest_channel() -> None:
    rgb = np.zeros((5, 6, 3), np.uint8)
    rgb[:, 3:, 0] = 100  # red step along x
    rgb[3:, :, 2] = 255  # stronger blue step along y
    g = image_gradients(rgb)
    assert g.shape == (5, 6, 2) and g.dtype == np.float32
    assert g[1, 2].tolist() == pytest.approx([100 / 255, 0.0])
    assert g[2, 1].tolist() == pytest.approx([0.0, 1.0])
    # Each derivative is 0 where its filter leaves the image.
    assert np.all(g[:, 0, 0] == 0) and np.all(g[:, -1, 0] == 0)
    assert np.all(g[0, :, 1] == 0) and np.all(g[-1, :, 1] == 0)


@pytest.mark.skipif(not FRAME.is_dir(), reason='SUN RGB-D sample frame not present')
def test_sunrgbd_frame_end_to_end() -> None:
    frame = read_sunrgbd_frame(FRAME)
    params = CogParams(max_points=40_000)
    scene = prepare_sunrgbd_scene(frame, params=params, rng=np.random.default_rng(0))
    assert scene.num_points == 40_000 and scene.point_weight > 3
    chair = next(c for c in frame.objects if c.category == 'chair')
    moved = Cuboid(
        'chair', chair.center_m + np.array([-0.6, 0.3, 0.0]), chair.size_m, chair.yaw_rad
    )
    features = cuboid_features(scene, [chair, moved], params=params)
    block = cells(features[0])
    assert np.all(np.isfinite(features))
    assert chair.contains(scene.points_m).sum() > 500
    assert block[:, 0].max() > 0.05 and np.abs(block[:, COG_CHANNELS]).sum() > 1
    # Density is about the silhouette fraction covered by depth points: in [0, ~1].
    assert block[:, 0].max() < 1.5
    assert moved.contains(scene.points_m).sum() > 500
    assert cosine(features[0, :-12], features[1, :-12]) < 0.5


def test_bad_inputs_raise() -> None:
    r = camera_rotation(-0.35)
    rgb, depth = render_box_scene(BOX, CAMERA, r, supersample=1)
    with pytest.raises(ShapeError, match=r'rgb: expected shape \(240, 320, 3\), got \(240, 320\)'):
        prepare_scene(rgb[..., 0], depth, CAMERA, r)
    with pytest.raises(ShapeError, match=r'depth_m: expected shape \(240, 320\)'):
        prepare_scene(rgb, depth[:-1], CAMERA, r)
    with pytest.raises(InputError, match=r'depth_m: expected dtype in .*got int64'):
        prepare_scene(rgb, np.zeros((240, 320), np.int64), CAMERA, r)
    with pytest.raises(InputError, match=r'expected a proper rotation matrix'):
        prepare_scene(rgb, depth, CAMERA, 2 * r)
    with pytest.raises(InputError, match=r"normal_method: expected one of .*got 'pca'"):
        CogParams(normal_method='pca')
    with pytest.raises(InputError, match=r'normal_window_px: expected an odd number, got 4'):
        CogParams(normal_window_px=4)
    scene = prepare_scene(rgb, depth, CAMERA, r, params=CogParams(max_points=500))
    with pytest.raises(InputError, match=r'cuboids\[1\]: expected a Cuboid, got tuple'):
        cuboid_features(scene, [BOX, (0, 0, 0)])
    with pytest.raises(InputError, match=r'scene: expected SceneFeatures, got ndarray'):
        cuboid_features(np.zeros(3), [BOX])
    with pytest.raises(InputError, match=r'cell_m: expected 3 positive sizes'):
        accumulate_cell_volume(scene, 0.0, np.array([0.1, 0.0, 0.1]))


def test_rounded_rotations_are_snapped_and_bad_ones_rejected() -> None:
    rgb = np.zeros((40, 60, 3), np.uint8)
    depth = np.full((40, 60), 2.0)
    camera = PinholeCamera.from_intrinsics(
        np.array([[50.0, 0, 30], [0, 50.0, 20], [0, 0, 1]]), 60, 40
    )
    level = np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]])
    rounded = np.round(
        level @ np.array([[1, 0, 0], [0, 0.97982, 0.19989], [0, -0.19989, 0.97982]]), 5
    )  # like SUN RGB-D files
    scene = prepare_scene(rgb, depth, camera, rounded, params=CogParams(normal_method='organized'))
    r = scene.r_upright_optical
    np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-12)
    with pytest.raises(InputError, match='proper rotation'):
        prepare_scene(rgb, depth, camera, level * 1.1)
    with pytest.raises(InputError, match='proper rotation'):
        prepare_scene(rgb, depth, camera, -level)  # a reflection
