"""The votenet_rgbd reader: real SUN RGB-D RGB-D frames of the VoteNet index with v1 boxes."""

from __future__ import annotations

import math
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial import cKDTree

from cog_ros.core.datasets.sunrgbd import depth_mm_to_upright_points
from cog_ros.core.datasets.sunrgbd_processed import (
    cuboid_from_votenet,
    read_processed_frame,
    read_votenet_calib,
)
from cog_ros.core.datasets.sunrgbd_votenet_rgbd import (
    VOTENET_V1_CLASSES,
    find_votenet_rgbd_folders,
    find_votenet_rgbd_frames,
    read_votenet_boxes,
    read_votenet_rgbd_frame,
)
from cog_ros.core.errors import DatasetError, InputError

SUN = Path(__file__).resolve().parents[2].parent / 'shared' / 'data' / 'sunrgbd'
VOTENET_RGBD = SUN / 'votenet_rgbd'
PROCESSED = SUN / 'processed_votenet_mmdet3d'
needs_data = pytest.mark.skipif(not VOTENET_RGBD.is_dir(), reason=f'{VOTENET_RGBD} not present')
# PROVENANCE.md: beds, night stands and dressers in 000001-000007, no boxes in the others.
BOX_COUNTS = {'000001': 3, '000002': 2, '000003': 3, '000004': 2, '000005': 1, '000006': 3}
BOX_COUNTS['000007'] = 1
XTION = [f'{i:06d}' for i in range(2839, 2854)]


def _rotz(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def test_cuboid_from_votenet_has_votenets_corners() -> None:
    rng = np.random.default_rng(3)
    signs = np.array([[x, y, z] for z in (-1, 1) for x, y in ((-1, -1), (1, -1), (1, 1), (-1, 1))])
    for _ in range(20):
        center, half = rng.normal(size=3), rng.uniform(0.1, 1.5, size=3)
        heading = rng.uniform(-2 * math.pi, 2 * math.pi)
        # VoteNet's my_compute_box_3d: rotz(-heading) @ (±l, ±w, ±h) + centre.
        expected = (signs * half) @ _rotz(-heading).T + center
        cuboid = cuboid_from_votenet('bed', center, half, heading)
        distance, _ = cKDTree(expected).query(cuboid.corners())
        assert distance.max() < 1e-9
        assert -math.pi <= cuboid.yaw_rad <= math.pi
    with pytest.raises(InputError, match='expected 3 values'):
        cuboid_from_votenet('bed', center, half[:2], 0.0)
    with pytest.raises(InputError, match='size_m must be positive'):
        cuboid_from_votenet('bed', center, [1.0, 0.0, 1.0], 0.0)
    with pytest.raises(InputError, match='heading_rad'):
        cuboid_from_votenet('bed', center, half, math.nan)


@needs_data
def test_frames_are_listed_with_their_box_counts() -> None:
    assert find_votenet_rgbd_folders(SUN) == [VOTENET_RGBD]
    ids = find_votenet_rgbd_frames(VOTENET_RGBD)
    assert len(ids) == 27 and ids == sorted(ids)
    assert ids[:7] == list(BOX_COUNTS) and ids[-15:] == XTION
    for frame_id in ids:
        frame = read_votenet_rgbd_frame(VOTENET_RGBD, frame_id)
        assert frame.name == f'votenet_rgbd/{frame_id}'
        assert frame.rgb.shape == (530, 730, 3) and frame.depth_mm.shape == (530, 730)
        assert len(frame.objects) == BOX_COUNTS.get(frame_id, 0), frame_id
        assert frame.annotated == (frame_id in BOX_COUNTS)  # no box file: unlabelled, not empty
        assert frame.sensor == ('xtion' if frame_id in XTION else 'kv2')
        assert {c.category for c in frame.objects} <= {'bed', 'night_stand', 'dresser'}
        if frame.objects:
            assert frame.objects[0].category == 'bed'


@needs_data
@pytest.mark.parametrize('frame_id', list(BOX_COUNTS))
def test_depth_lands_on_the_votenet_cloud_and_boxes_hold_points(frame_id: str) -> None:
    frame = read_votenet_rgbd_frame(VOTENET_RGBD, frame_id)
    cloud = np.load(VOTENET_RGBD / 'votenet_v1' / f'{frame_id}_pc.npz')['pc'][:, :3]
    cloud = cloud.astype(np.float64)
    points = depth_mm_to_upright_points(frame.depth_mm, frame.camera, frame.r_tilt).points_m
    # VoteNet's cloud is a sample of exactly these raw-depth points (float32 rounding)...
    to_depth, _ = cKDTree(points).query(cloud)
    assert np.percentile(to_depth, 99) < 1e-4
    # ...so the depth points lie within its sampling spacing (PROVENANCE: median 9-13 mm).
    to_cloud, _ = cKDTree(cloud).query(points[::7])
    assert np.median(to_cloud) < 0.02
    for box in frame.objects:
        in_cloud, in_depth = box.contains(cloud).sum(), box.contains(points).sum()
        assert in_cloud > 50, box.category
        # The cloud is a uniform sample: each box holds the same fraction of both.
        assert in_depth / len(points) == pytest.approx(in_cloud / len(cloud), rel=0.3)
        if box.category == 'bed':
            assert in_cloud > 2_000 and in_depth > 15_000


@needs_data
@pytest.mark.skipif(not PROCESSED.is_dir(), reason=f'{PROCESSED} not present')
@pytest.mark.parametrize('frame_id', ['000001', '000002', '000003', '000004'])
def test_boxes_equal_the_processed_v1_labels(frame_id: str) -> None:
    ours = read_votenet_rgbd_frame(VOTENET_RGBD, frame_id).objects
    labels = read_processed_frame(PROCESSED, frame_id, labels='v1').objects
    theirs = [c for c in labels if c.category in VOTENET_V1_CLASSES]
    assert [c.category for c in ours] == [c.category for c in theirs]
    for a, b in zip(ours, theirs):
        np.testing.assert_allclose(a.center_m, b.center_m, atol=1e-6)
        np.testing.assert_allclose(a.size_m, b.size_m, atol=1e-6)
        assert abs(math.remainder(a.yaw_rad - b.yaw_rad, 2 * math.pi)) < 1e-5


@needs_data
def test_xtion_intrinsics_are_scaled_to_the_stretched_image() -> None:
    for frame_id in ('002839', '002853'):
        _, k = read_votenet_calib(VOTENET_RGBD / 'calib' / f'{frame_id}.txt')
        camera = read_votenet_rgbd_frame(VOTENET_RGBD, frame_id).camera
        sx, sy = 730 / 640, 530 / 480
        assert (camera.width_px, camera.height_px) == (730, 530)
        assert camera.fx == pytest.approx(k[0, 0] * sx)
        assert camera.fy == pytest.approx(k[1, 1] * sy)
        # Pixel areas stretch: 1-based centres map as (c - 0.5) s + 0.5.
        assert camera.cx == pytest.approx((k[0, 2] - 0.5) * sx + 0.5)
        assert camera.cy == pytest.approx((k[1, 2] - 0.5) * sy + 0.5)
        assert abs(camera.cx - 365) < 20 and abs(camera.cy - 265) < 40
    _, k = read_votenet_calib(VOTENET_RGBD / 'calib' / '000011.txt')
    np.testing.assert_array_equal(read_votenet_rgbd_frame(VOTENET_RGBD, '000011').camera.k, k)


@needs_data
def test_raw_depth_by_default_filled_depth_on_request() -> None:
    raw = read_votenet_rgbd_frame(VOTENET_RGBD, '000001')
    filled = read_votenet_rgbd_frame(VOTENET_RGBD, '000001', depth='bfx')
    assert 0.5 < np.mean(raw.depth_mm > 0) < 0.95 and np.all(filled.depth_mm > 0)
    valid = raw.depth_mm > 0
    assert np.median(np.abs(raw.depth_mm[valid].astype(int) - filled.depth_mm[valid])) < 20
    with pytest.raises(InputError, match='depth'):
        read_votenet_rgbd_frame(VOTENET_RGBD, '000001', depth='filled')


def _copy_frames(tmp_path: Path) -> Path:
    """A temporary votenet_rgbd folder with frames 000001 (with boxes) and 000011."""
    folder = tmp_path / 'votenet_rgbd'
    for frame_id in ('000001', '000011'):
        for name, suffix in (('image', 'jpg'), ('depth', 'png'), ('calib', 'txt')):
            relative = f'{name}/{frame_id}.{suffix}'
            (folder / relative).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy(VOTENET_RGBD / relative, folder / relative)
    (folder / 'votenet_v1').mkdir()
    shutil.copy(VOTENET_RGBD / 'votenet_v1' / '000001_bbox.npy', folder / 'votenet_v1')
    return folder


@needs_data
@pytest.mark.parametrize(
    ('relative', 'content', 'message'),
    [
        ('image/000001.jpg', None, r'image/000001\.jpg: file not found'),
        ('depth/000001.png', None, r'depth/000001\.png: file not found'),
        ('calib/000001.txt', None, r'calib/000001\.txt: file not found'),
        ('image/000001.jpg', b'not a jpeg', r'000001\.jpg: cannot decode'),
        ('depth/000001.png', b'\x89PNG broken', r'000001\.png: expected a single-channel uint16'),
        ('calib/000001.txt', b'1 0 0 0 1 0 0 0 1\n', r'000001\.txt: expected 2 lines of 9'),
        ('votenet_v1/000001_bbox.npy', b'garbage', r'000001_bbox\.npy: not a readable \.npy'),
    ],
)
def test_missing_or_corrupt_files_name_the_file(
    tmp_path: Path, relative: str, content: bytes | None, message: str
) -> None:
    folder = _copy_frames(tmp_path)
    assert find_votenet_rgbd_frames(folder) == ['000001', '000011']
    if content is None:
        (folder / relative).unlink()
    else:
        (folder / relative).write_bytes(content)
    # Still listed, not silently skipped.
    assert find_votenet_rgbd_frames(folder) == ['000001', '000011']
    with pytest.raises(DatasetError, match=message):
        read_votenet_rgbd_frame(folder, '000001')


@needs_data
def test_malformed_boxes_and_a_frame_without_boxes(tmp_path: Path) -> None:
    folder = _copy_frames(tmp_path)
    path = folder / 'votenet_v1' / '000001_bbox.npy'
    boxes = np.load(path)
    np.save(path, boxes[:, :7])
    with pytest.raises(DatasetError, match=re.escape(r'expected shape (K, 8)')):
        read_votenet_boxes(path)
    bad = boxes.copy()
    bad[1, 7] = 10
    np.save(path, bad)
    with pytest.raises(DatasetError, match=r'box 1: expected a class id 0\.\.9, got 10'):
        read_votenet_rgbd_frame(folder, '000001')
    bad = boxes.copy()
    bad[2, 4] = 0
    np.save(path, bad)
    with pytest.raises(DatasetError, match='box 2: size_m must be positive'):
        read_votenet_boxes(path)
    np.save(path, np.zeros((0, 8)))
    assert read_votenet_boxes(path) == ()
    assert read_votenet_rgbd_frame(folder, '000001').annotated  # annotated, with no box
    path.unlink()
    frame = read_votenet_rgbd_frame(folder, '000001')
    assert frame.objects == () and frame.name == 'votenet_rgbd/000001' and not frame.annotated
    with pytest.raises(DatasetError, match='expected image/, depth/'):
        find_votenet_rgbd_frames(tmp_path)
