"""Optical flow (H, W, 2) float32 (u, v px, NaN unknown) <-> 32FC2 Images, and colour images."""

from __future__ import annotations

from typing import Any

import numpy as np
from sensor_msgs.msg import Image

from cog_ros.core.errors import InputError, check_shape
from cog_ros.core.flow_color import flow_to_color
from msg_adapters.image import array_to_image, image_to_array, lookup_encoding

__all__ = ['flow_color_image', 'flow_to_color', 'flow_to_image', 'image_to_flow']


def _as_flow(flow: np.ndarray) -> np.ndarray:
    flow = np.asarray(flow)
    check_shape('flow', flow, (None, None, 2))
    if flow.dtype.kind != 'f':
        raise InputError(f'flow: expected a float dtype, got {flow.dtype.name}')
    return flow.astype(np.float32, copy=False)


def flow_to_image(
    flow: np.ndarray,
    *,
    header: Any | None = None,
    frame_id: str = '',
    stamp_ns: int = 0,
) -> Image:
    """A 32FC2 Image (channel 0 = u, channel 1 = v, pixels; NaN kept) from (H, W, 2) flow."""
    return array_to_image(
        _as_flow(flow), '32FC2', header=header, frame_id=frame_id, stamp_ns=stamp_ns
    )


def image_to_flow(msg: Any) -> np.ndarray:
    """(H, W, 2) float32 read-only flow from a 32FC2 Image (UnsupportedEncodingError otherwise)."""
    lookup_encoding(msg.encoding, ('32FC2',))
    return image_to_array(msg)


def flow_color_image(
    flow: np.ndarray,
    *,
    max_flow_px: float | None = None,
    header: Any | None = None,
    frame_id: str = '',
    stamp_ns: int = 0,
) -> Image:
    """An rgb8 Image of the Middlebury-style colour coding of ``flow`` (see ``flow_to_color``)."""
    rgb = flow_to_color(_as_flow(flow), max_flow_px=max_flow_px)
    return array_to_image(rgb, 'rgb8', header=header, frame_id=frame_id, stamp_ns=stamp_ns)
