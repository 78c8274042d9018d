"""sensor_msgs/Image <-> numpy arrays, and REP 118 depth images <-> metres.

The read side is duck-typed on the Image field names (``height``, ``width``, ``encoding``,
``is_bigendian``, ``step``, ``data``), so it accepts rclpy messages (``data`` is an
``array.array('B')``) as well as rosbags dataclasses (``data`` is a uint8 ``np.ndarray``).
``is_bigendian`` is honoured for every multi-byte encoding (16UC1 / 32FC1 depth, 32FC2 flow...).
It never copies the pixels unless the byte order must change, and it never writes to the
message buffer: the returned array is always read-only (``.copy()`` it to modify). While such a
view exists an rclpy ``array.array`` buffer cannot be resized in place (assigning a new
``msg.data`` is fine).

The build side creates real ``sensor_msgs.msg.Image`` messages, little-endian with unpadded rows.
"""

from __future__ import annotations

import array as pyarray
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

import numpy as np
from sensor_msgs.msg import Image

from cog_ros.core.errors import InputError, ShapeError
from msg_adapters.errors import MessageSizeError, UnsupportedEncodingError
from msg_adapters.header import resolve_header


@dataclass(frozen=True, slots=True)
class ImageEncoding:
    """One row of the encoding table: element type and channel count of a pixel."""

    name: str
    dtype: np.dtype
    channels: int

    @property
    def bytes_per_pixel(self) -> int:
        return self.dtype.itemsize * self.channels

    def array_shape(self, height: int, width: int) -> tuple[int, ...]:
        """(H, W) for one channel, (H, W, C) otherwise."""
        return (height, width) if self.channels == 1 else (height, width, self.channels)


def _table(*rows: tuple[str, str, int]) -> Mapping[str, ImageEncoding]:
    return MappingProxyType({n: ImageEncoding(n, np.dtype(t), c) for n, t, c in rows})


# The one encoding table (names as in sensor_msgs/image_encodings.hpp).
ENCODINGS: Mapping[str, ImageEncoding] = _table(
    ('rgb8', 'u1', 3),
    ('bgr8', 'u1', 3),
    ('rgba8', 'u1', 4),
    ('bgra8', 'u1', 4),
    ('rgb16', 'u2', 3),
    ('bgr16', 'u2', 3),
    ('mono8', 'u1', 1),
    ('mono16', 'u2', 1),
    ('8UC1', 'u1', 1),
    ('8UC3', 'u1', 3),
    ('8UC4', 'u1', 4),
    ('16UC1', 'u2', 1),
    ('16SC1', 'i2', 1),
    ('32SC1', 'i4', 1),
    ('32FC1', 'f4', 1),
    ('32FC2', 'f4', 2),
    ('32FC3', 'f4', 3),
    ('64FC1', 'f8', 1),
)
SUPPORTED_ENCODINGS: tuple[str, ...] = tuple(ENCODINGS)
DEPTH_ENCODINGS: tuple[str, ...] = ('16UC1', 'mono16', '32FC1')
_MAX_DEPTH_MM = np.iinfo(np.uint16).max


def lookup_encoding(
    encoding: str, supported: tuple[str, ...] = SUPPORTED_ENCODINGS
) -> ImageEncoding:
    """The table row of ``encoding``; UnsupportedEncodingError listing ``supported`` if absent."""
    if not isinstance(encoding, str) or encoding not in supported:
        raise UnsupportedEncodingError(
            f'unsupported image encoding {encoding!r}; supported: {", ".join(supported)}'
        )
    return ENCODINGS[encoding]


def _byte_view(data: Any) -> np.ndarray:
    """A flat uint8 array sharing memory with the message buffer where the type allows it."""
    if isinstance(data, np.ndarray):
        flat = np.ascontiguousarray(data).reshape(-1)
        return flat if flat.dtype == np.uint8 else flat.view(np.uint8)
    if isinstance(data, list | tuple):
        return np.asarray(data, dtype=np.uint8)  # hand-built messages only; this copies
    return np.frombuffer(data, dtype=np.uint8)  # bytes, bytearray, array.array, memoryview


def image_to_array(msg: Any) -> np.ndarray:
    """Pixels of an Image as a read-only (H, W) or (H, W, C) array of the encoding's dtype.

    Honours ``step`` (padded rows; the view is strided, not copied) and ``is_bigendian`` (the
    only case that copies, into native byte order). Channel order is the encoding's (``bgr8``
    stays BGR).

    Raises:
        UnsupportedEncodingError: the encoding is not in ``SUPPORTED_ENCODINGS``.
        MessageSizeError: ``step`` is shorter than a row (reason ``image_step_too_short``), or
            ``data`` is not exactly ``step * height`` bytes (``image_data_too_short`` /
            ``image_data_too_long``: a longer buffer means the header is wrong).
    """
    enc = lookup_encoding(msg.encoding)
    height, width, step = int(msg.height), int(msg.width), int(msg.step)
    row_bytes = width * enc.bytes_per_pixel
    if step < row_bytes:
        raise MessageSizeError(
            f'Image step {step} is shorter than a row: expected >= width {width} × '
            f'{enc.bytes_per_pixel} bytes per pixel ({enc.name}) = {row_bytes}',
            reason='image_step_too_short',
        )
    buffer = _byte_view(msg.data)
    if buffer.size != step * height:
        longer = buffer.size > step * height
        raise MessageSizeError(
            f'Image data too {"long" if longer else "short"}: expected step {step} × height '
            f'{height} = {step * height} bytes, got {buffer.size}',
            reason='image_data_too_long' if longer else 'image_data_too_short',
        )
    dtype = enc.dtype.newbyteorder('>' if msg.is_bigendian else '<')
    shape = enc.array_shape(height, width)
    if height == 0 or width == 0:
        out = np.zeros(shape, dtype=enc.dtype)
    else:
        strides = (step, enc.bytes_per_pixel, enc.dtype.itemsize)[: len(shape)]
        out = np.ndarray(shape, dtype=dtype, buffer=buffer, strides=strides)
        if not out.dtype.isnative:
            out = out.astype(dtype.newbyteorder('='))
    out.flags.writeable = False
    return out


def _check_array_for_encoding(name: str, array: np.ndarray, enc: ImageEncoding) -> None:
    if array.dtype.kind != enc.dtype.kind or array.dtype.itemsize != enc.dtype.itemsize:
        raise InputError(
            f'{name} for encoding {enc.name}: expected dtype {enc.dtype.name}, '
            f'got {array.dtype.name}'
        )
    single = enc.channels == 1 and array.ndim == 2
    if not single and (array.ndim != 3 or array.shape[2] != enc.channels):
        expected = '(H, W)' if enc.channels == 1 else f'(H, W, {enc.channels})'
        raise ShapeError(
            f'{name} for encoding {enc.name}: expected shape {expected}, got {array.shape}'
        )


def array_to_image(
    array: np.ndarray,
    encoding: str,
    *,
    header: Any | None = None,
    frame_id: str = '',
    stamp_ns: int = 0,
) -> Image:
    """A little-endian ``sensor_msgs/Image`` with ``step = width * bytes_per_pixel``.

    Args:
        array: (H, W) for one-channel encodings ((H, W, 1) is accepted too) or (H, W, C), of
            exactly the encoding's element type (e.g. uint16 for ``16UC1``; no implicit casts).
        encoding: one of ``SUPPORTED_ENCODINGS``; channel order is the caller's responsibility.
        header: a Header to copy, or else ``frame_id`` and ``stamp_ns`` (int nanoseconds).

    Raises:
        UnsupportedEncodingError, ShapeError, InputError (wrong dtype).
    """
    enc = lookup_encoding(encoding)
    array = np.asarray(array)
    _check_array_for_encoding('array', array, enc)
    height, width = array.shape[:2]
    little = np.ascontiguousarray(array, dtype=enc.dtype.newbyteorder('<'))
    msg = Image(
        header=resolve_header(header, frame_id, stamp_ns),
        height=height,
        width=width,
        encoding=enc.name,
        is_bigendian=0,
        step=width * enc.bytes_per_pixel,
    )
    msg.data = pyarray.array('B', little.tobytes())
    return msg


def depth_image_to_metres(msg: Any) -> np.ndarray:
    """A REP 118 depth Image as (H, W) float32 metres along the optical axis, NaN invalid.

    ``16UC1``/``mono16`` are millimetres with 0 invalid; ``32FC1`` is metres where non-finite
    or non-positive values are invalid. The result is a fresh writable array.
    """
    enc = lookup_encoding(msg.encoding, DEPTH_ENCODINGS)
    raw = image_to_array(msg)
    if enc.dtype == np.uint16:
        depth = raw.astype(np.float32) / np.float32(1000)
        depth[raw == 0] = np.nan
    else:
        depth = raw.astype(np.float32)
        depth[~(np.isfinite(depth) & (depth > 0))] = np.nan
    return depth


def metres_to_depth_image(
    depth_m: np.ndarray,
    encoding: str = '16UC1',
    *,
    header: Any | None = None,
    frame_id: str = '',
    stamp_ns: int = 0,
) -> Image:
    """A REP 118 depth Image from (H, W) float metres (NaN, inf or <= 0 invalid).

    ``16UC1`` rounds to whole millimetres and writes 0 for invalid depths and for depths that
    do not fit (below 0.5 mm or above 65.535 m); ``32FC1`` writes NaN for invalid depths.
    """
    lookup_encoding(encoding, ('16UC1', '32FC1'))
    depth = np.asarray(depth_m)
    if depth.ndim != 2:
        raise ShapeError(f'depth_m: expected shape (H, W), got {depth.shape}')
    if depth.dtype.kind != 'f':
        raise InputError(f'depth_m: expected a float dtype, got {depth.dtype.name}')
    valid = np.isfinite(depth) & (depth > 0)
    if encoding == '16UC1':
        depth_mm = np.rint(np.where(valid, depth, 0) * 1000.0)
        valid &= (depth_mm >= 1) & (depth_mm <= _MAX_DEPTH_MM)
        pixels = np.where(valid, depth_mm, 0).astype(np.uint16)
    else:
        pixels = np.where(valid, depth, np.nan).astype(np.float32)
    return array_to_image(pixels, encoding, header=header, frame_id=frame_id, stamp_ns=stamp_ns)
