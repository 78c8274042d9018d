"""Disparity maps <-> stereo_msgs/DisparityImage, with stereo_image_proc's conventions.

Message semantics: ``image`` is 32FC1 disparity in pixels of the left image; ``f`` is the focal
length and ``t`` the baseline (metres), so ``depth = f * t / d``; any value below
``min_disparity`` is invalid (it is written as ``min_disparity - 1``, never NaN);
``valid_window`` bounds the valid pixels. In numpy, invalid disparities are NaN.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from sensor_msgs.msg import RegionOfInterest
from stereo_msgs.msg import DisparityImage

from cog_ros.core.camera import StereoCamera
from cog_ros.core.errors import InputError, ShapeError
from msg_adapters.errors import MessageContentError
from msg_adapters.header import resolve_header
from msg_adapters.image import array_to_image, image_to_array, lookup_encoding


@dataclass(frozen=True, slots=True, eq=False)
class DisparityData:
    """The contents of a DisparityImage.

    Attributes:
        disparity_px: (H, W) float32 disparity, NaN where invalid.
        focal_px: ``f``, pixels.
        baseline_m: ``t``, metres.
        min_disparity_px, max_disparity_px: the search range the matcher used.
        delta_d_px: the smallest disparity step the matcher resolves.
        valid_window: (x_offset, y_offset, width, height) of the valid pixels, pixels.
    """

    disparity_px: np.ndarray
    focal_px: float
    baseline_m: float
    min_disparity_px: float
    max_disparity_px: float
    delta_d_px: float
    valid_window: tuple[int, int, int, int]

    def depth_m(self) -> np.ndarray:
        """(H, W) float32 depth along z, ``f * t / d``; NaN where invalid or ``d <= 0``."""
        d = self.disparity_px
        with np.errstate(divide='ignore', invalid='ignore'):
            depth = np.float32(self.focal_px * self.baseline_m) / d
        depth[~(d > 0)] = np.nan
        return depth


def valid_bounding_box(valid: np.ndarray) -> tuple[int, int, int, int]:
    """(x_offset, y_offset, width, height) of the True pixels of a (H, W) mask; zeros if none."""
    cols = np.flatnonzero(valid.any(axis=0))
    rows = np.flatnonzero(valid.any(axis=1))
    if cols.size == 0:
        return (0, 0, 0, 0)
    x0, y0 = int(cols[0]), int(rows[0])
    return (x0, y0, int(cols[-1]) - x0 + 1, int(rows[-1]) - y0 + 1)


def disparity_to_msg(
    disparity_px: np.ndarray,
    stereo: StereoCamera,
    *,
    min_disparity_px: float,
    max_disparity_px: float,
    delta_d_px: float = 1 / 16,
    header: Any | None = None,
    frame_id: str = '',
    stamp_ns: int = 0,
) -> DisparityImage:
    """A DisparityImage from a (H, W) float disparity map of the left image (NaN invalid).

    Values that are non-finite or below ``min_disparity_px`` are invalid and written as
    ``min_disparity_px - 1``; values above ``max_disparity_px`` are kept. ``f`` and ``t`` are
    ``stereo.focal_px`` and ``stereo.baseline_m``. The header (the left optical frame) is
    used for both the DisparityImage and its image.
    """
    disparity = np.asarray(disparity_px)
    size = (stereo.left.height_px, stereo.left.width_px)
    if disparity.shape != size:
        raise ShapeError(
            f'disparity_px: expected the stereo image size {size}, got {disparity.shape}'
        )
    if disparity.dtype.kind != 'f':
        raise InputError(f'disparity_px: expected a float dtype, got {disparity.dtype.name}')
    if not (
        math.isfinite(min_disparity_px)
        and math.isfinite(max_disparity_px)
        and max_disparity_px > min_disparity_px
    ):
        raise InputError(
            'expected finite min_disparity_px < max_disparity_px, got '
            f'{min_disparity_px} .. {max_disparity_px}'
        )
    if not delta_d_px > 0:
        raise InputError(f'delta_d_px must be positive, got {delta_d_px}')
    valid = np.isfinite(disparity) & (disparity >= min_disparity_px)
    pixels = np.where(valid, disparity, min_disparity_px - 1).astype(np.float32)
    hdr = resolve_header(header, frame_id, stamp_ns)
    x, y, w, h = valid_bounding_box(valid)
    return DisparityImage(
        header=hdr,
        image=array_to_image(pixels, '32FC1', header=hdr),
        f=float(stereo.focal_px),
        t=float(stereo.baseline_m),
        valid_window=RegionOfInterest(x_offset=x, y_offset=y, width=w, height=h),
        min_disparity=float(min_disparity_px),
        max_disparity=float(max_disparity_px),
        delta_d=float(delta_d_px),
    )


def disparity_msg_to_array(msg: Any) -> DisparityData:
    """Decode a DisparityImage (rclpy or rosbags): disparity with NaN invalid, f, t, range.

    Raises:
        UnsupportedEncodingError: the image is not 32FC1.
        MessageContentError: ``f`` or ``t`` is not positive and finite.
    """
    lookup_encoding(msg.image.encoding, ('32FC1',))
    focal_px, baseline_m = float(msg.f), float(msg.t)
    if not (focal_px > 0 and baseline_m > 0 and math.isfinite(focal_px * baseline_m)):
        raise MessageContentError(
            f'DisparityImage needs positive f and t, got f={focal_px} px, t={baseline_m} m'
        )
    min_d = np.float32(msg.min_disparity)
    disparity = image_to_array(msg.image).astype(np.float32)
    disparity[~(np.isfinite(disparity) & (disparity >= min_d))] = np.nan
    window = msg.valid_window
    return DisparityData(
        disparity_px=disparity,
        focal_px=focal_px,
        baseline_m=baseline_m,
        min_disparity_px=float(msg.min_disparity),
        max_disparity_px=float(msg.max_disparity),
        delta_d_px=float(msg.delta_d),
        valid_window=(
            int(window.x_offset),
            int(window.y_offset),
            int(window.width),
            int(window.height),
        ),
    )
