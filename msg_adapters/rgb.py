"""Colour images for the algorithms: any supported 8-bit colour/grey Image -> RGB or grey."""

from __future__ import annotations

from typing import Any

import numpy as np

from msg_adapters.errors import UnsupportedEncodingError
from msg_adapters.image import image_to_array

RGB_INPUT_ENCODINGS = ('rgb8', 'bgr8', 'rgba8', 'bgra8', 'mono8')


def image_to_rgb(msg: Any) -> np.ndarray:
    """(H, W, 3) uint8 RGB for rgb8/bgr8/rgba8/bgra8 (alpha dropped), (H, W) uint8 for mono8.

    rgb8 returns the O(1) read-only view of the message buffer; the others copy once.
    """
    encoding = msg.encoding
    if encoding not in RGB_INPUT_ENCODINGS:
        raise UnsupportedEncodingError(
            f'colour input must be one of {RGB_INPUT_ENCODINGS}, got {encoding!r}'
        )
    pixels = image_to_array(msg)
    if encoding == 'mono8':
        return pixels
    if encoding.startswith('bgr'):
        return np.ascontiguousarray(pixels[..., 2::-1])
    return pixels if encoding == 'rgb8' else np.ascontiguousarray(pixels[..., :3])
