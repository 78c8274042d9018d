"""CameraInfo <-> PinholeCamera / StereoCamera, including binning, ROI and baseline errors."""

from __future__ import annotations

import numpy as np
import pytest
from sensor_msgs.msg import CameraInfo, RegionOfInterest

from cog_ros.core.camera import PinholeCamera, StereoCamera
from msg_adapters.camera_info import (
    camera_info_to_pinhole,
    camera_infos_to_stereo,
    pinhole_to_camera_info,
)
from msg_adapters.errors import MessageContentError
from msg_adapters.header import stamp_to_ns

FX, FY, CX, CY = 600.0, 610.0, 321.5, 243.25


def full_camera(tx: float = 0.0) -> PinholeCamera:
    k = np.array([[FX, 0, CX], [0, FY, CY], [0, 0, 1]])
    p = np.hstack([k, [[tx], [0], [0]]])
    r = np.array([[1, 0, 0], [0, np.cos(0.01), -np.sin(0.01)], [0, np.sin(0.01), np.cos(0.01)]])
    return PinholeCamera(640, 480, k=k, p=p, r=r, d=[-0.2, 0.05, 0.001, -0.002, 0.0])


def assert_same_camera(a: PinholeCamera, b: PinholeCamera) -> None:
    assert (a.width_px, a.height_px, a.distortion_model) == (
        b.width_px,
        b.height_px,
        b.distortion_model,
    )
    for name in ('k', 'p', 'r', 'd'):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=0, atol=1e-12)


def test_round_trip():
    camera = full_camera(tx=-36.0)
    msg = pinhole_to_camera_info(camera, frame_id='cam_optical', stamp_ns=7_000_000_001)
    assert isinstance(msg, CameraInfo)
    assert msg.header.frame_id == 'cam_optical' and stamp_to_ns(msg.header.stamp) == 7_000_000_001
    assert (msg.binning_x, msg.binning_y, msg.roi.width) == (0, 0, 0)
    assert_same_camera(camera_info_to_pinhole(msg), camera)


@pytest.mark.parametrize(
    ('binning', 'roi'),
    [
        ((2, 2), (0, 0, 0, 0)),
        ((1, 1), (100, 50, 400, 300)),
        ((2, 4), (100, 48, 400, 300)),
        ((0, 0), (10, 20, 300, 200)),
    ],
)
def test_binning_and_roi_match_the_published_pixels(binning, roi):
    full = full_camera(tx=-60.0)
    msg = pinhole_to_camera_info(full)
    msg.binning_x, msg.binning_y = binning
    x_off, y_off, width, height = roi
    msg.roi = RegionOfInterest(x_offset=x_off, y_offset=y_off, width=width, height=height)
    camera = camera_info_to_pinhole(msg)

    bx, by = max(1, binning[0]), max(1, binning[1])
    roi_w, roi_h = (width, height) if width else (640, 480)
    assert (camera.width_px, camera.height_px) == (roi_w // bx, roi_h // by)
    assert camera.fx == pytest.approx(FX / bx) and camera.fy == pytest.approx(FY / by)
    assert camera.cx == pytest.approx((CX - x_off) / bx)
    assert camera.cy == pytest.approx((CY - y_off) / by)
    assert camera.k[0, 2] == pytest.approx((CX - x_off) / bx)
    # Synthetic ground truth: a point seen by the full camera lands on the binned/cropped pixel.
    rng = np.random.default_rng(2)
    points = rng.uniform([-1, -1, 2], [1, 1, 6], (20, 3))
    uv_full = full.project(points)
    expected = np.column_stack([(uv_full[:, 0] - x_off) / bx, (uv_full[:, 1] - y_off) / by])
    np.testing.assert_allclose(camera.project(points), expected, atol=1e-9)
    # Writing back describes the published image with no binning/ROI, and reads back the same.
    assert_same_camera(camera_info_to_pinhole(pinhole_to_camera_info(camera)), camera)


def test_binning_zero_means_one():
    msg = pinhole_to_camera_info(full_camera())
    zero = camera_info_to_pinhole(msg)
    msg.binning_x = msg.binning_y = 1
    assert_same_camera(camera_info_to_pinhole(msg), zero)


def test_all_zero_p_and_r_default_to_k_and_identity():
    msg = CameraInfo(width=64, height=48)
    msg.k = [50.0, 0, 31.5, 0, 50.0, 23.5, 0, 0, 1]
    camera = camera_info_to_pinhole(msg)
    np.testing.assert_array_equal(camera.p, np.hstack([camera.k, np.zeros((3, 1))]))
    np.testing.assert_array_equal(camera.r, np.eye(3))
    assert camera.distortion_model == 'plumb_bob' and camera.d.size == 0


def test_uncalibrated_camera_is_rejected():
    msg = CameraInfo(width=640, height=480)
    msg.header.frame_id = 'usb_cam'
    with pytest.raises(MessageContentError, match=r"uncalibrated camera.*'usb_cam'"):
        camera_info_to_pinhole(msg)


def test_empty_size_is_rejected():
    msg = pinhole_to_camera_info(full_camera())
    msg.width = msg.height = 0
    with pytest.raises(MessageContentError, match='image size is empty: 0x0'):
        camera_info_to_pinhole(msg)


def test_invalid_k_is_a_content_error():
    msg = pinhole_to_camera_info(full_camera())
    msg.k = [-600.0, 0, 320, 0, 600, 240, 0, 0, 1]
    with pytest.raises(MessageContentError, match=r'k must have focal lengths >= 0.001 px'):
        camera_info_to_pinhole(msg)


@pytest.mark.parametrize(
    ('index', 'value', 'expected'),
    [
        # K fine but P's fx zero: found by the soak.
        (0, 0.0, r'p must have focal lengths >= 0.001 px'),
        (5, 5e-324, r'p must have focal lengths >= 0.001 px'),
        (10, 0.0, r'p\[2,2\] != 0'),
        (2, 1e300, r'p has an entry beyond'),
    ],
)
def test_invalid_p_is_a_content_error(index, value, expected):
    msg = pinhole_to_camera_info(full_camera())
    p = list(msg.p)
    p[index] = value
    msg.p = p
    with pytest.raises(MessageContentError, match=expected):
        camera_info_to_pinhole(msg)


def stereo_msgs(baseline_m: float = 0.12, tx_left: float = 0.0) -> tuple[CameraInfo, CameraInfo]:
    stereo = StereoCamera.from_focal_baseline(700.0, baseline_m, 320.0, 240.0, 640, 480)
    left_p = stereo.left.p.copy()
    right_p = stereo.right.p.copy()
    left_p[0, 3] += tx_left
    right_p[0, 3] += tx_left
    left = PinholeCamera(640, 480, k=stereo.left.k, p=left_p)
    right = PinholeCamera(640, 480, k=stereo.right.k, p=right_p)
    return (
        pinhole_to_camera_info(left, frame_id='left'),
        pinhole_to_camera_info(right, frame_id='right'),
    )


def test_stereo_baseline_from_right_tx():
    stereo = camera_infos_to_stereo(*stereo_msgs(0.12))
    assert stereo.baseline_m == pytest.approx(0.12)
    assert stereo.focal_px == pytest.approx(700.0)


def test_stereo_baseline_with_nonzero_left_tx():
    # KITTI-style: both projections are relative to a third reference camera.
    stereo = camera_infos_to_stereo(*stereo_msgs(0.54, tx_left=44.9))
    assert stereo.baseline_m == pytest.approx(0.54)


def test_stereo_baseline_survives_binning():
    left, right = stereo_msgs(0.2)
    for msg in (left, right):
        msg.binning_x = msg.binning_y = 2
    stereo = camera_infos_to_stereo(left, right)
    assert stereo.baseline_m == pytest.approx(0.2)
    assert stereo.focal_px == pytest.approx(350.0)
    assert stereo.left.width_px == 320


def test_same_tx_on_both_cameras_is_a_clear_error():
    left, _ = stereo_msgs()
    with pytest.raises(MessageContentError, match=r'baseline must be positive.*same Tx'):
        camera_infos_to_stereo(left, left)


def test_swapped_cameras_are_a_clear_error():
    left, right = stereo_msgs()
    with pytest.raises(MessageContentError, match=r'got -0\.12 m.*swapped'):
        camera_infos_to_stereo(right, left)


def test_unrelated_cameras_are_not_a_rectified_pair():
    left, right = stereo_msgs()
    right.p[0] = 800.0
    with pytest.raises(MessageContentError, match='not a rectified stereo pair: P fx'):
        camera_infos_to_stereo(left, right)
    left, right = stereo_msgs()
    right.p[6] = 250.0
    with pytest.raises(MessageContentError, match='P cy differs'):
        camera_infos_to_stereo(left, right)
    left, right = stereo_msgs()
    right.width = 320
    with pytest.raises(MessageContentError, match='sizes differ'):
        camera_infos_to_stereo(left, right)
