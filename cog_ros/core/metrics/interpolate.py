"""The KITTI 2015 devkit's background interpolation of missing estimates.

Before scoring, the devkit (``interpolateBackground`` in ``io_disp.h`` / ``io_flow.h``) fills
missing estimates so that every method is scored densely:

1. per row, a gap bounded by valid pixels on both sides gets the *minimum* of the two bounding
   values (disparity: the smaller disparity, i.e. the farther, background surface; flow: the
   per-component minimum of the two bounding vectors, u and v independently);
2. per row, leading / trailing gaps copy the nearest valid value of that row;
3. per column, rows above the first valid row / below the last valid row copy the nearest valid
   row (after step 2 a row is either fully valid or fully missing).

Completely missing rows *between* valid rows are not filled by the devkit; they stay NaN here.
See :func:`cog_ros.core.metrics.kitti.disparity_for_scoring` for how they are scored.
"""

from __future__ import annotations

import numpy as np

from cog_ros.core.errors import check_shape


def _row_fill_indices(valid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per pixel, the column of the nearest valid pixel at or left of it (-1 if none) and at or
    right of it (W if none)."""
    height, width = valid.shape
    cols = np.broadcast_to(np.arange(width), (height, width))
    prev_idx = np.maximum.accumulate(np.where(valid, cols, -1), axis=1)
    next_idx = np.minimum.accumulate(np.where(valid, cols, width)[:, ::-1], axis=1)[:, ::-1]
    return prev_idx, next_idx


def _interpolate_channels(values: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Devkit background interpolation of (H, W, C) values; returns NaN where unfillable."""
    height, width, _ = values.shape
    out = np.where(valid[..., None], values, np.nan).astype(values.dtype)
    if height == 0 or width == 0:
        return out
    prev_idx, next_idx = _row_fill_indices(valid)
    rows = np.arange(height)[:, None]
    has_prev = prev_idx >= 0
    has_next = next_idx < width
    left = out[rows, np.clip(prev_idx, 0, width - 1)]
    right = out[rows, np.clip(next_idx, 0, width - 1)]
    missing = ~valid
    interior = missing & has_prev & has_next
    out[interior] = np.minimum(left[interior], right[interior])
    lead = missing & ~has_prev & has_next
    out[lead] = right[lead]
    trail = missing & has_prev & ~has_next
    out[trail] = left[trail]

    row_valid = valid.any(axis=1)
    if row_valid.any():
        first, last = np.flatnonzero(row_valid)[[0, -1]]
        out[:first] = out[first]
        out[last + 1 :] = out[last]
    return out


def disparity_estimate_valid(disparity_px: np.ndarray) -> np.ndarray:
    """Valid estimate pixels as the devkit sees them: finite and ``> 0``. A disparity of exactly
    0 cannot be written to a KITTI PNG (0 there means "no estimate"), so it is missing too."""
    d = np.asarray(disparity_px)
    with np.errstate(invalid='ignore'):
        return np.isfinite(d) & (d > 0)


def flow_estimate_valid(flow_px: np.ndarray) -> np.ndarray:
    """Valid estimate pixels: both flow components finite."""
    return np.isfinite(np.asarray(flow_px)).all(axis=-1)


def interpolate_background_disparity(disparity_px: np.ndarray) -> np.ndarray:
    """Fill missing disparities as the KITTI devkit does before scoring.

    Args:
        disparity_px: (H, W) float disparity, NaN (or negative) = missing.

    Returns:
        (H, W) float32; NaN only in fully missing rows between valid rows, or everywhere if the
        input has no valid pixel.
    """
    d = np.asarray(disparity_px)
    check_shape('disparity_px', d, (None, None))
    valid = disparity_estimate_valid(d)
    return _interpolate_channels(d.astype(np.float32)[..., None], valid)[..., 0]


def interpolate_background_flow(flow_px: np.ndarray) -> np.ndarray:
    """Fill missing flow vectors as the KITTI devkit does before scoring.

    Args:
        flow_px: (H, W, 2) float flow (u, v) in pixels; a pixel with a NaN component = missing.

    Returns:
        (H, W, 2) float32, NaN where the devkit leaves the pixel invalid (see module doc).
    """
    f = np.asarray(flow_px)
    check_shape('flow_px', f, (None, None, 2))
    return _interpolate_channels(f.astype(np.float32), flow_estimate_valid(f))
