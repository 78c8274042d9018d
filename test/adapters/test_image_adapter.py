"""Image <-> numpy: every encoding, padded rows, big-endian buffers, zero-copy, errors, depth."""

from __future__ import annotations

import array
from dataclasses import dataclass
from typing import Any

import numpy as np
import pytest
from sensor_msgs.msg import Image

from cog_ros.core.errors import InputError, ShapeError
from msg_adapters.errors import AdapterError, MessageSizeError, UnsupportedEncodingError
from msg_adapters.header import make_header, ns_to_stamp, stamp_to_ns
from msg_adapters.image import (
    ENCODINGS,
    SUPPORTED_ENCODINGS,
    array_to_image,
    depth_image_to_metres,
    image_to_array,
    metres_to_depth_image,
)

REQUIRED = ('rgb8', 'bgr8', 'mono8', 'mono16', '16UC1', '32FC1', '32FC2')


@dataclass
class DuckImage:
    """Any object with the Image field names must work (e.g. a rosbags dataclass)."""

    height: int
    width: int
    encoding: str
    is_bigendian: int
    step: int
    data: Any


def random_pixels(
    encoding: str, rng: np.random.Generator, height: int = 5, width: int = 7
) -> np.ndarray:
    enc = ENCODINGS[encoding]
    shape = enc.array_shape(height, width)
    if enc.dtype.kind == 'f':
        return (rng.standard_normal(shape) * 100).astype(enc.dtype)
    info = np.iinfo(enc.dtype)
    return rng.integers(info.min, info.max, shape, dtype=enc.dtype, endpoint=True)


def padded_message(
    pixels: np.ndarray, encoding: str, pad: int, *, big_endian: bool = False, trailing: bytes = b''
) -> DuckImage:
    """Rows of ``pixels`` each followed by ``pad`` junk bytes, built by hand."""
    order = '>' if big_endian else '<'
    rows = pixels.astype(pixels.dtype.newbyteorder(order))
    height, width = pixels.shape[:2]
    data = b''.join(row.tobytes() + b'\xab' * pad for row in rows) + trailing
    row_bytes = width * ENCODINGS[encoding].bytes_per_pixel
    return DuckImage(height, width, encoding, int(big_endian), row_bytes + pad, bytearray(data))


def test_required_encodings_are_supported():
    assert set(REQUIRED) <= set(SUPPORTED_ENCODINGS)


@pytest.mark.parametrize('encoding', SUPPORTED_ENCODINGS)
def test_round_trip_every_encoding(encoding):
    rng = np.random.default_rng(sum(map(ord, encoding)))
    pixels = random_pixels(encoding, rng)
    msg = array_to_image(pixels, encoding, frame_id='camera', stamp_ns=1_500_000_123)
    enc = ENCODINGS[encoding]
    assert isinstance(msg, Image)
    assert (msg.height, msg.width, msg.encoding, msg.is_bigendian) == (5, 7, encoding, 0)
    assert msg.step == 7 * enc.bytes_per_pixel
    assert len(msg.data) == msg.step * msg.height
    assert isinstance(msg.data, array.array)
    assert msg.header.frame_id == 'camera'
    assert stamp_to_ns(msg.header.stamp) == 1_500_000_123
    back = image_to_array(msg)
    assert back.dtype == pixels.dtype and back.shape == pixels.shape
    np.testing.assert_array_equal(back, pixels)
    assert not back.flags.writeable
    assert np.shares_memory(back, np.frombuffer(msg.data, dtype=np.uint8))


def test_single_channel_accepts_trailing_unit_axis():
    pixels = np.arange(12, dtype=np.uint16).reshape(3, 4, 1)
    back = image_to_array(array_to_image(pixels, '16UC1'))
    np.testing.assert_array_equal(back, pixels[..., 0])


def test_non_contiguous_and_big_endian_arrays_are_written_little_endian():
    rng = np.random.default_rng(3)
    pixels = random_pixels('32FC1', rng, 6, 8)
    swapped = pixels.astype('>f4')[:, ::2]
    msg = array_to_image(swapped, '32FC1')
    assert msg.is_bigendian == 0 and msg.width == 4 and msg.step == 16
    np.testing.assert_array_equal(image_to_array(msg), pixels[:, ::2])


@pytest.mark.parametrize(
    'encoding', ['mono8', 'rgb8', 'bgra8', '16UC1', '32FC1', '32FC2', '64FC1']
)
def test_padded_rows_are_a_strided_view(encoding):
    rng = np.random.default_rng(11)
    pixels = random_pixels(encoding, rng, 4, 5)
    msg = padded_message(pixels, encoding, pad=3)
    out = image_to_array(msg)
    np.testing.assert_array_equal(out, pixels)
    assert np.shares_memory(out, np.frombuffer(msg.data, dtype=np.uint8))
    assert not out.flags.writeable


@pytest.mark.parametrize(
    'encoding', ['mono16', '16UC1', '16SC1', '32SC1', '32FC1', '32FC2', '64FC1', 'rgb16']
)
@pytest.mark.parametrize('pad', [0, 2])
def test_big_endian_buffers_are_swapped_into_a_copy(encoding, pad):
    rng = np.random.default_rng(5)
    pixels = random_pixels(encoding, rng, 3, 6)
    msg = padded_message(pixels, encoding, pad=pad, big_endian=True)
    original = bytes(msg.data)
    out = image_to_array(msg)
    assert out.dtype.isnative and out.dtype == pixels.dtype
    np.testing.assert_array_equal(out, pixels)
    assert not out.flags.writeable
    assert not np.shares_memory(out, np.frombuffer(msg.data, dtype=np.uint8))
    assert bytes(msg.data) == original


def test_big_endian_flag_is_irrelevant_for_bytes():
    pixels = np.arange(24, dtype=np.uint8).reshape(2, 4, 3)
    msg = padded_message(pixels, 'rgb8', pad=0, big_endian=True)
    out = image_to_array(msg)
    np.testing.assert_array_equal(out, pixels)
    assert np.shares_memory(out, np.frombuffer(msg.data, dtype=np.uint8))


def test_message_buffer_is_never_mutated():
    rng = np.random.default_rng(8)
    pixels = random_pixels('32FC1', rng)
    msg = array_to_image(pixels, '32FC1')
    before = bytes(msg.data)
    out = image_to_array(msg)
    with pytest.raises(ValueError, match='read-only'):
        out[0, 0] = 1.0
    assert bytes(msg.data) == before
    writable = DuckImage(5, 7, '32FC1', 0, 28, np.frombuffer(before, np.uint8).copy())
    view = image_to_array(writable)
    with pytest.raises(ValueError, match='read-only'):
        view[...] = 0
    assert writable.data.flags.writeable and writable.data.tobytes() == before


@pytest.mark.parametrize(
    'make',
    [
        bytes,
        bytearray,
        memoryview,
        lambda b: array.array('B', b),
        lambda b: np.frombuffer(b, np.uint8),
        lambda b: list(b),
    ],
    ids=['bytes', 'bytearray', 'memoryview', 'array', 'ndarray', 'list'],
)
def test_any_byte_container_is_accepted(make):
    pixels = np.arange(30, dtype=np.uint16).reshape(3, 5, 2).astype(np.float32)
    raw = pixels.astype('<f4').tobytes()
    msg = DuckImage(3, 5, '32FC2', 0, 40, make(raw))
    np.testing.assert_array_equal(image_to_array(msg), pixels)


def test_empty_image():
    out = image_to_array(DuckImage(0, 0, 'rgb8', 0, 0, b''))
    assert out.shape == (0, 0, 3) and out.dtype == np.uint8


def test_unsupported_encoding_names_it_and_the_supported_list():
    msg = DuckImage(2, 2, 'yuv422', 0, 4, bytes(8))
    with pytest.raises(UnsupportedEncodingError, match=r"'yuv422'; supported: rgb8, bgr8"):
        image_to_array(msg)
    with pytest.raises(UnsupportedEncodingError, match='yuv422'):
        array_to_image(np.zeros((2, 2), np.uint8), 'yuv422')


def test_short_data_says_expected_and_actual():
    msg = DuckImage(5, 7, 'rgb8', 0, 21, bytes(104))
    expected = r'expected step 21 × height 5 = 105 bytes, got 104'
    with pytest.raises(MessageSizeError, match=expected):
        image_to_array(msg)


def test_data_longer_than_step_times_height_is_rejected():
    pixels = np.arange(24, dtype=np.uint8).reshape(2, 4, 3)
    msg = padded_message(pixels, 'rgb8', pad=0, trailing=b'\x00')
    with pytest.raises(MessageSizeError, match=r'too long: .* = 24 bytes, got 25') as error:
        image_to_array(msg)
    assert error.value.reason == 'image_data_too_long'


def test_size_errors_name_their_reason():
    reasons = []
    for msg in (
        DuckImage(5, 7, 'rgb8', 0, 21, bytes(104)),
        DuckImage(5, 7, '16UC1', 0, 13, bytes(65)),
        DuckImage(1, 1, 'yuv422', 0, 2, bytes(2)),
        DuckImage(1, 1, None, 0, 2, bytes(2)),
    ):
        with pytest.raises(AdapterError) as error:
            image_to_array(msg)
        reasons.append(error.value.reason)
    assert reasons == [
        'image_data_too_short',
        'image_step_too_short',
        'unsupported_encoding',
        'unsupported_encoding',
    ]


@pytest.mark.parametrize('encoding', ['16UC1', '32FC1'])
def test_big_endian_depth_reads_the_same_metres(encoding):
    depth_m = np.array([[0.5, 1.25, np.nan], [3.0, 65.535, 0.001]], np.float32)
    little = metres_to_depth_image(depth_m, encoding)
    pixels = image_to_array(little)
    big = padded_message(pixels, encoding, pad=0, big_endian=True)
    assert big.is_bigendian == 1 and bytes(big.data) != bytes(little.data)
    np.testing.assert_array_equal(depth_image_to_metres(big), depth_image_to_metres(little))


def test_step_too_small_says_expected_and_actual():
    msg = DuckImage(5, 7, '16UC1', 0, 13, bytes(200))
    with pytest.raises(MessageSizeError, match=r'step 13 .*expected >= width 7 × 2 .* = 14'):
        image_to_array(msg)


def test_adapter_errors_share_a_base_and_are_value_errors():
    with pytest.raises(AdapterError):
        image_to_array(DuckImage(1, 1, 'mono8', 0, 0, b''))
    assert issubclass(MessageSizeError, ValueError)


@pytest.mark.parametrize(
    ('encoding', 'array', 'expected'),
    [
        ('rgb8', np.zeros((4, 5), np.uint8), r'expected shape \(H, W, 3\), got \(4, 5\)'),
        ('32FC2', np.zeros((4, 5, 3), np.float32), r'expected shape \(H, W, 2\), got \(4, 5, 3\)'),
        ('mono8', np.zeros((4, 5, 3), np.uint8), r'expected shape \(H, W\), got \(4, 5, 3\)'),
        ('mono8', np.zeros(5, np.uint8), r'expected shape \(H, W\), got \(5,\)'),
    ],
)
def test_wrong_array_shape_for_encoding(encoding, array, expected):
    with pytest.raises(ShapeError, match=expected):
        array_to_image(array, encoding)


def test_wrong_array_dtype_for_encoding():
    with pytest.raises(InputError, match='16UC1: expected dtype uint16, got float64'):
        array_to_image(np.zeros((2, 2)), '16UC1')
    with pytest.raises(InputError, match='expected dtype float32, got int32'):
        array_to_image(np.zeros((2, 2), np.int32), '32FC1')


def test_header_or_frame_and_stamp_but_not_both():
    header = make_header(42, 'left')
    msg = array_to_image(np.zeros((1, 1), np.uint8), 'mono8', header=header)
    assert msg.header.frame_id == 'left' and stamp_to_ns(msg.header.stamp) == 42
    assert msg.header is not header
    with pytest.raises(InputError, match='either header or frame_id'):
        array_to_image(np.zeros((1, 1), np.uint8), 'mono8', header=header, frame_id='x')


@pytest.mark.parametrize(
    'stamp_ns', [0, 1, 999_999_999, 1_000_000_000, 1_700_000_000_123_456_789, -1, -1_500_000_000]
)
def test_stamp_round_trip(stamp_ns):
    stamp = ns_to_stamp(stamp_ns)
    assert 0 <= stamp.nanosec < 1_000_000_000
    assert stamp_to_ns(stamp) == stamp_ns


def test_stamp_out_of_range():
    with pytest.raises(InputError, match='int32'):
        ns_to_stamp(2**31 * 1_000_000_000)


@pytest.mark.parametrize('encoding', ['16UC1', 'mono16'])
def test_millimetre_depth_to_metres(encoding):
    raw = np.array([[0, 1, 1234], [65535, 500, 0]], dtype=np.uint16)
    depth = depth_image_to_metres(array_to_image(raw, encoding))
    assert depth.dtype == np.float32 and depth.flags.writeable
    expected = np.array([[np.nan, 0.001, 1.234], [65.535, 0.5, np.nan]], dtype=np.float32)
    np.testing.assert_allclose(depth, expected, rtol=1e-7)


def test_big_endian_millimetre_depth():
    raw = np.array([[0, 2500]], dtype=np.uint16)
    msg = padded_message(raw, '16UC1', pad=0, big_endian=True)
    np.testing.assert_allclose(depth_image_to_metres(msg), [[np.nan, 2.5]])


def test_float_depth_invalid_values_become_nan():
    raw = np.array([[np.nan, np.inf, -np.inf, -1.0, 0.0, 2.5]], dtype=np.float32)
    depth = depth_image_to_metres(array_to_image(raw, '32FC1'))
    np.testing.assert_array_equal(depth, [[np.nan] * 5 + [2.5]])


def test_depth_rejects_non_depth_encodings():
    with pytest.raises(UnsupportedEncodingError, match='supported: 16UC1, mono16, 32FC1'):
        depth_image_to_metres(array_to_image(np.zeros((1, 1, 3), np.uint8), 'rgb8'))


def test_metres_to_millimetre_image_round_trip():
    rng = np.random.default_rng(21)
    depth = rng.uniform(0.3, 10.0, (6, 9))
    depth[0, :5] = [np.nan, np.inf, -2.0, 0.0, 70.0]  # invalid, and too far for uint16 mm
    depth[1, 0] = 0.0004  # rounds to 0 mm: not representable
    msg = metres_to_depth_image(depth, '16UC1', frame_id='depth')
    assert msg.encoding == '16UC1' and msg.header.frame_id == 'depth'
    raw = image_to_array(msg)
    assert np.all(raw[0, :5] == 0) and raw[1, 0] == 0
    back = depth_image_to_metres(msg)
    invalid = np.zeros(depth.shape, bool)
    invalid[0, :5] = invalid[1, 0] = True
    assert np.array_equal(np.isnan(back), invalid)
    np.testing.assert_allclose(back[~invalid], depth[~invalid], atol=0.0005 + 1e-6)


def test_metres_to_float_image_round_trip():
    depth = np.array([[1.25, np.nan, -1.0], [np.inf, 0.0, 3.0]], dtype=np.float32)
    msg = metres_to_depth_image(depth, '32FC1')
    np.testing.assert_array_equal(
        image_to_array(msg), [[1.25, np.nan, np.nan], [np.nan, np.nan, 3.0]]
    )
    np.testing.assert_array_equal(depth_image_to_metres(msg), image_to_array(msg))


def test_metres_to_depth_image_errors():
    with pytest.raises(UnsupportedEncodingError, match='mono16'):
        metres_to_depth_image(np.ones((2, 2)), 'mono16')
    with pytest.raises(ShapeError, match=r'expected shape \(H, W\)'):
        metres_to_depth_image(np.ones((2, 2, 1)))
    with pytest.raises(InputError, match='float dtype, got uint16'):
        metres_to_depth_image(np.ones((2, 2), np.uint16))
