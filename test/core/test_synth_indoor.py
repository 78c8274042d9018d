"""Synthetic indoor frames: SUN RGB-D layout round trip, geometry vs depth, sensor model."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from cog_ros.core.datasets.sunrgbd import (
    decode_sunrgbd_depth,
    depth_mm_to_upright_points,
    find_sunrgbd_frames,
    read_sunrgbd_frame,
)
from cog_ros.core.errors import InputError
from cog_ros.core.scene3d import Cuboid
from cog_ros.core.synthetic.indoor.camera import SENSORS
from cog_ros.core.synthetic.indoor.generate import (
    synthesize_indoor_frame,
    write_synthetic_indoor_frame,
)

REPO = Path(__file__).resolve().parents[2]
DATA = REPO.parent / 'shared' / 'data'
SUN = DATA / 'sunrgbd' / 'SUNRGBD'
SEED = 4242
SCALE = 0.3
# one frame per sensor and a few room types
CASES = (
    ('kv1', 'office'),
    ('kv2', 'bedroom'),
    ('realsense', 'living_room'),
    ('xtion', 'kitchen'),
    ('kv1', 'bathroom'),
    ('kv2', 'conference_room'),
)


@pytest.fixture(scope='module')
def written(tmp_path_factory):
    root = tmp_path_factory.mktemp('synth')
    out = []
    for index, (sensor, room) in enumerate(CASES):
        result = synthesize_indoor_frame(
            SEED, index, sensor=sensor, room_type=room, image_scale=SCALE
        )
        folder = write_synthetic_indoor_frame(root, result)
        out.append((result, folder, read_sunrgbd_frame(folder)))
    return out


def _stem(folder: Path) -> str:
    return folder.name


def test_frames_read_back_with_the_sunrgbd_reader(written):
    for result, folder, frame in written:
        src = result.frame
        assert folder.parent.name == 'synthetic' and folder.parent.parent.name == src.sensor
        assert frame.name == src.name and frame.sensor == src.sensor
        assert frame.scene == src.scene
        np.testing.assert_array_equal(frame.depth_mm, src.depth_mm)
        np.testing.assert_allclose(frame.camera.k, src.camera.k, atol=1e-12)
        np.testing.assert_allclose(frame.r_tilt, src.r_tilt, atol=1e-12)
        assert np.abs(frame.rgb.astype(int) - src.rgb).mean() < 8  # JPEG of a noisy image
        assert [c.category for c in frame.objects] == [c.category for c in src.objects]
        for a, b in zip(frame.objects, src.objects):
            np.testing.assert_allclose(a.center_m, b.center_m, atol=1e-9)
            np.testing.assert_allclose(a.size_m, b.size_m, atol=1e-9)
            assert np.cos(a.yaw_rad - b.yaw_rad) == pytest.approx(1.0, abs=1e-12)
        np.testing.assert_allclose(
            frame.layout.floor_polygon_xy_m, src.layout.floor_polygon_xy_m, atol=1e-9
        )
        assert frame.layout.floor_z_m == pytest.approx(src.layout.floor_z_m)
        stem = _stem(folder)
        instance = cv2.imread(str(folder / 'instance' / f'{stem}.png'), cv2.IMREAD_UNCHANGED)
        assert instance.dtype == np.uint16
        np.testing.assert_array_equal(instance, result.instance)
        assert instance.max() == len(frame.objects)
        gt = cv2.imread(str(folder / 'depth_gt' / f'{stem}.png'), cv2.IMREAD_UNCHANGED)
        np.testing.assert_array_equal(decode_sunrgbd_depth(gt), result.depth_true_mm)
        support = json.loads((folder / 'support.json').read_text())
        assert [o['category'] for o in support['objects']] == [c.category for c in frame.objects]
        parts = json.loads((folder / 'parts.json').read_text())
        assert len(parts['objects']) == len(frame.objects)
    assert {f.sensor for _, _, f in written} == set(SENSORS)
    assert len(find_sunrgbd_frames(written[0][1].parents[2])) == len(CASES)


def test_sensor_intrinsics_are_those_of_the_real_frames():
    kv2 = SUN / 'kv2' / 'align_kv2' / '2014-12-18_11-31-54_260595134347'
    for sensor, folder in (('kv1', SUN / 'kv1' / 'b3dodata' / 'img_0063'), ('kv2', kv2)):
        real = read_sunrgbd_frame(folder)
        camera = SENSORS[sensor].camera()
        assert (camera.width_px, camera.height_px) == (real.camera.width_px, real.camera.height_px)
        np.testing.assert_allclose(camera.k, real.camera.k, atol=1e-9)


def test_noise_free_depth_of_each_object_lies_inside_its_box(written):
    """The exact check of the conventions: K with 1-based pixel centres, Rtilt, polygons."""
    for result, _, frame in written:
        points = depth_mm_to_upright_points(
            result.depth_true_mm, frame.camera, frame.r_tilt, max_depth_m=None
        )
        owner = result.instance.reshape(-1)[points.pixel_index]
        for k, box in enumerate(frame.objects):
            grown = Cuboid(box.category, box.center_m, box.size_m + 0.004, box.yaw_rad)
            own = points.points_m[owner == k + 1]
            assert len(own) > 0 and grown.contains(own).all(), (frame.name, box.category)


def test_every_annotated_box_holds_sensor_depth_points(written):
    fractions = []
    for result, _, frame in written:
        points = depth_mm_to_upright_points(frame.depth_mm, frame.camera, frame.r_tilt)
        owner = result.instance.reshape(-1)[points.pixel_index]
        for k, box in enumerate(frame.objects):
            inside = int(box.contains(points.points_m).sum())
            own = int(np.sum(owner == k + 1))
            assert own >= 12
            assert inside >= max(5, 0.1 * own), (frame.name, box.category, inside, own)
            fractions.append(box.contains(points.points_m[owner == k + 1]).mean())
    assert np.median(fractions) > 0.6


def test_layout_encloses_the_scene(written):
    on_walls = []
    for result, _, frame in written:
        points = depth_mm_to_upright_points(
            result.depth_true_mm, frame.camera, frame.r_tilt, max_depth_m=None
        ).points_m
        lay = frame.layout
        assert points[:, 2].min() >= lay.floor_z_m - 0.06  # floor slab is 5 cm thick
        assert np.mean(points[:, 2] < lay.floor_z_m - 0.005) < 0.001
        assert points[:, 2].max() <= lay.ceiling_z_m + 0.06
        poly = lay.floor_polygon_xy_m.astype(np.float32).reshape(-1, 1, 2)
        sample = points[:: max(1, len(points) // 2000)]
        dist = [cv2.pointPolygonTest(poly, (float(x), float(y)), True) for x, y, _ in sample]
        assert min(dist) > -0.005
        on_walls.append(np.mean(np.abs(dist) < 0.005))
    assert np.mean(on_walls) > 0.05  # walls are seen, on the polygon edges


def test_small_objects_rest_on_their_supporters_in_the_files(written):
    seen = 0
    for _, folder, frame in written:
        support = json.loads((folder / 'support.json').read_text())
        for box, rec in zip(frame.objects, support['objects']):
            assert box.z_min_m == pytest.approx(rec['rests_on_z_m'], abs=0.01)
            if rec['rests_on'] == 'floor':
                assert box.z_min_m == pytest.approx(frame.layout.floor_z_m, abs=0.01)
                continue
            seen += 1
            assert rec['rests_on'] == rec['supporter_box']['category']
            if rec['supported_by'] is None:
                continue
            sup = support['objects'][rec['supported_by']]
            surface = next(
                s for s in sup['support_surfaces'] if s['name'] == rec['rests_on_surface']
            )
            assert surface['z_m'] == pytest.approx(box.z_min_m, abs=0.01)
            poly = np.asarray(surface['polygon_xy_m'], dtype=np.float32).reshape(-1, 1, 2)
            centre = (float(box.center_m[0]), float(box.center_m[1]))
            assert cv2.pointPolygonTest(poly, centre, True) >= -1e-6
        for rec in support['objects']:
            if rec['support_z_m'] is not None:
                assert rec['bottom_z_m'] < rec['support_z_m'] <= rec['top_z_m'] + 1e-9
    assert seen >= 3


def test_kinect_v1_depth_is_quantised_in_eighth_pixel_disparities(written):
    result = next(r for r, _, f in written if f.sensor == 'kv1')
    z = result.frame.depth_mm.astype(np.float64) / 1000.0
    far = z > 2.0
    assert far.sum() > 100
    steps = 8 * 580.0 * 0.075 / z[far]
    assert np.mean(np.abs(steps - np.round(steps)) < 0.1) > 0.95


def test_depth_noise_grows_with_range_and_edges_lose_depth(written):
    for result, _, frame in written:
        z = frame.depth_mm.astype(np.float64)
        gt = result.depth_true_mm.astype(np.float64)
        both = (z > 0) & (gt > 0)
        err = np.abs(z - gt)[both]
        near, far = gt[both] < 1500, gt[both] > 3000
        if near.sum() > 50 and far.sum() > 50:
            assert np.median(err[far]) > np.median(err[near])
        lost = (gt > 0) & (z == 0)
        assert 0.005 < lost.sum() / (gt > 0).sum() < 0.5
        if frame.sensor != 'kv2':  # shadow bands: holes concentrate at depth edges
            edges = cv2.morphologyEx(
                gt.astype(np.float32), cv2.MORPH_GRADIENT, np.ones((3, 3), np.uint8)
            ) > 0.04 * np.maximum(gt, 1)
            assert lost[edges].mean() > 2 * lost[~edges].mean()


def test_object_boundaries_are_image_edges(written):
    ratios = []
    for result, _, frame in written:
        grey = cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2GRAY).astype(np.float32)
        mag = np.hypot(cv2.Sobel(grey, cv2.CV_32F, 1, 0), cv2.Sobel(grey, cv2.CV_32F, 0, 1))
        inst = result.instance.astype(np.float32)
        boundary = cv2.morphologyEx(inst, cv2.MORPH_GRADIENT, np.ones((3, 3), np.uint8)) > 0
        ratios.append(mag[boundary].mean() / mag[~boundary].mean())
    assert np.median(ratios) > 1.5


def test_frames_are_deterministic_for_a_seed_and_index(tmp_path):
    a = synthesize_indoor_frame(SEED, 17, image_scale=0.2)
    b = synthesize_indoor_frame(SEED, 17, image_scale=0.2)
    assert a.frame.depth_mm.tobytes() == b.frame.depth_mm.tobytes()
    assert a.frame.rgb.tobytes() == b.frame.rgb.tobytes()
    assert a.support == b.support and a.parts == b.parts
    fa = write_synthetic_indoor_frame(tmp_path / 'a', a)
    fb = write_synthetic_indoor_frame(tmp_path / 'b', b)
    for rel in (
        'annotation3Dfinal/index.json',
        'annotation3Dlayout/index.json',
        'support.json',
        f'depth/{fa.name}.png',
        f'instance/{fa.name}.png',
    ):
        assert (fa / rel).read_bytes() == (fb / rel).read_bytes(), rel
    c = synthesize_indoor_frame(SEED, 18, image_scale=0.2)
    assert c.support['objects'] != a.support['objects']
    assert c.frame.depth_mm.tobytes() != a.frame.depth_mm.tobytes()


def test_a_frame_without_annotated_objects_keeps_the_standard_files(tmp_path):
    result = synthesize_indoor_frame(SEED, 3, image_scale=0.1, min_valid_px=10**9)
    assert result.frame.objects == () and result.support['objects'] == []
    assert not result.instance.any()
    frame = read_sunrgbd_frame(write_synthetic_indoor_frame(tmp_path, result))
    assert frame.objects == () and frame.layout is not None


def test_bad_arguments_are_rejected(tmp_path):
    with pytest.raises(InputError, match='image_scale: expected a value in'):
        synthesize_indoor_frame(1, 0, image_scale=2.0)
    result = synthesize_indoor_frame(1, 0, image_scale=0.1)
    write_synthetic_indoor_frame(tmp_path, result)
    with pytest.raises(InputError, match='expected a new or empty folder'):
        write_synthetic_indoor_frame(tmp_path, result)
