"""Per-segment stereo with depth-domain smoothness (thesis §4.2.2, Eqs. 4.3–4.4).

Stereo matchers smooth in disparity over the whole image and fail on what a car is made of:
dark windows, glass, low-texture paint. Inside one segment (an object's mask) the depth varies
smoothly, so each segment gets its own CRF over its pixels: disparity labels from 30 % below to
30 % above the segment's own range; a data term per pixel and label, the census transform's
Hamming distance (7×7) plus a small truncated absolute grey difference (a census/SAD blend in the
spirit of CSAD, Eq. 4.3); and a pairwise term τ·|C/d_i − C/d_j| between 8-neighbours of the
segment (C = f·B, so the penalty is on the depth difference in metres, Eq. 4.4).

Inference: the thesis runs coarse-to-fine belief propagation with distance transforms; here
semi-global aggregation along 8 directions restricted to the segment, where the message along a
path is the same L1 distance transform (two sweeps over the labels, exact for an L1 penalty on
label positions that need not be evenly spaced, as depths of evenly spaced disparities are not),
then winner-take-all with a parabola for the sub-label position. The refined disparities replace
the segment's; everything outside the segments is left as it is.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numba as nb
import numpy as np

from cog_ros.core.camera import StereoCamera
from cog_ros.core.config import param
from cog_ros.core.errors import check_shape
from cog_ros.core.scene_flow.baseline import to_grey

_MAX_LABELS = 64
_CENSUS_RADIUS = 3  # 7x7 windows, 48 bits
_NO_MATCH_COST = 1.0e3  # a label whose match falls off the right image
_DIRECTIONS = np.array([(0, 1), (0, -1), (1, 0), (-1, 0), (1, 1), (1, -1), (-1, 1), (-1, -1)])


@dataclass(frozen=True, slots=True)
class SegmentStereoParams:
    """The per-segment stereo CRF."""

    enabled: bool = param(True, 'refine the disparity inside every object segment')
    smoothness_per_m: float = param(
        256.0, 'tau of Eq. 4.4: cost per metre of depth difference between neighbours', (0.0, 1e6)
    )
    grey_weight: float = param(
        0.1, 'weight of the truncated grey difference added to the census distance', (0.0, 100.0)
    )
    grey_truncation: float = param(30.0, 'grey difference truncation (levels)', (0.0, 255.0))
    range_ratio: float = param(
        0.3, 'labels span the segment disparities (5-95 %) widened by this fraction', (0.0, 5.0)
    )
    step_px: float = param(
        0.5, 'finest label step (coarser for wide ranges: at most 64 labels)', (0.05, 10.0)
    )
    min_segment_px: int = param(800, 'segments smaller than this are left alone', (1, 10**7))


def refine_segment_disparities(
    left: np.ndarray,
    right: np.ndarray,
    disparity: np.ndarray,
    segments: Sequence[np.ndarray],
    stereo: StereoCamera,
    *,
    params: SegmentStereoParams = SegmentStereoParams(),
) -> np.ndarray:
    """``disparity`` (dense, e.g. filled) with every segment's pixels re-estimated by its own
    CRF (see the module doc); ``segments``: (H, W) bool masks, later ones win where they
    overlap. Returns a new float32 array."""
    check_shape('disparity', disparity, (None, None))
    out = disparity.astype(np.float32, copy=True)
    todo = [s for s in segments if np.count_nonzero(s) >= params.min_segment_px]
    if not params.enabled or not todo:
        return out
    grey_l, grey_r = (np.ascontiguousarray(to_grey(i), dtype=np.float32) for i in (left, right))
    focal_baseline = stereo.focal_px * stereo.baseline_m
    for segment in todo:
        check_shape('segment', segment, disparity.shape)
        labels = _labels(disparity[segment], params)
        if labels is None:
            continue
        ys, xs = np.nonzero(segment)
        box = (slice(ys.min(), ys.max() + 1), slice(xs.min(), xs.max() + 1))
        inside = np.ascontiguousarray(segment[box])
        # The right image is read from the box's left edge minus the largest disparity on.
        right_from = max(int(xs.min()) - int(np.ceil(labels[-1])) - 1, 0)
        seen = (box[0], slice(right_from, box[1].stop))
        costs = _costs(
            _census_of(grey_l, box), _census_of(grey_r, seen), grey_l, grey_r, inside,
            int(ys.min()), int(xs.min()), right_from, labels,
            np.float32(params.grey_weight), np.float32(params.grey_truncation),
        )  # fmt: skip
        depths = (focal_baseline / labels).astype(np.float32)
        total = _aggregate(costs, inside, depths, np.float32(params.smoothness_per_m), _DIRECTIONS)
        refined = _winner(total, labels)
        out[box][inside] = refined[inside]
    return out


def _census_of(grey: np.ndarray, box: tuple[slice, slice]) -> np.ndarray:
    """The census codes of ``box``, exactly as on the whole image (computed on the box plus
    the window radius: the whole image would cost ~50 ms a frame)."""
    h, w = grey.shape
    r = _CENSUS_RADIUS
    rows = slice(max(box[0].start - r, 0), min(box[0].stop + r, h))
    cols = slice(max(box[1].start - r, 0), min(box[1].stop + r, w))
    codes = _census(np.ascontiguousarray(grey[rows, cols]), r)
    top, left = box[0].start - rows.start, box[1].start - cols.start
    return np.ascontiguousarray(
        codes[top : top + box[0].stop - box[0].start, left : left + box[1].stop - box[1].start]
    )


def _labels(values: np.ndarray, params: SegmentStereoParams) -> np.ndarray | None:
    """Disparity labels covering the segment's range, or None without a usable disparity."""
    with np.errstate(invalid='ignore'):
        values = values[np.isfinite(values) & (values > 0)]
    if len(values) == 0:
        return None
    low = max(float(np.percentile(values, 5)) * (1.0 - params.range_ratio), 0.5)
    high = float(np.percentile(values, 95)) * (1.0 + params.range_ratio)
    step = max(params.step_px, (high - low) / (_MAX_LABELS - 1))
    return np.arange(low, high + 0.5 * step, step, dtype=np.float64)


def _winner(total: np.ndarray, labels: np.ndarray) -> np.ndarray:
    """Per pixel the best label with a parabola through its neighbours' costs."""
    best = np.argmin(total, axis=-1)
    if len(labels) < 3:
        return labels[best].astype(np.float32)
    inner = np.clip(best, 1, len(labels) - 2)
    c0, c1, c2 = (
        np.take_along_axis(total, (inner + k)[..., None], axis=-1)[..., 0] for k in (-1, 0, 1)
    )
    curvature = c0 - 2.0 * c1 + c2
    with np.errstate(divide='ignore', invalid='ignore'):
        offset = np.where((curvature > 0) & (inner == best), 0.5 * (c0 - c2) / curvature, 0.0)
    step = labels[1] - labels[0]
    return (labels[best] + np.clip(offset, -0.5, 0.5) * step).astype(np.float32)


@nb.njit(cache=True)
def _census(grey: np.ndarray, radius: int) -> np.ndarray:
    """Census transform: per pixel one bit per window neighbour darker than the centre."""
    h, w = grey.shape
    out = np.zeros((h, w), np.uint64)
    for y in range(h):
        for x in range(w):
            centre = grey[y, x]
            code = np.uint64(0)
            for dy in range(-radius, radius + 1):
                yy = min(max(y + dy, 0), h - 1)
                for dx in range(-radius, radius + 1):
                    if dy == 0 and dx == 0:
                        continue
                    xx = min(max(x + dx, 0), w - 1)
                    code = (code << np.uint64(1)) | np.uint64(grey[yy, xx] < centre)
            out[y, x] = code
    return out


@nb.njit(cache=True)
def _popcount(v: np.uint64) -> np.uint64:
    v = v - ((v >> np.uint64(1)) & np.uint64(0x5555555555555555))
    v = (v & np.uint64(0x3333333333333333)) + ((v >> np.uint64(2)) & np.uint64(0x3333333333333333))
    v = (v + (v >> np.uint64(4))) & np.uint64(0x0F0F0F0F0F0F0F0F)
    return (v * np.uint64(0x0101010101010101)) >> np.uint64(56)


@nb.njit(cache=True)
def _costs(
    census_l, census_r, grey_l, grey_r, inside, y0, x0, right_x0, labels, weight, truncation
):
    """(h, w, K) data costs of the box's segment pixels (Eq. 4.3's role); ``census_l`` holds
    the box's codes, ``census_r`` the right image's from column ``right_x0`` on."""
    bh, bw = inside.shape
    n_labels = labels.shape[0]
    width = grey_r.shape[1]
    out = np.full((bh, bw, n_labels), _NO_MATCH_COST, np.float32)
    for by in range(bh):
        y = y0 + by
        for bx in range(bw):
            if not inside[by, bx]:
                continue
            x = x0 + bx
            for k in range(n_labels):
                xr = x - labels[k]
                if xr < 0.0 or xr > width - 1:
                    continue
                xi = int(np.floor(xr))
                a = xr - xi
                xj = min(xi + 1, width - 1)
                seen = (1.0 - a) * grey_r[y, xi] + a * grey_r[y, xj]
                code_r = census_r[by, int(np.round(xr)) - right_x0]
                hamming = _popcount(census_l[by, bx] ^ code_r)
                grey = min(abs(grey_l[y, x] - seen), truncation)
                out[by, bx, k] = np.float32(hamming) + weight * grey
    return out


@nb.njit(cache=True)
def _aggregate(costs, inside, depths, tau, directions):
    """Semi-global sums over ``directions`` within ``inside``; the message along a path is the
    L1 distance transform over the label depths (Eq. 4.4)."""
    bh, bw, n_labels = costs.shape
    total = np.zeros((bh, bw, n_labels), np.float32)
    path = np.zeros((bh, bw, n_labels), np.float32)
    message = np.empty(n_labels, np.float32)
    for d in range(directions.shape[0]):
        dy, dx = directions[d, 0], directions[d, 1]
        for i in range(bh):
            y = i if dy >= 0 else bh - 1 - i
            for j in range(bw):
                x = j if dx >= 0 else bw - 1 - j
                if not inside[y, x]:
                    continue
                py, px = y - dy, x - dx
                if py < 0 or py >= bh or px < 0 or px >= bw or not inside[py, px]:
                    for k in range(n_labels):
                        path[y, x, k] = costs[y, x, k]
                else:
                    lowest = np.float32(1e30)
                    for k in range(n_labels):
                        message[k] = path[py, px, k]
                        lowest = min(lowest, message[k])
                    for k in range(1, n_labels):
                        message[k] = min(
                            message[k], message[k - 1] + tau * abs(depths[k] - depths[k - 1])
                        )
                    for k in range(n_labels - 2, -1, -1):
                        message[k] = min(
                            message[k], message[k + 1] + tau * abs(depths[k] - depths[k + 1])
                        )
                    for k in range(n_labels):
                        path[y, x, k] = costs[y, x, k] + message[k] - lowest
                for k in range(n_labels):
                    total[y, x, k] += path[y, x, k]
    return total
