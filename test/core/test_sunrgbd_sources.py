"""Processed (VoteNet) frames turned back into depth images reproduce their point clouds."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial import cKDTree

from cog_ros.core.datasets.sunrgbd import depth_mm_to_upright_points
from cog_ros.core.datasets.sunrgbd_processed import (
    find_processed_frames,
    processed_to_sunrgbd_frame,
    read_processed_frame,
)
from cog_ros.core.datasets.sunrgbd_sources import sunrgbd_frame_sources
from cog_ros.core.datasets.sunrgbd_votenet_rgbd import find_votenet_rgbd_frames
from cog_ros.core.errors import DatasetError

SUN = Path(__file__).resolve().parents[2].parent / 'shared' / 'data' / 'sunrgbd'
PROCESSED = SUN / 'processed_votenet_mmdet3d'
VOTENET_RGBD = SUN / 'votenet_rgbd'
needs_votenet_rgbd = pytest.mark.skipif(
    not VOTENET_RGBD.is_dir(), reason=f'{VOTENET_RGBD} not present'
)


@pytest.mark.parametrize('frame_id', ['000001', '000004'])
def test_depth_image_reproduces_the_points(frame_id: str) -> None:
    processed = read_processed_frame(PROCESSED, frame_id)
    frame = processed_to_sunrgbd_frame(processed)
    points, _ = depth_mm_to_upright_points(frame.depth_mm, frame.camera, frame.r_tilt)
    # Every point had its own pixel (one depth sample per pixel in the source)...
    assert len(points) == len(processed.points_upright)
    # ...and comes back to within the millimetre rounding of the PNG.
    distance, _ = cKDTree(processed.points_upright).query(points[::20])
    assert np.percentile(distance, 99) < 1e-3
    for box in frame.objects:
        assert box.contains(points).sum() == pytest.approx(
            box.contains(processed.points_upright.astype(np.float64)).sum(), abs=5
        )


def test_sources_list_raw_and_processed_frames(tmp_path: Path) -> None:
    names = list(sunrgbd_frame_sources(SUN))
    assert 'SUNRGBD/kv1/b3dodata/img_0063' in names
    processed = [n for n in names if n.startswith('processed_votenet_mmdet3d/sunrgbd_trainval/')]
    assert len(processed) == len(find_processed_frames(PROCESSED)) == 4
    frame = sunrgbd_frame_sources(SUN)[processed[0]]()
    assert frame.depth_mm.dtype == np.uint16 and frame.objects
    with pytest.raises(DatasetError, match='no SUN RGB-D frame folder'):
        sunrgbd_frame_sources(tmp_path)


@needs_votenet_rgbd
def test_sources_list_the_votenet_rgbd_frames_by_stable_names() -> None:
    names = list(sunrgbd_frame_sources(SUN))
    ours = [n for n in names if n.startswith('votenet_rgbd/')]
    assert len(ours) == 27 and ours[0] == 'votenet_rgbd/000001'
    assert ours == [f'votenet_rgbd/{i}' for i in find_votenet_rgbd_frames(VOTENET_RGBD)]
    assert names == list(sunrgbd_frame_sources(SUN))
    # The folder as the root keeps the names; the other kinds are still listed before it.
    assert list(sunrgbd_frame_sources(VOTENET_RGBD)) == ours
    assert names.index('SUNRGBD/kv1/b3dodata/img_0063') < names.index(ours[0])
    frame = sunrgbd_frame_sources(SUN)['votenet_rgbd/000002']()
    assert frame.name == 'votenet_rgbd/000002' and len(frame.objects) == 2


@needs_votenet_rgbd
def test_two_frames_with_one_name_are_refused(tmp_path: Path) -> None:
    folder = tmp_path / 'v'
    for relative in ('image/000001.jpg', 'depth/000001.png', 'calib/000001.txt'):
        (folder / relative).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(VOTENET_RGBD / relative, folder / relative)
    raw = SUN / 'SUNRGBD' / 'kv2' / 'align_kv2' / '2014-12-18_11-31-54_260595134347'
    shutil.copytree(raw, folder / '000001')  # a raw frame folder also named v/000001
    with pytest.raises(DatasetError, match="both named 'v/000001'"):
        sunrgbd_frame_sources(tmp_path)
