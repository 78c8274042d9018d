"""DisparityImage conventions: invalid = min - 1, valid_window, f and t, round trip."""

from __future__ import annotations

import numpy as np
import pytest
from stereo_msgs.msg import DisparityImage

from cog_ros.core.camera import StereoCamera
from cog_ros.core.errors import InputError, ShapeError
from msg_adapters.disparity import disparity_msg_to_array, disparity_to_msg, valid_bounding_box
from msg_adapters.errors import MessageContentError, UnsupportedEncodingError
from msg_adapters.header import stamp_to_ns
from msg_adapters.image import array_to_image, image_to_array

H, W = 12, 16
STEREO = StereoCamera.from_focal_baseline(720.0, 0.54, 7.5, 5.5, W, H)


def sample_disparity(rng: np.random.Generator) -> np.ndarray:
    disparity = np.full((H, W), np.nan, np.float32)
    disparity[2:9, 3:14] = rng.uniform(1.0, 60.0, (7, 11))
    disparity[2, 3] = 0.5  # below min_disparity 1.0: invalid
    disparity[4, 5] = np.inf
    disparity[8, 13] = 1.0  # exactly min_disparity: valid
    return disparity


def test_message_conventions():
    rng = np.random.default_rng(4)
    disparity = sample_disparity(rng)
    msg = disparity_to_msg(
        disparity,
        STEREO,
        min_disparity_px=1.0,
        max_disparity_px=64.0,
        frame_id='left_optical',
        stamp_ns=123,
    )
    assert isinstance(msg, DisparityImage)
    assert msg.image.encoding == '32FC1'
    assert msg.header.frame_id == msg.image.header.frame_id == 'left_optical'
    assert stamp_to_ns(msg.image.header.stamp) == 123
    assert msg.f == pytest.approx(720.0) and msg.t == pytest.approx(0.54)
    assert (msg.min_disparity, msg.max_disparity) == (1.0, 64.0)
    assert msg.delta_d == pytest.approx(1 / 16)
    pixels = image_to_array(msg.image)
    assert np.all(np.isfinite(pixels))
    invalid = ~(np.isfinite(disparity) & (disparity >= 1.0))
    assert np.all(pixels[invalid] == 0.0)  # min_disparity - 1
    np.testing.assert_array_equal(pixels[~invalid], disparity[~invalid])
    window = msg.valid_window
    # Valid pixels: rows 2..8, columns 3..13, but (2, 3) is invalid; (2, 4) and (3, 3) are not.
    assert (window.x_offset, window.y_offset, window.width, window.height) == (3, 2, 11, 7)


def test_valid_window_is_the_bounding_box_of_valid_pixels():
    valid = np.zeros((H, W), bool)
    valid[5, 9] = valid[7, 2] = True
    assert valid_bounding_box(valid) == (2, 5, 8, 3)
    assert valid_bounding_box(np.zeros((H, W), bool)) == (0, 0, 0, 0)
    assert valid_bounding_box(np.ones((H, W), bool)) == (0, 0, W, H)


def test_all_invalid_gives_an_empty_window():
    msg = disparity_to_msg(
        np.full((H, W), np.nan), STEREO, min_disparity_px=0.0, max_disparity_px=32.0
    )
    assert (msg.valid_window.width, msg.valid_window.height) == (0, 0)
    assert np.all(image_to_array(msg.image) == -1.0)


def test_round_trip_with_negative_min_disparity():
    rng = np.random.default_rng(9)
    disparity = rng.uniform(-8.0, 40.0, (H, W)).astype(np.float32)
    disparity[rng.random((H, W)) < 0.2] = np.nan
    msg = disparity_to_msg(
        disparity, STEREO, min_disparity_px=-4.0, max_disparity_px=60.0, delta_d_px=0.25
    )
    assert np.all(image_to_array(msg.image)[disparity < -4.0] == -5.0)
    data = disparity_msg_to_array(msg)
    expected = np.where(disparity >= -4.0, disparity, np.nan)
    np.testing.assert_array_equal(data.disparity_px, expected)
    assert data.disparity_px.dtype == np.float32 and data.disparity_px.flags.writeable
    assert data.focal_px == pytest.approx(720.0) and data.baseline_m == pytest.approx(0.54)
    assert (data.min_disparity_px, data.max_disparity_px, data.delta_d_px) == (-4.0, 60.0, 0.25)
    assert data.valid_window == (
        msg.valid_window.x_offset,
        msg.valid_window.y_offset,
        msg.valid_window.width,
        msg.valid_window.height,
    )


def test_depth_from_decoded_message():
    disparity = np.full((H, W), 36.0, np.float32)
    disparity[0, 0] = np.nan
    disparity[0, 1] = 0.0
    data = disparity_msg_to_array(
        disparity_to_msg(disparity, STEREO, min_disparity_px=0.0, max_disparity_px=64.0)
    )
    depth = data.depth_m()
    assert np.isnan(depth[0, 0]) and np.isnan(depth[0, 1])
    np.testing.assert_allclose(depth[1:], 720.0 * 0.54 / 36.0, rtol=1e-6)


def test_values_above_max_are_kept():
    disparity = np.full((H, W), 80.0)
    msg = disparity_to_msg(disparity, STEREO, min_disparity_px=0.0, max_disparity_px=64.0)
    np.testing.assert_array_equal(disparity_msg_to_array(msg).disparity_px, disparity)


def test_builder_errors():
    expected = r'expected the stereo image size \(12, 16\), got \(12, 15\)'
    with pytest.raises(ShapeError, match=expected):
        disparity_to_msg(np.zeros((H, W - 1)), STEREO, min_disparity_px=0, max_disparity_px=8)
    with pytest.raises(InputError, match='float dtype, got int16'):
        disparity_to_msg(
            np.zeros((H, W), np.int16), STEREO, min_disparity_px=0, max_disparity_px=8
        )
    with pytest.raises(InputError, match=r'min_disparity_px < max_disparity_px, got 8 \.\. 8'):
        disparity_to_msg(np.zeros((H, W)), STEREO, min_disparity_px=8, max_disparity_px=8)
    with pytest.raises(InputError, match='delta_d_px must be positive'):
        disparity_to_msg(
            np.zeros((H, W)), STEREO, min_disparity_px=0, max_disparity_px=8, delta_d_px=0
        )


def test_decoder_errors():
    msg = disparity_to_msg(np.ones((H, W)), STEREO, min_disparity_px=0, max_disparity_px=8)
    msg.t = 0.0
    with pytest.raises(MessageContentError, match=r'positive f and t, got f=720\.0 px, t=0\.0 m'):
        disparity_msg_to_array(msg)
    msg = DisparityImage(f=1.0, t=1.0)
    msg.image = array_to_image(np.zeros((2, 2), np.uint16), '16UC1')
    with pytest.raises(UnsupportedEncodingError, match="'16UC1'; supported: 32FC1"):
        disparity_msg_to_array(msg)
