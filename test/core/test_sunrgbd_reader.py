"""SUN RGB-D readers: raw per-frame layout (+ writer) and the VoteNet-processed form."""

from __future__ import annotations

import json
import math
import re
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

from cog_ros.core.camera import PinholeCamera
from cog_ros.core.datasets.sunrgbd import (
    SunRgbdFrame,
    decode_sunrgbd_depth,
    depth_mm_to_upright_points,
    encode_sunrgbd_depth,
    find_sunrgbd_frames,
    gravity_from_r_tilt,
    optical_to_upright,
    read_sunrgbd_frame,
    upright_to_optical,
    write_sunrgbd_frame,
)
from cog_ros.core.datasets.sunrgbd_processed import (
    find_processed_frames,
    read_processed_frame,
    read_processed_labels,
)
from cog_ros.core.errors import DatasetError, InputError
from cog_ros.core.scene3d import Cuboid, RoomLayout

REPO = Path(__file__).resolve().parents[2]
DATA = REPO.parent / 'shared' / 'data'
SUN = DATA / 'sunrgbd'
IMG_0063 = SUN / 'SUNRGBD' / 'kv1' / 'b3dodata' / 'img_0063'
KV2 = SUN / 'SUNRGBD' / 'kv2' / 'align_kv2' / '2014-12-18_11-31-54_260595134347'
PROCESSED = SUN / 'processed_votenet_mmdet3d'
VOTES = SUN / 'processed_votenet_pc_bbox_votes'


def _rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    rvec = np.asarray(axis, dtype=np.float64) / np.linalg.norm(axis) * angle
    return cv2.Rodrigues(rvec)[0]


def _angle_diff(a: float, b: float) -> float:
    return abs(math.remainder(a - b, 2 * math.pi))


def _synthetic_frame(rng: np.random.Generator) -> SunRgbdFrame:
    h, w = 48, 64
    k = np.array([[55.5, 0, 31.7], [0, 56.25, 23.1], [0, 0, 1]])
    depth = rng.integers(0, 9000, size=(h, w)).astype(np.uint16)
    depth[rng.random((h, w)) < 0.2] = 0
    objects = (
        Cuboid('chair', [0.3, 2.1, -0.8], [0.5, 0.6, 0.9], 0.4),
        Cuboid('night_stand', [-1.0, 3.0, -1.0], [0.4, 0.45, 0.5], -2.9),
    )
    layout = RoomLayout(np.array([[-2.0, 0.5], [2.5, 0.5], [2.5, 5.0], [-2.0, 5.0]]), -1.3, 1.2)
    v, u = np.mgrid[0:h, 0:w]
    rgb = np.stack([u * 4, v * 5, np.full_like(u, 128)], axis=-1).astype(np.uint8)
    return SunRgbdFrame(
        name='kv2/synthetic/frame_0001',
        sensor='kv2',
        rgb=rgb,
        depth_mm=depth,
        camera=PinholeCamera.from_intrinsics(k, w, h),
        r_tilt=_rotation(rng.normal(size=3) * [1, 1, 0], 0.2),
        scene='bedroom',
        objects=objects,
        layout=layout,
    )


# --- raw frames: real samples ---------------------------------------------------------------


def test_find_sunrgbd_frames_lists_both_raw_frames_sorted():
    frames = find_sunrgbd_frames(SUN)
    assert frames == [IMG_0063, KV2]
    assert find_sunrgbd_frames(IMG_0063) == [IMG_0063]


def test_img_0063_image_depth_and_calibration():
    frame = read_sunrgbd_frame(IMG_0063)
    assert frame.name == 'kv1/b3dodata/img_0063'
    assert frame.sensor == 'kv1'
    assert frame.scene == 'office'
    assert frame.rgb.shape == (427, 561, 3) and frame.rgb.dtype == np.uint8
    assert (frame.camera.width_px, frame.camera.height_px) == (561, 427)
    np.testing.assert_allclose(
        [frame.camera.fx, frame.camera.fy, frame.camera.cx, frame.camera.cy],
        [520.532, 520.7444, 277.9258, 215.115],
    )
    valid = frame.depth_mm > 0
    assert frame.depth_mm.dtype == np.uint16
    assert valid.mean() == pytest.approx(0.677, abs=0.005)
    assert (frame.depth_mm[valid].min(), frame.depth_mm[valid].max()) == (1430, 2525)
    # File [E | 0] converted as the toolbox does: Rtilt = T E T^T (here [0,1] and [0,2] swap).
    np.testing.assert_allclose(
        frame.r_tilt,
        [
            [0.999681, 0.002537, -0.025146],
            [0.002537, 0.979854, 0.199699],
            [0.025146, -0.199699, 0.979535],
        ],
    )
    bfx = read_sunrgbd_frame(IMG_0063, depth='bfx')
    assert (bfx.depth_mm > 0).all()


def test_img_0063_boxes_contain_depth_points_and_layout_bounds_them():
    frame = read_sunrgbd_frame(IMG_0063)
    assert [c.category for c in frame.objects] == [
        'bookshelf',
        'bookshelf',
        'chair',
        'projector',
        'books',
        'books',
        'switch',
    ]
    points = depth_mm_to_upright_points(frame.depth_mm, frame.camera, frame.r_tilt).points_m
    counts = {c.category: int(c.contains(points).sum()) for c in frame.objects}
    assert all(int(c.contains(points).sum()) > 500 for c in frame.objects)
    assert 5_000 < counts['chair'] < 50_000  # PROVENANCE: ~19.6k (unconverted Rtilt)
    assert 2_000 < counts['projector'] < 10_000
    chair = frame.objects[2]
    np.testing.assert_allclose([chair.z_min_m, chair.z_max_m], [-1.0772727, -0.2318182], atol=1e-6)
    layout = frame.layout
    assert layout is not None and layout.floor_polygon_xy_m.shape == (8, 2)
    assert (layout.floor_z_m, layout.ceiling_z_m) == (-1.2, 0.87)
    assert np.mean(points[:, 2] < layout.floor_z_m - 0.10) < 0.01
    assert np.mean(points[:, 2] > layout.ceiling_z_m + 0.10) < 0.01


def test_kv2_frame_reads_without_annotations():
    frame = read_sunrgbd_frame(KV2)
    assert frame.sensor == 'kv2'
    assert frame.name == 'kv2/align_kv2/2014-12-18_11-31-54_260595134347'
    assert frame.rgb.shape == (530, 730, 3)
    np.testing.assert_allclose(frame.camera.k, [[529.5, 0, 365], [0, 529.5, 265], [0, 0, 1]])
    assert frame.objects == () and frame.layout is None
    assert (frame.depth_mm > 0).mean() == pytest.approx(0.866, abs=0.005)
    # The camera looks down: gravity has a positive forward (optical z) component.
    gravity = gravity_from_r_tilt(frame.r_tilt)
    assert gravity[1] > 0.9 and gravity[2] > 0.3


# --- raw frames: codecs and geometry --------------------------------------------------------


def test_depth_codec_is_an_exact_bit_rotation():
    every = np.arange(65536, dtype=np.uint16)
    np.testing.assert_array_equal(decode_sunrgbd_depth(encode_sunrgbd_depth(every)), every)
    assert decode_sunrgbd_depth(np.array([1430 << 3], dtype=np.uint16))[0] == 1430
    assert encode_sunrgbd_depth(np.array([0xE001], dtype=np.uint16))[0] == 0x000F
    with pytest.raises(InputError, match='uint16'):
        decode_sunrgbd_depth(np.zeros(3, dtype=np.int32))


def test_upright_optical_round_trip_and_gravity():
    rng = np.random.default_rng(3)
    r_tilt = _rotation(rng.normal(size=3), 0.3)
    points = rng.normal(size=(50, 3))
    up = optical_to_upright(points, r_tilt)
    np.testing.assert_allclose(upright_to_optical(up, r_tilt), points, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(up, axis=1), np.linalg.norm(points, axis=1))
    # Untilted: optical +y (down) is upright -z, optical +z (forward) is upright +y.
    np.testing.assert_allclose(
        optical_to_upright(np.eye(3), np.eye(3)), [[1, 0, 0], [0, 0, -1], [0, 1, 0]]
    )
    np.testing.assert_allclose(gravity_from_r_tilt(np.eye(3)), [0, 1, 0])
    g = gravity_from_r_tilt(r_tilt)
    np.testing.assert_allclose(optical_to_upright(g[None], r_tilt)[0], [0, 0, -1], atol=1e-12)


def test_depth_points_use_the_one_based_toolbox_grid_and_clamp_at_8_m():
    k = np.array([[100.0, 0, 3.0], [0, 100.0, 2.0], [0, 0, 1]])
    camera = PinholeCamera.from_intrinsics(k, 6, 4)
    depth = np.zeros((4, 6), dtype=np.uint16)
    depth[1, 2] = 2000  # 1-based (u, v) = (3, 2) = the principal point
    depth[3, 5] = 9000
    result = depth_mm_to_upright_points(depth, camera, np.eye(3))
    np.testing.assert_array_equal(result.pixel_index, [1 * 6 + 2, 3 * 6 + 5])
    np.testing.assert_allclose(result.points_m[0], [0.0, 2.0, 0.0])
    np.testing.assert_allclose(result.points_m[1], [8 * 3 / 100, 8.0, -8 * 2 / 100])
    zero_based = depth_mm_to_upright_points(
        depth, camera, np.eye(3), first_pixel_index=0, max_depth_m=None
    )
    np.testing.assert_allclose(zero_based.points_m[1], [9 * 2 / 100, 9.0, -9 * 1 / 100])


# --- raw frames: writer round trips ---------------------------------------------------------


def _assert_same_boxes(read: tuple[Cuboid, ...], expected: tuple[Cuboid, ...]) -> None:
    assert [c.category for c in read] == [c.category for c in expected]
    for a, b in zip(read, expected):
        np.testing.assert_allclose(a.center_m, b.center_m, atol=1e-9)
        np.testing.assert_allclose(a.size_m, b.size_m, atol=1e-9)
        assert _angle_diff(a.yaw_rad, b.yaw_rad) < 1e-9


def test_write_then_read_round_trips_a_synthetic_frame(tmp_path):
    frame = _synthetic_frame(np.random.default_rng(7))
    write_sunrgbd_frame(tmp_path / 'frame_0001', frame)
    back = read_sunrgbd_frame(tmp_path / 'frame_0001')
    np.testing.assert_array_equal(back.depth_mm, frame.depth_mm)
    np.testing.assert_allclose(back.camera.k, frame.camera.k, atol=1e-12)
    np.testing.assert_allclose(back.r_tilt, frame.r_tilt, atol=1e-12)
    assert back.scene == 'bedroom' and back.name == 'frame_0001' and back.sensor == 'unknown'
    _assert_same_boxes(back.objects, frame.objects)
    assert back.layout is not None
    np.testing.assert_allclose(back.layout.floor_polygon_xy_m, frame.layout.floor_polygon_xy_m)
    assert (back.layout.floor_z_m, back.layout.ceiling_z_m) == (-1.3, 1.2)
    assert np.abs(back.rgb.astype(int) - frame.rgb).mean() < 2  # JPEG: lossy
    assert (tmp_path / 'frame_0001' / 'image' / 'frame_0001.jpg').is_file()


def test_write_then_read_round_trips_the_real_frame(tmp_path):
    frame = read_sunrgbd_frame(IMG_0063)
    target = tmp_path / 'kv1' / 'b3dodata' / 'img_0063'
    write_sunrgbd_frame(target, frame)
    back = read_sunrgbd_frame(target)
    assert back.name == frame.name and back.sensor == 'kv1'
    np.testing.assert_array_equal(back.depth_mm, frame.depth_mm)
    np.testing.assert_allclose(back.r_tilt, frame.r_tilt, atol=1e-12)
    _assert_same_boxes(back.objects, frame.objects)
    assert np.abs(back.rgb.astype(int) - frame.rgb).mean() < 3


def test_reader_converts_bgr_files_to_rgb(tmp_path):
    frame = _synthetic_frame(np.random.default_rng(1))
    write_sunrgbd_frame(tmp_path / 'f', frame)
    jpg = next((tmp_path / 'f' / 'image').glob('*.jpg'))
    bgr = np.zeros((48, 64, 3), dtype=np.uint8)
    bgr[..., 2] = 250  # pure red in OpenCV's BGR order
    cv2.imwrite(str(jpg), bgr)
    rgb = read_sunrgbd_frame(tmp_path / 'f').rgb
    assert rgb[..., 0].min() > 240 and rgb[..., 1:].max() < 10


def test_writer_refuses_a_non_empty_folder(tmp_path):
    (tmp_path / 'old.txt').write_text('x')
    with pytest.raises(InputError, match='empty folder'):
        write_sunrgbd_frame(tmp_path, _synthetic_frame(np.random.default_rng(2)))


# --- raw frames: annotation details and errors ----------------------------------------------


def _written(tmp_path: Path) -> Path:
    folder = tmp_path / 'frame'
    write_sunrgbd_frame(folder, _synthetic_frame(np.random.default_rng(5)))
    return folder


def test_annotation_nulls_labels_and_walls(tmp_path):
    folder = _written(tmp_path)
    path = folder / 'annotation3Dfinal' / 'index.json'
    doc = json.loads(path.read_text())
    chair, stand = doc['objects']
    chair['name'] = ' chair:office chair'
    wall = {'name': 'wall', 'polygon': stand['polygon']}
    doc['objects'] = [None, chair, {'name': 'lamp', 'polygon': []}, wall, stand, None]
    path.write_text(json.dumps(doc))
    assert [c.category for c in read_sunrgbd_frame(folder).objects] == ['chair', 'night_stand']


def test_annotation_names_the_extrinsics_file_else_last_sorted(tmp_path):
    folder = _written(tmp_path)
    other = _rotation([1, 0, 0], 0.5)
    (folder / 'extrinsics' / '29990101000000.txt').write_text(
        '\n'.join(' '.join(map(str, row)) + ' 0' for row in other)
    )
    named = read_sunrgbd_frame(folder).r_tilt
    assert not np.allclose(named, other)
    shutil.rmtree(folder / 'annotation3Dfinal')
    shutil.rmtree(folder / 'annotation3Dlayout')
    np.testing.assert_allclose(read_sunrgbd_frame(folder).r_tilt, other)  # x-rotation: T-invariant


@pytest.mark.parametrize('missing', ['image', 'depth', 'intrinsics.txt', 'extrinsics'])
def test_missing_parts_name_the_path(tmp_path, missing):
    folder = _written(tmp_path)
    target = folder / missing
    if target.is_dir():
        shutil.rmtree(target)
    else:
        target.unlink()
    with pytest.raises(DatasetError, match=re.escape(str(target))):
        read_sunrgbd_frame(folder)
    with pytest.raises(DatasetError, match='depth_bfx'):
        read_sunrgbd_frame(_written(tmp_path / 'other'), depth='bfx')


@pytest.mark.parametrize(
    ('relative', 'content', 'message'),
    [
        ('intrinsics.txt', '1 0 2\n0 1 2\n0 0', r'intrinsics\.txt: expected 9 numbers'),
        ('intrinsics.txt', '1 0 2 0 1 2 0 0 one', r'intrinsics\.txt: expected a 3x3 intrinsic'),
        ('intrinsics.txt', '0 0 2 0 1 2 0 0 1', r'intrinsics\.txt: .*focal lengths >= '),
        ('annotation3Dfinal/index.json', '{"objects": [', r'index\.json: malformed JSON'),
        (
            'annotation3Dfinal/index.json',
            '{"objects": 3}',
            r'index\.json: expected .*"objects" list',
        ),
        (
            'annotation3Dfinal/index.json',
            '{"objects": [{"name": "bed", "polygon": [{"X": [1]}]}]}',
            r'object 0: expected polygon\[0\]',
        ),
        (
            'annotation3Dlayout/index.json',
            '{"objects": [{"name": "room", "polygon": [{"X": [0, 1, 1], "Z": [0, 0, 1], '
            '"Ymin": 1, "Ymax": -1}]}]}',
            r'room object 0: expected ceiling_z_m > floor_z_m',
        ),
    ],
)
def test_malformed_files_name_the_file_and_the_expectation(tmp_path, relative, content, message):
    folder = _written(tmp_path)
    (folder / relative).write_text(content)
    with pytest.raises(DatasetError, match=message):
        read_sunrgbd_frame(folder)


def test_extrinsics_must_be_a_rotation(tmp_path):
    folder = _written(tmp_path)
    path = next((folder / 'extrinsics').glob('*.txt'))
    path.write_text('1 0 0 0\n0 2 0 0\n0 0 1 0\n')
    with pytest.raises(DatasetError, match=re.escape(f'{path}: expected a rotation')):
        read_sunrgbd_frame(folder)


def test_frame_checks_shapes_against_the_camera():
    frame = _synthetic_frame(np.random.default_rng(4))
    with pytest.raises(InputError, match='depth_mm'):
        SunRgbdFrame(
            frame.name, frame.sensor, frame.rgb, frame.depth_mm[:, :-1], frame.camera, frame.r_tilt
        )
    with pytest.raises(InputError, match='r_tilt'):
        SunRgbdFrame(
            frame.name, frame.sensor, frame.rgb, frame.depth_mm, frame.camera, 2 * np.eye(3)
        )


# --- VoteNet-processed frames ---------------------------------------------------------------


def test_find_processed_frames_accepts_either_root():
    ids = ['000001', '000002', '000003', '000004']
    assert find_processed_frames(PROCESSED) == ids
    assert find_processed_frames(PROCESSED / 'sunrgbd_trainval') == ids


def test_processed_frame_1_reads_points_calib_and_boxes():
    frame = read_processed_frame(PROCESSED, '000001', labels='v2')
    assert frame.rgb.shape == (530, 730, 3)
    assert frame.points_upright.shape == (280961, 3) and frame.points_upright.dtype == np.float32
    assert frame.point_colors.min() >= 0 and frame.point_colors.max() <= 1
    np.testing.assert_allclose(frame.camera.k, [[529.5, 0, 365], [0, 529.5, 265], [0, 0, 1]])
    np.testing.assert_allclose(frame.r_tilt[0], [0.97959, 0.012593, -0.20061])
    counts = {
        c.category: int(c.contains(frame.points_upright.astype(np.float64)).sum())
        for c in frame.objects
    }
    assert list(counts) == ['bed', 'night_stand', 'ottoman', 'dresser_mirror', 'dresser', 'lamp']
    assert 14_000 < counts['bed'] < 22_000  # PROVENANCE: 19k
    assert counts['dresser'] == pytest.approx(72_000, rel=0.05)
    assert counts['lamp'] == pytest.approx(187, rel=0.2)
    bed = frame.objects[0]
    np.testing.assert_allclose(bed.center_m, [1.047307, 4.168696, -0.246859])
    np.testing.assert_allclose(bed.size_m, 2 * np.array([0.943792, 1.151035, 0.984807]))
    v1 = read_processed_frame(PROCESSED, '000001')
    assert [c.category for c in v1.objects] == list(counts)[:5]


@pytest.mark.parametrize('frame_id', ['000001', '000002', '000003', '000004'])
def test_every_processed_box_contains_points(frame_id):
    frame = read_processed_frame(PROCESSED, frame_id)
    points = frame.points_upright.astype(np.float64)
    assert frame.objects
    assert all(c.contains(points).sum() > 100 for c in frame.objects)


@pytest.mark.parametrize('version', ['v1', 'v2'])
def test_box_convention_matches_votenet_in_box_masks(version):
    votes_dir = VOTES / f'sunrgbd_pc_bbox_votes_50k_{version}_val'
    points = np.load(votes_dir / '000001_pc.npz', allow_pickle=False)['pc'][:, :3]
    in_box = np.load(votes_dir / '000001_votes.npz', allow_pickle=False)['point_votes'][:, 0] > 0
    frame = read_processed_frame(PROCESSED, '000001', labels=version)
    mask = np.zeros(len(points), dtype=bool)
    for cuboid in frame.objects:
        if cuboid.category in ('bed', 'night_stand', 'dresser'):  # VoteNet's classes here
            mask |= cuboid.contains(points.astype(np.float64))
    assert in_box.sum() > 10_000
    assert np.mean(mask == in_box) > 0.999


def test_processed_points_reproject_onto_the_one_based_pixel_grid():
    frame = read_processed_frame(PROCESSED, '000002')
    optical = upright_to_optical(frame.points_upright, frame.r_tilt)
    uv = frame.camera.project(optical)
    assert np.abs(uv - np.round(uv)).mean() < 0.01
    assert uv[:, 0].min() == pytest.approx(1, abs=0.01)
    assert uv[:, 0].max() == pytest.approx(730, abs=0.01)


def _toolbox_label_line(category: str, corners: np.ndarray, z_min: float, z_max: float) -> str:
    # Label fields as readframeSUNRGBD.m + extract_rgbd_data_v2.m derive them from a polygon.
    centroid = 0.5 * (corners[0] + corners[2])
    coeffs = [
        np.linalg.norm(corners[1] - corners[0]) / 2,
        np.linalg.norm(corners[2] - corners[1]) / 2,
        (z_max - z_min) / 2,
    ]
    orientation = 0.5 * (corners[0] + corners[1]) - centroid
    orientation /= np.linalg.norm(orientation)
    values = [0, 0, 10, 10, *centroid, (z_min + z_max) / 2, *coeffs, *orientation]
    return category + ' ' + ' '.join(repr(float(v)) for v in values)


@pytest.mark.parametrize('clockwise', [False, True])
def test_processed_labels_give_the_raw_readers_box(tmp_path, clockwise):
    rng = np.random.default_rng(11)
    for trial in range(5):
        box = Cuboid(
            'bed',
            [*rng.normal(size=2), 0.1],
            rng.uniform(0.3, 2.0, size=3),
            rng.uniform(-math.pi, math.pi),
        )
        corners = box.corners_bev()
        if clockwise:
            corners = corners[::-1]
        raw = Cuboid.from_floor_polygon('bed', corners, box.z_min_m, box.z_max_m)
        path = tmp_path / f'{trial}.txt'
        path.write_text(_toolbox_label_line('bed', corners, box.z_min_m, box.z_max_m) + '\n')
        (parsed,) = read_processed_labels(path)
        np.testing.assert_allclose(parsed.center_m, raw.center_m, atol=1e-9)
        np.testing.assert_allclose(parsed.size_m, raw.size_m, atol=1e-9)
        # Same box: the heading agrees modulo pi (exactly for counter-clockwise polygons).
        assert _angle_diff(2 * parsed.yaw_rad, 2 * raw.yaw_rad) < 1e-9
        if not clockwise:
            assert _angle_diff(parsed.yaw_rad, raw.yaw_rad) < 1e-9


@pytest.mark.parametrize(
    ('content', 'message'),
    [
        ('bed 1 2 3 4 1 2 3 0.5 0.5 0.5 1\n', r'1\.txt:1: expected 13 fields'),
        ('bed 1 2 3 4 1 2 3 0.5 0.5 0.5 1 x\n', r'1\.txt:1: expected numbers'),
        ('\nbed 1 2 3 4 1 2 3 0.5 0.5 0.5 0 0\n', r'1\.txt:2: orientation vector'),
        ('bed 1 2 3 4 1 2 3 0.5 0 0.5 1 0\n', r'1\.txt:1: size_m must be positive'),
    ],
)
def test_malformed_processed_labels(tmp_path, content, message):
    (tmp_path / '1.txt').write_text(content)
    with pytest.raises(DatasetError, match=message):
        read_processed_labels(tmp_path / '1.txt')


def test_processed_errors(tmp_path):
    root = tmp_path / 'sunrgbd_trainval'
    shutil.copytree(
        PROCESSED / 'sunrgbd_trainval',
        root,
        ignore=shutil.ignore_patterns('lidar', '00000[234].*'),
    )
    with pytest.raises(InputError, match='labels'):
        read_processed_frame(tmp_path, '000001', labels='v3')
    (root / 'calib' / '000001.txt').write_text('1 0 0 0 1 0 0 0 1\n')
    with pytest.raises(DatasetError, match=r'000001\.txt: expected 2 lines of 9 numbers'):
        read_processed_frame(tmp_path, '000001')
    (root / 'depth' / '000001.mat').write_bytes(b'not a mat file')
    shutil.copy(PROCESSED / 'sunrgbd_trainval' / 'calib' / '000001.txt', root / 'calib')
    with pytest.raises(DatasetError, match=r'000001\.mat'):
        read_processed_frame(tmp_path, '000001')
    shutil.copy(PROCESSED / 'sunrgbd_trainval' / 'depth' / '000001.mat', root / 'depth')
    (root / 'label_v1' / '000001.txt').unlink()
    with pytest.raises(DatasetError, match=r'label_v1/000001\.txt: file not found'):
        read_processed_frame(tmp_path, '000001', labels='v1')
    with pytest.raises(DatasetError, match='depth'):
        find_processed_frames(tmp_path / 'nowhere')
