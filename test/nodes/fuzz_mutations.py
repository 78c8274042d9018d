"""Seeded mutations of valid node inputs for the fuzz test: bad encodings, endianness, steps,
lengths, sizes, NaN / inf values, bad quaternions and bad camera_info.

Every mutation edits the message in place and returns a short name for the summary.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from msg_adapters.image import ENCODINGS

ENCODING_NAMES = [
    '',
    'RGB8',
    'rgb8 ',
    'yuv422',
    'bayer_rggb8',
    'jpeg',
    'mono16',
    '16UC1',
    '32FC1',
    '32FC2',
    '8UC3',
    'bgra8',
    'mono8',
    '64FC1',
    '\u00e9ncoding',
]


def _bytes(msg: Any) -> bytes:
    return bytes(msg.data)


def _image_mutations(rng: np.random.Generator) -> dict[str, Callable[[Any], None]]:
    def encoding(msg: Any) -> None:
        msg.encoding = str(rng.choice(ENCODING_NAMES))

    def step_short(msg: Any) -> None:
        msg.step = int(rng.integers(0, max(msg.step, 1)))

    def step_long(msg: Any) -> None:
        msg.step = int(msg.step + rng.integers(1, 64))

    def truncate(msg: Any) -> None:
        data = _bytes(msg)
        msg.data = data[: int(rng.integers(0, max(len(data), 1)))]

    def extend(msg: Any) -> None:
        msg.data = _bytes(msg) + rng.bytes(int(rng.integers(1, 256)))

    def height(msg: Any) -> None:
        msg.height = int(rng.choice([0, 1, msg.height + 1, msg.height * 2, 2**20]))

    def width(msg: Any) -> None:
        msg.width = int(rng.choice([0, 1, max(msg.width - 1, 0), msg.width * 3, 2**20]))

    def flip_endianness(msg: Any) -> None:
        msg.is_bigendian = 0 if msg.is_bigendian else 1

    def swap_to_big_endian(msg: Any) -> None:  # valid: the same pixels, big-endian
        enc = ENCODINGS.get(msg.encoding)
        if enc is None or enc.dtype.itemsize == 1:
            msg.is_bigendian = int(rng.integers(0, 256))  # any non-zero means big-endian
            return
        data = _bytes(msg)  # an earlier mutation may have cut it mid-pixel
        data = data[: len(data) - len(data) % enc.dtype.itemsize]
        pixels = np.frombuffer(data, enc.dtype.newbyteorder('<'))
        msg.data = pixels.astype(enc.dtype.newbyteorder('>')).tobytes()
        msg.is_bigendian = 1

    def random_bytes(msg: Any) -> None:
        msg.data = rng.bytes(len(msg.data))

    def values(msg: Any) -> None:
        enc = ENCODINGS.get(msg.encoding)
        if enc is None:
            return
        count = len(msg.data) // enc.dtype.itemsize
        if count == 0:  # an earlier mutation emptied it
            return
        if enc.dtype.kind == 'f':
            choices = [math.nan, math.inf, -math.inf, -1.0, 0.0, 1e30, 5e-324, 1e-40]
            pixels = rng.choice(np.array(choices), size=count).astype(enc.dtype)
            if rng.random() < 0.5:
                pixels[:] = pixels[0]  # all one bad value
        else:
            info = np.iinfo(enc.dtype)
            pixels = rng.choice(np.array([info.min, info.max, 0, 1]), size=count)
            pixels = pixels.astype(enc.dtype)
            if rng.random() < 0.5:
                pixels[:] = pixels[0]
        msg.data = pixels.astype(enc.dtype.newbyteorder('<')).tobytes()
        msg.is_bigendian = 0

    return {f.__name__: f for f in (
        encoding, step_short, step_long, truncate, extend, height, width,
        flip_endianness, swap_to_big_endian, random_bytes, values,
    )}  # fmt: skip


def _set_matrix(msg: Any, name: str, index: int, value: float) -> None:
    values = list(getattr(msg, name))
    values[index] = value
    setattr(msg, name, values)


def _info_mutations(rng: np.random.Generator) -> dict[str, Callable[[Any], None]]:
    bad = [0.0, -500.0, math.nan, math.inf, -math.inf, 1e300, 5e-324]

    def k_entry(msg: Any) -> None:
        _set_matrix(msg, 'k', int(rng.integers(0, 9)), float(rng.choice(bad)))

    def k_zero(msg: Any) -> None:
        msg.k = [0.0] * 9

    def p_entry(msg: Any) -> None:
        _set_matrix(msg, 'p', int(rng.integers(0, 12)), float(rng.choice(bad)))

    def r_entry(msg: Any) -> None:
        _set_matrix(msg, 'r', int(rng.integers(0, 9)), float(rng.choice(bad)))

    def distortion(msg: Any) -> None:
        msg.d = [float(v) for v in rng.choice(np.array(bad), size=int(rng.integers(0, 16)))]
        msg.distortion_model = str(rng.choice(['plumb_bob', 'equidistant', '', 'nonsense']))

    def size(msg: Any) -> None:
        msg.width, msg.height = (int(v) for v in rng.choice([0, 1, 7, 100_000], size=2))

    def binning(msg: Any) -> None:
        msg.binning_x, msg.binning_y = (int(v) for v in rng.choice([0, 2, 3, 1000], size=2))

    def roi(msg: Any) -> None:
        msg.roi.x_offset, msg.roi.y_offset = (int(v) for v in rng.integers(0, 5000, size=2))
        msg.roi.width, msg.roi.height = (int(v) for v in rng.integers(0, 5000, size=2))

    return {
        f.__name__: f for f in (k_entry, k_zero, p_entry, r_entry, distortion, size, binning, roi)
    }


def _stereo_pair_mutations(rng: np.random.Generator) -> dict[str, Callable[[dict], None]]:
    def baseline_zero(messages: dict) -> None:
        _set_matrix(messages['right/camera_info'], 'p', 3, 0.0)

    def baseline_swapped(messages: dict) -> None:
        right = messages['right/camera_info']
        _set_matrix(right, 'p', 3, -float(right.p[3]))

    def fx_differs(messages: dict) -> None:
        right = messages['right/camera_info']
        _set_matrix(right, 'p', 0, float(right.p[0]) * 1.5)

    def left_info_twice(messages: dict) -> None:
        left = messages['left/camera_info']
        messages['right/camera_info'].p = list(left.p)

    return {f.__name__: f for f in (baseline_zero, baseline_swapped, fx_differs, left_info_twice)}


BAD_QUATERNIONS = [
    (0.0, 0.0, 0.0, 0.0),
    (math.nan, 0.0, 0.0, 1.0),
    (0.0, math.inf, 0.0, 1.0),
    (-math.inf, 0.0, 0.0, 0.0),
    (1e-310, 0.0, 0.0, 1e-310),
    (5e-324, 5e-324, 5e-324, 5e-324),
    (0.0, 0.0, 0.0, 2.0),
    (0.3, 0.3, 0.3, 0.3),
    (1e300, 1e300, 0.0, 0.0),
]


def _imu_mutation(rng: np.random.Generator, msg: Any) -> str:
    if rng.random() < 0.15:
        msg.orientation_covariance[0] = -1.0
        return 'imu_no_orientation'
    x, y, z, w = BAD_QUATERNIONS[int(rng.integers(0, len(BAD_QUATERNIONS)))]
    msg.orientation.x, msg.orientation.y, msg.orientation.z, msg.orientation.w = x, y, z, w
    return 'imu_quaternion'


def mutate(rng: np.random.Generator, messages: dict[str, Any]) -> list[str]:
    """Apply one to three random mutations to the messages of one input set (in place)."""
    images = [t for t in messages if t.endswith(('image_rect', 'image_raw'))]
    infos = [t for t in messages if t.endswith('camera_info')]
    done = []
    for _ in range(int(rng.integers(1, 4))):
        kind = rng.choice(['image', 'image', 'image', 'info', 'pair', 'imu'])
        if kind == 'image' and images:
            topic = str(rng.choice(images))
            name, mutation = _pick(rng, _image_mutations(rng))
            mutation(messages[topic])
        elif kind == 'info' and infos:
            topic = str(rng.choice(infos))
            name, mutation = _pick(rng, _info_mutations(rng))
            mutation(messages[topic])
        elif kind == 'pair' and 'right/camera_info' in messages:
            topic = 'stereo pair'
            name, mutation = _pick(rng, _stereo_pair_mutations(rng))
            mutation(messages)
        elif kind == 'imu' and 'imu' in messages:
            topic, name = 'imu', _imu_mutation(rng, messages['imu'])
        else:
            continue
        done.append(f'{topic}:{name}')
    return done


def _pick(rng: np.random.Generator, table: dict[str, Callable]) -> tuple[str, Callable]:
    name = str(rng.choice(sorted(table)))
    return name, table[name]
