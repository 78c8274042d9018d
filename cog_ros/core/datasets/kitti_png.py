"""KITTI 2015 disparity / optical-flow PNG codecs (encodings of the official devkit readme).

Disparity: single-channel uint16, ``d = value / 256``, ``value == 0`` invalid.
Flow: three-channel uint16 (R, G, B) = (u, v, valid) with ``u = (R - 2**15) / 64``,
``v = (G - 2**15) / 64`` and ``valid = B > 0``. OpenCV stores channels as BGR, so channel 2 is u,
channel 1 is v and channel 0 is the valid flag. Invalid pixels are NaN in the returned arrays.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from cog_ros.core.errors import DatasetError, check_shape

_DISPARITY_SCALE = 256.0
_FLOW_SCALE = 64.0
_FLOW_OFFSET = 2.0**15
_UINT16_MAX = 65535.0


def _read_uint16_png(path: Path, channels: int) -> np.ndarray:
    path = Path(path)
    if not path.is_file():
        raise DatasetError(f'{path}: file not found')
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise DatasetError(f'{path}: cannot decode as PNG')
    if image.dtype != np.uint16:
        raise DatasetError(f'{path}: expected 16-bit PNG, got dtype {image.dtype.name}')
    actual = 1 if image.ndim == 2 else image.shape[2]
    if actual != channels:
        raise DatasetError(f'{path}: expected {channels} channel(s), got {actual}')
    return image


def _write_png(path: Path, image: np.ndarray) -> None:
    path = Path(path)
    try:
        ok = cv2.imwrite(str(path), image)
    except cv2.error as exc:
        raise DatasetError(f'{path}: cannot write PNG ({exc})') from exc
    if not ok:
        raise DatasetError(f'{path}: cannot write PNG')


def read_kitti_disparity_png(path: Path) -> np.ndarray:
    """Read a KITTI disparity PNG.

    Returns:
        (H, W) float32 disparity in pixels, NaN where the file stores 0 (invalid).
    """
    raw = _read_uint16_png(path, channels=1)
    disparity = raw.astype(np.float32) / np.float32(_DISPARITY_SCALE)
    disparity[raw == 0] = np.nan
    return disparity


def read_kitti_flow_png(path: Path) -> np.ndarray:
    """Read a KITTI optical-flow PNG.

    Returns:
        (H, W, 2) float32 flow (u, v) in pixels, NaN in both components where invalid.
    """
    raw = _read_uint16_png(path, channels=3)
    flow = np.empty((*raw.shape[:2], 2), dtype=np.float32)
    flow[..., 0] = (raw[..., 2].astype(np.float32) - np.float32(_FLOW_OFFSET)) / _FLOW_SCALE
    flow[..., 1] = (raw[..., 1].astype(np.float32) - np.float32(_FLOW_OFFSET)) / _FLOW_SCALE
    flow[raw[..., 0] == 0] = np.nan
    return flow


def write_kitti_disparity_png(path: Path, disparity_px: np.ndarray) -> None:
    """Write (H, W) disparity in pixels as a KITTI uint16 PNG.

    As in the devkit, a valid pixel is stored as ``max(d * 256, 1)`` truncated to an integer (so a
    valid disparity never becomes the invalid code 0); NaN and negative disparities (the devkit's
    invalid marker) are stored as 0. Values above 65535 / 256 px are clamped to 65535 (the devkit
    would wrap around).
    """
    disparity_px = np.asarray(disparity_px)
    check_shape('disparity_px', disparity_px, (None, None))
    d = disparity_px.astype(np.float64)
    with np.errstate(invalid='ignore'):
        valid = np.isfinite(d) & (d >= 0)
    scaled = np.clip(np.where(valid, d, 0.0) * _DISPARITY_SCALE, 1.0, _UINT16_MAX)
    raw = np.where(valid, np.floor(scaled), 0.0).astype(np.uint16)
    _write_png(path, raw)


def write_kitti_flow_png(path: Path, flow_px: np.ndarray) -> None:
    """Write (H, W, 2) flow (u, v) in pixels as a KITTI 3-channel uint16 PNG.

    As in the devkit, each component is stored as ``u * 64 + 2**15`` clamped to [0, 65535] and
    truncated; the valid channel is 1. A pixel with a non-finite component is written as all 0
    (invalid).
    """
    flow_px = np.asarray(flow_px)
    check_shape('flow_px', flow_px, (None, None, 2))
    f = flow_px.astype(np.float64)
    valid = np.isfinite(f).all(axis=2)
    encoded = np.clip(
        np.where(valid[..., None], f, 0.0) * _FLOW_SCALE + _FLOW_OFFSET, 0.0, _UINT16_MAX
    )
    encoded = np.floor(encoded)
    raw = np.zeros((*flow_px.shape[:2], 3), dtype=np.uint16)
    raw[..., 2] = np.where(valid, encoded[..., 0], 0)
    raw[..., 1] = np.where(valid, encoded[..., 1], 0)
    raw[..., 0] = valid
    _write_png(path, raw)
