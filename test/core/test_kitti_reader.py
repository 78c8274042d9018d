"""KITTI 2015 scene-flow reader: real samples, synthetic folders and error cases."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

from cog_ros.core.datasets.kitti import (
    GROUND_TRUTH_KEYS,
    find_kitti_frames,
    read_kitti_calib_cam_to_cam,
    read_kitti_frame,
)
from cog_ros.core.datasets.kitti_png import write_kitti_disparity_png, write_kitti_flow_png
from cog_ros.core.errors import DatasetError

REPO = Path(__file__).resolve().parents[2]
DATA = REPO.parent / 'shared' / 'data'
KITTI = DATA / 'kitti_scene_flow_2015'
PARTIAL = DATA / 'kitti_scene_flow_2015_partial'
CALIB_2011_09_26 = KITTI / 'training' / 'calib_cam_to_cam' / '000002.txt'


_P2 = '7.215377e+02 0 6.095593e+02 4.485728e+01 0 7.215377e+02 1.728540e+02 2.163791e-01 0 0 1 2.745884e-03'  # noqa: E501
_P3 = '7.215377e+02 0 6.095593e+02 -3.395242e+02 0 7.215377e+02 1.728540e+02 2.199936e+00 0 0 1 2.729905e-03'  # noqa: E501


def _calib_text(p2: str = _P2, p3: str | None = _P3) -> str:
    lines = [
        'calib_time: 09-Jan-2012 13:57:47',
        'S_rect_02: 1.242000e+03 3.750000e+02',
        f'P_rect_02: {p2}',
    ]
    if p3 is not None:
        lines.append(f'P_rect_03: {p3}')
    return '\n'.join(lines)


def _gray(rgb: np.ndarray) -> np.ndarray:
    return cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY).astype(np.float32)


def _warp_error(reference: np.ndarray, other: np.ndarray, du: np.ndarray, dv: np.ndarray) -> float:
    """Mean |reference(x) - other(x + (du, dv))| over pixels where du, dv are finite."""
    h, w = reference.shape
    v, u = np.mgrid[0:h, 0:w].astype(np.float32)
    valid = np.isfinite(du) & np.isfinite(dv)
    map_u = np.where(valid, u + du, -1).astype(np.float32)
    map_v = np.where(valid, v + dv, -1).astype(np.float32)
    warped = cv2.remap(other, map_u, map_v, cv2.INTER_LINEAR, borderValue=np.nan)
    inside = valid & np.isfinite(warped)
    return float(np.abs(reference - warped)[inside].mean())


def _consistency(
    reference: np.ndarray, other: np.ndarray, du: np.ndarray, dv: np.ndarray
) -> tuple[float, float]:
    """Warp error with the GT and with the GT offset by (7, 3) px (the PROVENANCE control)."""
    return (_warp_error(reference, other, du, dv), _warp_error(reference, other, du + 7, dv + 3))


# --- real samples ---------------------------------------------------------------------------


def test_find_kitti_frames_accepts_dataset_or_split_folder():
    assert find_kitti_frames(KITTI) == ['000002', '000003']
    assert find_kitti_frames(KITTI / 'training') == ['000002', '000003']
    assert find_kitti_frames(PARTIAL) == ['000046']


@pytest.mark.parametrize('frame_id', ['000002', '000003'])
def test_real_frame_images_calibration_and_ground_truth(frame_id):
    frame = read_kitti_frame(KITTI, frame_id)
    assert frame.frame_id == frame_id
    for image in (frame.left_0, frame.right_0, frame.left_1, frame.right_1):
        assert image is not None and image.shape == (375, 1242, 3) and image.dtype == np.uint8
    left, right = frame.stereo.left, frame.stereo.right
    assert (left.width_px, left.height_px) == (1242, 375)
    assert frame.stereo.focal_px == pytest.approx(721.5377)
    assert frame.stereo.baseline_m == pytest.approx(0.5327, abs=1e-4)
    assert (left.cx, left.cy) == pytest.approx((609.5593, 172.854))
    assert left.tx == 0 and left.p[1, 3] == 0 and left.p[2, 3] == 0
    assert right.tx == pytest.approx(-384.38, abs=0.01)
    gt = frame.ground_truth
    assert sorted(gt) == sorted(k for k in GROUND_TRUTH_KEYS if k != 'obj_map')
    for key in ('disp_occ_0', 'disp_noc_0', 'disp_occ_1', 'disp_noc_1'):
        assert gt[key].shape == (375, 1242) and gt[key].dtype == np.float32
        assert 0.15 < np.isfinite(gt[key]).mean() < 0.30
        assert np.nanmin(gt[key]) > 3 and np.nanmax(gt[key]) < 130
    for key in ('flow_occ', 'flow_noc'):
        assert gt[key].shape == (375, 1242, 2)
        assert 0.15 < np.isfinite(gt[key][..., 0]).mean() < 0.30
    noc, occ = np.isfinite(gt['disp_noc_0']), np.isfinite(gt['disp_occ_0'])
    assert not np.any(noc & ~occ)  # noc is a subset of occ


@pytest.mark.parametrize('frame_id', ['000002', '000003'])
def test_ground_truth_is_photometrically_consistent(frame_id):
    frame = read_kitti_frame(KITTI, frame_id)
    left0, right0, left1 = _gray(frame.left_0), _gray(frame.right_0), _gray(frame.left_1)
    gt = frame.ground_truth
    disparity, flow = gt['disp_occ_0'], gt['flow_occ']
    stereo, control = _consistency(left0, right0, -disparity, np.zeros_like(disparity))
    assert stereo < 0.6 * control
    motion, control = _consistency(left0, left1, flow[..., 0], flow[..., 1])
    assert motion < 0.6 * control
    # disp_occ_1 is the t=11 disparity at the reference pixel: right_1 at x + flow - d1.
    d1 = gt['disp_occ_1']
    scene, control = _consistency(left0, _gray(frame.right_1), flow[..., 0] - d1, flow[..., 1])
    assert scene < 0.6 * control


def test_partial_frame_needs_a_calibration_fallback():
    missing = PARTIAL / 'training' / 'calib_cam_to_cam' / '000046.txt'
    with pytest.raises(DatasetError, match=re.escape(str(missing)) + '.*--calib'):
        read_kitti_frame(PARTIAL, '000046')
    frame = read_kitti_frame(PARTIAL / 'training', '000046', calib_fallback=CALIB_2011_09_26)
    assert frame.left_1 is None and frame.right_1 is None
    assert list(frame.ground_truth) == ['disp_occ_0']
    assert frame.stereo.baseline_m == pytest.approx(0.5327, abs=1e-4)
    disparity = frame.ground_truth['disp_occ_0']
    assert 0.10 < np.isfinite(disparity).mean() < 0.13
    error, control = _consistency(
        _gray(frame.left_0), _gray(frame.right_0), -disparity, np.zeros_like(disparity)
    )
    assert error < 0.6 * control


def test_calib_parser_reads_every_numeric_key():
    calib = read_kitti_calib_cam_to_cam(CALIB_2011_09_26)
    assert 'calib_time' not in calib
    assert calib['P_rect_02'].shape == (12,) and calib['S_rect_02'].tolist() == [1242, 375]
    assert calib['corner_dist'].tolist() == [0.0995]
    for cam in ('00', '01', '02', '03'):
        assert calib[f'K_{cam}'].shape == (9,) and calib[f'R_rect_{cam}'].shape == (9,)


# --- synthetic folders ----------------------------------------------------------------------


def _synthetic_dataset(root: Path, rng: np.random.Generator, *, with_t11: bool = True) -> dict:
    h, w = 20, 30
    base = root / 'training'
    for folder in ('image_2', 'image_3', 'calib_cam_to_cam', 'disp_occ_0', 'flow_noc', 'obj_map'):
        (base / folder).mkdir(parents=True)
    times = (10, 11) if with_t11 else (10,)
    images = {}
    for folder in ('image_2', 'image_3'):
        for t in times:
            rgb = rng.integers(0, 256, size=(h, w, 3)).astype(np.uint8)
            bgr = cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)
            cv2.imwrite(str(base / folder / f'000007_{t}.png'), bgr)
            images[folder, t] = rgb
    (base / 'calib_cam_to_cam' / '000007.txt').write_text(_calib_text())
    disparity = rng.uniform(1, 80, size=(h, w)).astype(np.float32)
    disparity[rng.random((h, w)) < 0.5] = np.nan
    flow = rng.uniform(-20, 20, size=(h, w, 2)).astype(np.float32)
    flow[rng.random((h, w)) < 0.3] = np.nan
    obj_map = rng.integers(0, 4, size=(h, w)).astype(np.uint8)
    write_kitti_disparity_png(base / 'disp_occ_0' / '000007_10.png', disparity)
    write_kitti_flow_png(base / 'flow_noc' / '000007_10.png', flow)
    cv2.imwrite(str(base / 'obj_map' / '000007_10.png'), obj_map)
    return {'base': base, 'images': images, 'disp': disparity, 'flow': flow, 'obj_map': obj_map}


def test_synthetic_frame_reads_back_images_and_ground_truth(tmp_path):
    made = _synthetic_dataset(tmp_path, np.random.default_rng(0))
    assert find_kitti_frames(tmp_path) == ['000007']
    frame = read_kitti_frame(tmp_path, '000007')
    np.testing.assert_array_equal(frame.left_0, made['images']['image_2', 10])  # RGB, not BGR
    np.testing.assert_array_equal(frame.right_1, made['images']['image_3', 11])
    assert (frame.stereo.left.width_px, frame.stereo.left.height_px) == (30, 20)  # not S_rect
    assert sorted(frame.ground_truth) == ['disp_occ_0', 'flow_noc', 'obj_map']
    disparity = frame.ground_truth['disp_occ_0']
    np.testing.assert_array_equal(np.isnan(disparity), np.isnan(made['disp']))
    np.testing.assert_allclose(disparity, made['disp'], atol=1 / 256)
    np.testing.assert_allclose(frame.ground_truth['flow_noc'], made['flow'], atol=1 / 64)
    obj_map = frame.ground_truth['obj_map']
    assert obj_map.dtype == np.uint8
    np.testing.assert_array_equal(obj_map, made['obj_map'])


def test_missing_t11_images_give_none(tmp_path):
    _synthetic_dataset(tmp_path, np.random.default_rng(1), with_t11=False)
    frame = read_kitti_frame(tmp_path, '000007')
    assert frame.left_1 is None and frame.right_1 is None


def test_missing_and_mismatched_files_raise(tmp_path):
    made = _synthetic_dataset(tmp_path, np.random.default_rng(2))
    base = made['base']
    (base / 'image_3' / '000007_11.png').unlink()
    with pytest.raises(DatasetError, match=r'image_3/000007_11\.png: file not found'):
        read_kitti_frame(tmp_path, '000007')
    (base / 'image_2' / '000007_11.png').unlink()
    cv2.imwrite(str(base / 'disp_occ_0' / '000007_10.png'), np.ones((5, 5), dtype=np.uint16))
    with pytest.raises(DatasetError, match=r'disp_occ_0/000007_10\.png: size \(5, 5\) differs'):
        read_kitti_frame(tmp_path, '000007')
    shutil.rmtree(base / 'disp_occ_0')
    (base / 'image_3' / '000007_10.png').unlink()
    # Still listed: reading it names the missing file rather than skipping the frame silently.
    assert find_kitti_frames(tmp_path) == ['000007']
    with pytest.raises(DatasetError, match=r'image_3/000007_10\.png: file not found'):
        read_kitti_frame(tmp_path, '000007')
    (base / 'image_2' / '000007_10.png').unlink()
    assert find_kitti_frames(tmp_path) == []
    with pytest.raises(DatasetError, match='image_2'):
        find_kitti_frames(tmp_path / 'nowhere')


@pytest.mark.parametrize(
    ('text', 'message'),
    [
        (_calib_text(p3=None), r'missing key P_rect_03'),
        (_calib_text(p3='1 2 3'), r'P_rect_03 expected 12 numbers'),
        (_calib_text(p3=_P3.replace('-3.395242e+02', 'abc')), r'missing key P_rect_03'),
        (_calib_text(p3=_P3.replace('7.215377e+02', '7.0e+02', 1)), 'different intrinsics'),
        (_calib_text(p3=_P2), 'baseline'),
        ('calib_time: now\nR: 1 0 0 0 1 0 0 0 1', r'no P_rect_02 / P_rect_03'),
    ],
)
def test_malformed_calibration_names_the_file(tmp_path, text, message):
    _synthetic_dataset(tmp_path, np.random.default_rng(3))
    path = tmp_path / 'training' / 'calib_cam_to_cam' / '000007.txt'
    path.write_text(text)
    with pytest.raises(DatasetError, match=re.escape(str(path)) + '.*' + message):
        read_kitti_frame(tmp_path, '000007')


def test_calib_fallback_is_only_used_when_the_frame_has_none(tmp_path):
    _synthetic_dataset(tmp_path, np.random.default_rng(4))
    fallback = tmp_path / 'fallback.txt'
    fallback.write_text(_calib_text(p3=_P3.replace('-3.395242e+02', '-6.0e+02')))
    frame = read_kitti_frame(tmp_path, '000007', calib_fallback=fallback)
    assert frame.stereo.baseline_m == pytest.approx(0.5327, abs=1e-4)
    (tmp_path / 'training' / 'calib_cam_to_cam' / '000007.txt').unlink()
    frame = read_kitti_frame(tmp_path, '000007', calib_fallback=fallback)
    assert frame.stereo.baseline_m == pytest.approx((44.85728 + 600) / 721.5377)
    with pytest.raises(DatasetError, match=re.escape(str(tmp_path / 'missing.txt'))):
        read_kitti_frame(tmp_path, '000007', calib_fallback=tmp_path / 'missing.txt')
