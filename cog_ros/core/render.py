"""Result pictures in the style of the KITTI 2015 devkit: disparity colours, error images, panels.

All functions return (H, W, 3) uint8 RGB arrays; pixels without data are black. Only numpy and
OpenCV are used (no global plotting state).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np

from cog_ros.core.errors import CogError, InputError, check_dtype, check_shape
from cog_ros.core.flow_color import flow_to_color
from cog_ros.core.metrics.kitti import (
    ABS_THRESH_PX,
    REL_THRESH,
    disparity_for_scoring,
    disparity_outliers,
    flow_for_scoring,
    flow_outliers,
)

# The devkit's disparity colour map (disp_to_color.m / writeFalseColors): RGB nodes in [0, 1]
# and the relative width of the segment that starts at each node.
_DISPARITY_NODES = np.array(
    [[0, 0, 0], [0, 0, 1], [1, 0, 0], [1, 0, 1], [0, 1, 0], [0, 1, 1], [1, 1, 0], [1, 1, 1]],
    dtype=np.float64,
)
_DISPARITY_SEGMENT_WEIGHTS = np.array([114, 185, 114, 174, 114, 185, 114], dtype=np.float64)

# The devkit's log error colour map (error_colormap.m / log_colormap.h): the normalised error
# n_err = min(err / 3 px, err / (5 % |gt|)) falls into [edge_i, edge_{i+1}); 1.0 = outlier limit.
LOG_ERROR_BIN_EDGES = np.array(
    [0.0, 0.0625, 0.125, 0.25, 0.5, 1.0, 2.0, 4.0, 8.0, 16.0], dtype=np.float64
)
LOG_ERROR_COLORS = np.array(
    [
        [49, 54, 149],
        [69, 117, 180],
        [116, 173, 209],
        [171, 217, 233],
        [224, 243, 248],
        [254, 224, 144],
        [253, 174, 97],
        [244, 109, 67],
        [215, 48, 39],
        [165, 0, 38],
    ],
    dtype=np.uint8,
)


def disparity_to_color(
    disparity_px: np.ndarray, *, max_disparity_px: float | None = None
) -> np.ndarray:
    """KITTI-style false colours of an (H, W) disparity map (black = 0 or NaN, white = max).

    Args:
        disparity_px: (H, W) disparity in px, NaN = missing (black).
        max_disparity_px: disparity mapped to white; default ``max(max finite disparity, 1)``.
    """
    d = np.asarray(disparity_px, dtype=np.float64)
    check_shape('disparity_px', d, (None, None))
    valid = np.isfinite(d)
    if max_disparity_px is None:
        max_disparity_px = max(float(d[valid].max()) if valid.any() else 0.0, 1.0)
    if not max_disparity_px > 0:
        raise InputError(f'max_disparity_px: expected > 0, got {max_disparity_px}')
    value = np.clip(np.where(valid, d, 0.0) / max_disparity_px, 0.0, 1.0)
    widths = _DISPARITY_SEGMENT_WEIGHTS / _DISPARITY_SEGMENT_WEIGHTS.sum()
    starts = np.concatenate([[0.0], np.cumsum(widths)[:-1]])
    segment = np.clip(np.searchsorted(starts, value, side='right') - 1, 0, len(widths) - 1)
    t = ((value - starts[segment]) / widths[segment])[..., None]
    rgb = (1.0 - t) * _DISPARITY_NODES[segment] + t * _DISPARITY_NODES[segment + 1]
    out = (np.clip(rgb, 0.0, 1.0) * 255.0).astype(np.uint8)
    out[~valid] = 0
    return out


def _log_error_colors(
    err: np.ndarray,
    magnitude: np.ndarray,
    gt_valid: np.ndarray,
    noc_valid: np.ndarray | None,
    dilate_px: int,
) -> np.ndarray:
    with np.errstate(divide='ignore', invalid='ignore'):
        # fmin ignores the NaN of 0/0 (zero error at a zero GT), as std::min does in the devkit.
        n_err = np.fmin(err / ABS_THRESH_PX, err / (REL_THRESH * magnitude))
    # A missing estimate (NaN error) gets the worst colour: searchsorted puts NaN past the end.
    index = np.clip(np.searchsorted(LOG_ERROR_BIN_EDGES, n_err, side='right') - 1, 0, 9)
    rgb = LOG_ERROR_COLORS[index]
    if noc_valid is not None:
        rgb = np.where((gt_valid & ~noc_valid)[..., None], rgb // 2, rgb)
    rgb = np.where(gt_valid[..., None], rgb, 0).astype(np.uint8)
    return _spread(rgb, gt_valid, dilate_px)


def _spread(rgb: np.ndarray, has: np.ndarray, radius: int) -> np.ndarray:
    """Give pixels without data the colour of a data pixel within ``radius`` (Chebyshev), so that
    sparse GT is visible; pixels with data keep their own colour."""
    if radius < 0:
        raise InputError(f'dilate_px: expected >= 0, got {radius}')
    out = rgb.copy()
    filled = has.copy()
    height, width = has.shape
    offsets = sorted(
        ((dy, dx) for dy in range(-radius, radius + 1) for dx in range(-radius, radius + 1)),
        key=lambda o: (max(abs(o[0]), abs(o[1])), o),
    )
    for dy, dx in offsets:
        if dy == 0 and dx == 0:
            continue
        # Target pixel (y, x) takes source (y + dy, x + dx).
        ty = slice(max(0, -dy), height - max(0, dy))
        tx = slice(max(0, -dx), width - max(0, dx))
        sy = slice(max(0, dy), height - max(0, -dy))
        sx = slice(max(0, dx), width - max(0, -dx))
        take = ~filled[ty, tx] & has[sy, sx]
        out[ty, tx][take] = rgb[sy, sx][take]
        filled[ty, tx] |= take
    return out


def disparity_error_image(
    d_gt: np.ndarray,
    d_est: np.ndarray,
    *,
    d_gt_noc: np.ndarray | None = None,
    dilate_px: int = 1,
    interpolate: bool = True,
) -> np.ndarray:
    """The devkit's log-coloured disparity error image; black where there is no GT.

    Args:
        d_gt, d_est: (H, W) disparity in px, NaN = no GT / missing estimate.
        d_gt_noc: optional non-occluded GT; occluded GT pixels are drawn at half brightness.
        dilate_px: sparse GT pixels are grown by this many pixels for visibility.
        interpolate: fill the estimate as the devkit does before scoring; if False, GT pixels
            without an estimate get the worst colour.
    """
    d_gt = np.asarray(d_gt, dtype=np.float64)
    check_shape('d_gt', d_gt, (None, None))
    check_shape('d_est', np.asarray(d_est), d_gt.shape)
    est = disparity_for_scoring(d_est) if interpolate else np.asarray(d_est, dtype=np.float64)
    noc = None
    if d_gt_noc is not None:
        check_shape('d_gt_noc', np.asarray(d_gt_noc), d_gt.shape)
        noc = np.isfinite(d_gt_noc)
    err = np.abs(est - d_gt)
    return _log_error_colors(err, np.abs(d_gt), np.isfinite(d_gt), noc, dilate_px)


def flow_error_image(
    f_gt: np.ndarray,
    f_est: np.ndarray,
    *,
    f_gt_noc: np.ndarray | None = None,
    dilate_px: int = 1,
    interpolate: bool = True,
) -> np.ndarray:
    """The devkit's log-coloured flow (end-point) error image; black where there is no GT.

    Args:
        f_gt, f_est: (H, W, 2) flow in px, NaN = no GT / missing estimate.
        f_gt_noc, dilate_px, interpolate: as in :func:`disparity_error_image`.
    """
    f_gt = np.asarray(f_gt, dtype=np.float64)
    check_shape('f_gt', f_gt, (None, None, 2))
    check_shape('f_est', np.asarray(f_est), f_gt.shape)
    est = flow_for_scoring(f_est) if interpolate else np.asarray(f_est, dtype=np.float64)
    noc = None
    if f_gt_noc is not None:
        check_shape('f_gt_noc', np.asarray(f_gt_noc), f_gt.shape)
        noc = np.isfinite(f_gt_noc).all(axis=2)
    err = np.linalg.norm(est - f_gt, axis=2)
    magnitude = np.linalg.norm(f_gt, axis=2)
    return _log_error_colors(err, magnitude, np.isfinite(f_gt).all(axis=2), noc, dilate_px)


def _label(rgb: np.ndarray, text: str) -> np.ndarray:
    out = np.ascontiguousarray(rgb).copy()
    font, scale, thickness = cv2.FONT_HERSHEY_SIMPLEX, 0.6, 1
    (w, h), baseline = cv2.getTextSize(text, font, scale, thickness)
    cv2.rectangle(out, (0, 0), (w + 8, h + baseline + 8), (0, 0, 0), thickness=-1)
    cv2.putText(out, text, (4, h + 4), font, scale, (255, 255, 255), thickness, cv2.LINE_AA)
    return out


def _as_rgb(image: np.ndarray) -> np.ndarray:
    image = np.asarray(image)
    check_dtype('image_rgb', image, [np.uint8])
    if image.ndim == 2:
        return np.repeat(image[..., None], 3, axis=2)
    check_shape('image_rgb', image, (None, None, 3))
    return image


def result_panel(
    image_rgb: np.ndarray,
    *,
    disparity_px: np.ndarray | None = None,
    disparity_gt_px: np.ndarray | None = None,
    flow_px: np.ndarray | None = None,
    flow_gt_px: np.ndarray | None = None,
    max_disparity_px: float | None = None,
    max_flow_px: float | None = None,
) -> np.ndarray:
    """Stack left image, disparity colours, disparity error, flow colours and flow error (those
    given) vertically into one labelled (k*H, W, 3) uint8 RGB picture.

    Error panels need the estimate and its GT; their labels carry the D1 / Fl outlier percentage
    (occ GT, devkit interpolation). Colour scales default to the GT maximum when GT is given.
    """
    image = _as_rgb(image_rgb)
    shape = image.shape[:2]
    panels = [_label(image, 'left image')]
    if disparity_px is not None:
        check_shape('disparity_px', np.asarray(disparity_px), shape)
        if max_disparity_px is None and disparity_gt_px is not None:
            gt_valid = np.isfinite(disparity_gt_px)
            if gt_valid.any():
                max_disparity_px = max(float(np.max(np.asarray(disparity_gt_px)[gt_valid])), 1.0)
        panels.append(
            _label(
                disparity_to_color(disparity_px, max_disparity_px=max_disparity_px), 'disparity'
            )
        )
        if disparity_gt_px is not None:
            check_shape('disparity_gt_px', np.asarray(disparity_gt_px), shape)
            outliers = disparity_outliers(disparity_gt_px, disparity_for_scoring(disparity_px))
            percent = 100.0 * outliers.sum() / max(int(np.isfinite(disparity_gt_px).sum()), 1)
            panels.append(
                _label(
                    disparity_error_image(disparity_gt_px, disparity_px),
                    f'disparity error: D1 {percent:.2f} % outliers',
                )
            )
    if flow_px is not None:
        check_shape('flow_px', np.asarray(flow_px), (*shape, 2))
        if max_flow_px is None and flow_gt_px is not None:
            magnitude = np.linalg.norm(np.asarray(flow_gt_px, dtype=np.float64), axis=2)
            if np.isfinite(magnitude).any():
                max_flow_px = max(float(np.nanmax(magnitude)), 1.0)
        panels.append(_label(flow_to_color(flow_px, max_flow_px=max_flow_px), 'optical flow'))
        if flow_gt_px is not None:
            check_shape('flow_gt_px', np.asarray(flow_gt_px), (*shape, 2))
            outliers = flow_outliers(flow_gt_px, flow_for_scoring(flow_px))
            gt_pixels = int(np.isfinite(flow_gt_px).all(axis=2).sum())
            percent = 100.0 * outliers.sum() / max(gt_pixels, 1)
            panels.append(
                _label(
                    flow_error_image(flow_gt_px, flow_px),
                    f'flow error: Fl {percent:.2f} % outliers',
                )
            )
    return np.concatenate(panels, axis=0)


def save_png(path: Path, rgb: np.ndarray) -> None:
    """Write an (H, W, 3) uint8 RGB array as PNG."""
    rgb = np.asarray(rgb)
    check_shape('rgb', rgb, (None, None, 3))
    check_dtype('rgb', rgb, [np.uint8])
    try:
        ok = cv2.imwrite(str(path), np.ascontiguousarray(rgb[..., ::-1]))
    except cv2.error as exc:
        raise CogError(f'{path}: cannot write PNG ({exc})') from exc
    if not ok:
        raise CogError(f'{path}: cannot write PNG')


def instance_colors(ids: np.ndarray) -> np.ndarray:
    """(N, 3) uint8 RGB colours of integer instance ids: stable per id (golden-ratio hues)."""
    ids = np.asarray(ids, dtype=np.int64)
    hue = (ids * 0.618033988749895) % 1.0
    hsv = np.stack([hue * 179.0, np.full(hue.shape, 220.0), np.full(hue.shape, 255.0)], axis=-1)
    rgb = cv2.cvtColor(hsv.reshape(1, -1, 3).astype(np.uint8), cv2.COLOR_HSV2RGB)
    return rgb.reshape(-1, 3)


def segmentation_panel(
    image_rgb: np.ndarray,
    instance_ids: np.ndarray,
    *,
    arrows_px: Sequence[tuple[tuple[float, float], tuple[float, float], str]] = (),
    title: str = 'segmentation',
) -> np.ndarray:
    """The image in grey with each instance (id > 0) tinted in its colour, and an arrow with a
    label per object (start pixel, end pixel, text), e.g. its own motion between the frames."""
    image = _as_rgb(image_rgb)
    ids = np.asarray(instance_ids)
    check_shape('instance_ids', ids, image.shape[:2])
    grey = cv2.cvtColor(cv2.cvtColor(image, cv2.COLOR_RGB2GRAY), cv2.COLOR_GRAY2RGB)
    out = (grey // 2).astype(np.uint8)
    objects = ids > 0
    if objects.any():
        unique, inverse = np.unique(ids[objects], return_inverse=True)
        tint = instance_colors(unique)[inverse].astype(np.uint16)
        out[objects] = ((grey[objects].astype(np.uint16) + tint) // 2).astype(np.uint8)
    font = cv2.FONT_HERSHEY_SIMPLEX
    for start, end, text in arrows_px:
        p0 = tuple(round(float(v)) for v in start)
        p1 = tuple(round(float(v)) for v in end)
        cv2.arrowedLine(out, p0, p1, (255, 255, 255), 2, cv2.LINE_AA, tipLength=0.25)
        cv2.putText(out, text, (p0[0] + 4, p0[1] - 6), font, 0.5, (255, 255, 0), 1, cv2.LINE_AA)
    return _label(out, title)
