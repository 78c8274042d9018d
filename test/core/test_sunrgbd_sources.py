"""Processed (VoteNet) frames turned back into depth images reproduce their point clouds."""

from __future__ import annotations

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
from cog_ros.core.errors import DatasetError

SUN = Path(__file__).resolve().parents[2].parent / 'shared' / 'data' / 'sunrgbd'
PROCESSED = SUN / 'processed_votenet_mmdet3d'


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
