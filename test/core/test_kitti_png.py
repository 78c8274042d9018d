"""KITTI 2015 disparity / flow PNG codecs against hand-made files and the real GT PNGs."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from cog_ros.core.datasets.kitti_png import (
    read_kitti_disparity_png,
    read_kitti_flow_png,
    write_kitti_disparity_png,
    write_kitti_flow_png,
)
from cog_ros.core.errors import DatasetError, ShapeError

REPO = Path(__file__).resolve().parents[2]
DATA = REPO.parent / 'shared' / 'data'
TRAINING = DATA / 'kitti_scene_flow_2015' / 'training'
NAN = np.nan


def test_disparity_png_round_trip_at_png_precision(tmp_path):
    rng = np.random.default_rng(0)
    d = np.round(rng.uniform(0.5, 200.0, (7, 9)) * 256) / 256
    d[rng.random(d.shape) < 0.3] = NAN
    path = tmp_path / 'd.png'
    write_kitti_disparity_png(path, d)
    back = read_kitti_disparity_png(path)
    assert back.dtype == np.float32 and back.shape == d.shape
    np.testing.assert_array_equal(back, d.astype(np.float32))


def test_disparity_png_writer_clamps_like_the_devkit(tmp_path):
    path = tmp_path / 'd.png'
    write_kitti_disparity_png(path, np.array([[0.0, 1e-4, 1000.0, -2.0, NAN, 10.999]]))
    raw = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    # 0 and tiny disparities stay valid (value 1), negatives are the devkit's invalid marker.
    np.testing.assert_array_equal(raw, [[1, 1, 65535, 0, 0, 2815]])


def test_flow_png_channel_order_from_a_raw_file(tmp_path):
    raw = np.zeros((1, 2, 3), np.uint16)
    raw[0, 0] = (1, 2**15 + 2 * 64, 2**15 - 3 * 64)  # B=valid, G=v, R=u (OpenCV order)
    raw[0, 1] = (0, 2**15 + 64, 2**15 + 64)
    path = tmp_path / 'f.png'
    cv2.imwrite(str(path), raw)
    flow = read_kitti_flow_png(path)
    np.testing.assert_array_equal(flow[0, 0], [-3.0, 2.0])
    assert np.isnan(flow[0, 1]).all()


def test_flow_png_round_trip_and_clamping(tmp_path):
    rng = np.random.default_rng(1)
    f = np.round(rng.uniform(-300, 300, (6, 8, 2)) * 64) / 64
    f[rng.random((6, 8)) < 0.25] = NAN
    f[0, 0] = (600.0, -600.0)
    path = tmp_path / 'f.png'
    write_kitti_flow_png(path, f)
    back = read_kitti_flow_png(path)
    expected = f.astype(np.float32)
    expected[0, 0] = ((65535 - 2**15) / 64, -512.0)
    np.testing.assert_array_equal(back, expected)


def test_real_gt_pngs_decode_plausibly():
    d = read_kitti_disparity_png(TRAINING / 'disp_occ_0' / '000003_10.png')
    f = read_kitti_flow_png(TRAINING / 'flow_occ' / '000003_10.png')
    assert d.shape == (375, 1242) and f.shape == (375, 1242, 2)
    assert 0.15 < np.isfinite(d).mean() < 0.3
    assert np.nanmin(d) > 5.0 and np.nanmax(d) < 117.0
    assert np.nanmax(np.abs(f)) < 103.0


def test_png_errors_name_the_file(tmp_path):
    missing = tmp_path / 'missing.png'
    with pytest.raises(DatasetError, match=r'missing\.png: file not found'):
        read_kitti_disparity_png(missing)
    garbage = tmp_path / 'garbage.png'
    garbage.write_bytes(b'not a png')
    with pytest.raises(DatasetError, match=r'garbage\.png: cannot decode'):
        read_kitti_flow_png(garbage)
    eight_bit = tmp_path / 'eight.png'
    cv2.imwrite(str(eight_bit), np.zeros((2, 2), np.uint8))
    with pytest.raises(DatasetError, match=r'eight\.png: expected 16-bit PNG, got dtype uint8'):
        read_kitti_disparity_png(eight_bit)
    with pytest.raises(DatasetError, match=r'000002_10.png: expected 1 channel\(s\), got 3'):
        read_kitti_disparity_png(TRAINING / 'flow_occ' / '000002_10.png')
    with pytest.raises(DatasetError, match=r'expected 3 channel\(s\), got 1'):
        read_kitti_flow_png(TRAINING / 'disp_occ_0' / '000002_10.png')
    with pytest.raises(DatasetError, match='no_dir'):
        write_kitti_disparity_png(tmp_path / 'no_dir' / 'd.png', np.ones((2, 2)))
    with pytest.raises(ShapeError, match=r"flow_px: expected shape \('\*', '\*', 2\)"):
        write_kitti_flow_png(tmp_path / 'f.png', np.ones((2, 2)))
