"""Per-segment stereo with depth-domain smoothness (thesis §4.2.2, Eqs. 4.3–4.4).

Stereo matchers smooth in disparity over the whole image and fail on what a car is made of:
dark windows, glass, low-texture paint. Inside one segment (an object's mask) the depth varies
smoothly, so each segment gets its own CRF over its pixels: disparity labels from 30 % below to
30 % above the segment's own range; a data term per pixel and label, the census transform's
Hamming distance (7×7) plus a small truncated absolute grey difference (a census/SAD blend in the
spirit of CSAD, Eq. 4.3); and a pairwise term τ·|C/d_i − C/d_j| between 8-neighbours of the
segment (C = f·B, so the penalty is on the depth difference in metres, Eq. 4.4). In the
cascade's last pass each segment also has a rigid motion (its object's, or the camera's for a
static instance), and the thesis' temporal geometric consistency (§4.3, Eq. 4.9) joins the data
term: τ₂·min(|Z' − Z₂|, truncation), Z' the depth of the label's point moved by that motion and
Z₂ the second pair's depth where it lands (the point's projection, not the optical flow: the
flow is least reliable exactly where the first pair fails; ``temporal_link: flow`` reads it at
the optical-flow match instead, as the thesis writes it; no cost where it lands in a hole or
off the image).

Slanted-plane fill for textureless regions: where a pixel's 5×5 grey standard deviation is
below ``plane_texture_grey`` its data term says little (census codes of a flat patch are
noise), so it also pays ``plane_per_px`` per pixel of disparity between the label and a plane
d = a x + b y + c fitted to the segment's textured pixels (least squares, refitted once
without the residuals above 2 px): a textureless part of a car is filled by its textured
surroundings' slanted plane rather than left to the smoothness alone.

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

import cv2
import numba as nb
import numpy as np

from cog_ros.core.camera import StereoCamera
from cog_ros.core.config import param
from cog_ros.core.errors import InputError, check_shape
from cog_ros.core.scene_flow.baseline import to_grey
from cog_ros.core.scene_flow.flow_matching import census_transform, popcount

_MAX_LABELS = 64
TEMPORAL_LINKS = ('projection', 'flow')
_CENSUS_RADIUS = 3  # 7x7 windows, 48 bits
_NO_MATCH_COST = 1.0e3  # a label whose match falls off the right image
_PLANE_INLIER_PX = 2.0  # the slanted plane is refitted to the pixels this close to the first fit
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
    temporal_per_m: float = param(
        8.0,
        'tau_2 of Eq. 4.9: cost per metre between the depth a label gives the point after its '
        "segment's motion and the second pair's depth where it lands; 0 = off",
        (0.0, 1e6),
    )
    temporal_truncation_m: float = param(
        2.0, 'the temporal depth difference is truncated here (occlusions, holes)', (0.0, 1e3)
    )
    temporal_link: str = param(
        'projection',
        "where Eq. 4.9 reads the second pair's depth: projection (where the label's moved point "
        'projects) or flow (at the optical-flow match, as the thesis writes it)',
    )
    plane_per_px: float = param(
        0.0,
        "slanted-plane fill: a textureless pixel's label pays this per px of disparity from the "
        "plane fitted to the segment's textured pixels; 0 = off",
        (0.0, 1e4),
    )
    plane_texture_grey: float = param(
        4.0, 'textureless: grey standard deviation of the 5x5 window below this', (0.0, 255.0)
    )

    def __post_init__(self) -> None:
        if self.temporal_link not in TEMPORAL_LINKS:
            raise InputError(
                f'temporal_link must be one of {TEMPORAL_LINKS}, got {self.temporal_link!r}'
            )


def refine_segment_disparities(
    left: np.ndarray,
    right: np.ndarray,
    disparity: np.ndarray,
    segments: Sequence[np.ndarray],
    stereo: StereoCamera,
    *,
    params: SegmentStereoParams = SegmentStereoParams(),
    motions: Sequence[tuple[np.ndarray, np.ndarray]] | None = None,
    disparity_1: np.ndarray | None = None,
    flow: np.ndarray | None = None,
) -> np.ndarray:
    """``disparity`` (dense, e.g. filled) with every segment's pixels re-estimated by its own
    CRF (see the module doc); ``segments``: (H, W) bool masks, later ones win where they
    overlap. With ``motions`` ((r, t) per segment, X_1 = r @ X_0 + t) and ``disparity_1`` (the
    second pair's, NaN holes) and ``params.temporal_per_m`` > 0, each label also pays for its
    disagreement with the second pair (Eq. 4.9, module doc), read at the label's projection or,
    with ``temporal_link: flow``, at each pixel's match under ``flow`` ((H, W, 2), required
    then). Returns a new float32 array."""
    check_shape('disparity', disparity, (None, None))
    out = disparity.astype(np.float32, copy=True)
    todo = [k for k, s in enumerate(segments) if np.count_nonzero(s) >= params.min_segment_px]
    if not params.enabled or not todo:
        return out
    grey_l, grey_r = (np.ascontiguousarray(to_grey(i), dtype=np.float32) for i in (left, right))
    focal_baseline = stereo.focal_px * stereo.baseline_m
    temporal = params.temporal_per_m > 0 and motions is not None and disparity_1 is not None
    if temporal:
        assert motions is not None and disparity_1 is not None
        if len(motions) != len(segments):
            raise InputError(
                f'motions: expected one per segment ({len(segments)}), got {len(motions)}'
            )
        check_shape('disparity_1', disparity_1, disparity.shape)
        second = np.ascontiguousarray(np.nan_to_num(disparity_1, nan=0.0), dtype=np.float32)
        by_flow = params.temporal_link == 'flow'
        if by_flow and flow is None:
            raise InputError('flow: temporal_link flow needs the optical flow, got None')
        if by_flow:
            check_shape('flow', flow, (*disparity.shape, 2))
        link = np.ascontiguousarray(
            np.nan_to_num(flow, nan=-1e6) if by_flow else np.zeros((1, 1, 2)), dtype=np.float32
        )
        camera = stereo.left
        intrinsics = np.array([camera.fx, camera.fy, camera.cx, camera.cy, focal_baseline])
    for index in todo:
        segment = segments[index]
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
        if temporal:
            r, t = motions[index]
            costs += _temporal_costs(
                inside, int(ys.min()), int(xs.min()), labels, np.asarray(r, np.float64),
                np.asarray(t, np.float64), second, intrinsics,
                np.float32(params.temporal_per_m), np.float32(params.temporal_truncation_m),
                link, by_flow,
            )  # fmt: skip
        if params.plane_per_px > 0:
            costs += _plane_costs(grey_l[box], disparity[box], inside, labels, params)
        depths = (focal_baseline / labels).astype(np.float32)
        total = _aggregate(costs, inside, depths, np.float32(params.smoothness_per_m), _DIRECTIONS)
        refined = _winner(total, labels)
        out[box][inside] = refined[inside]
    return out


def _plane_costs(
    grey: np.ndarray,
    disparity: np.ndarray,
    inside: np.ndarray,
    labels: np.ndarray,
    params: SegmentStereoParams,
) -> np.ndarray:
    """(h, w, K) slanted-plane costs of the box (module doc): zero at textured pixels and
    wherever no plane can be fitted (fewer than 3 textured pixels with a disparity)."""
    mean = cv2.blur(grey, (5, 5))
    spread = np.sqrt(np.maximum(cv2.blur(grey * grey, (5, 5)) - mean * mean, 0.0))
    flat = inside & (spread < params.plane_texture_grey)
    out = np.zeros((*inside.shape, labels.size), np.float32)
    with np.errstate(invalid='ignore'):
        fit = inside & ~flat & np.isfinite(disparity) & (disparity > 0)
    if not flat.any() or np.count_nonzero(fit) < 3:
        return out
    ys, xs = np.nonzero(fit)
    design = np.stack([xs, ys, np.ones_like(xs)], axis=-1).astype(np.float64)
    values = disparity[fit].astype(np.float64)
    plane = np.linalg.lstsq(design, values, rcond=None)[0]
    close = np.abs(design @ plane - values) <= _PLANE_INLIER_PX
    if np.count_nonzero(close) >= 3:
        plane = np.linalg.lstsq(design[close], values[close], rcond=None)[0]
    fy, fx = np.nonzero(flat)
    planar = plane[0] * fx + plane[1] * fy + plane[2]
    out[fy, fx] = params.plane_per_px * np.abs(labels[None, :] - planar[:, None])
    return out


def _census_of(grey: np.ndarray, box: tuple[slice, slice]) -> np.ndarray:
    """The census codes of ``box``, exactly as on the whole image (computed on the box plus
    the window radius: the whole image would cost ~50 ms a frame)."""
    h, w = grey.shape
    r = _CENSUS_RADIUS
    rows = slice(max(box[0].start - r, 0), min(box[0].stop + r, h))
    cols = slice(max(box[1].start - r, 0), min(box[1].stop + r, w))
    codes = census_transform(np.ascontiguousarray(grey[rows, cols]), r)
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
                hamming = popcount(census_l[by, bx] ^ code_r)
                grey = min(abs(grey_l[y, x] - seen), truncation)
                out[by, bx, k] = np.float32(hamming) + weight * grey
    return out


@nb.njit(cache=True)
def _temporal_costs(
    inside, y0, x0, labels, r, t, second, intrinsics, tau, truncation, flow, by_flow
):
    """(h, w, K) Eq. 4.9 costs: the point of each segment pixel at each label, moved by (r, t),
    against the second pair's depth at its projection, or with ``by_flow`` at the pixel's match
    under ``flow`` (nearest pixel; no cost where that is outside the image, a hole, or the point
    ends behind the camera)."""
    bh, bw = inside.shape
    n_labels = labels.shape[0]
    h, w = second.shape
    fx, fy, cx, cy, fb = intrinsics[0], intrinsics[1], intrinsics[2], intrinsics[3], intrinsics[4]
    out = np.zeros((bh, bw, n_labels), np.float32)
    for by in range(bh):
        y = y0 + by
        for bx in range(bw):
            if not inside[by, bx]:
                continue
            x = x0 + bx
            for k in range(n_labels):
                z = fb / labels[k]
                px, py = (x - cx) * z / fx, (y - cy) * z / fy
                qx = r[0, 0] * px + r[0, 1] * py + r[0, 2] * z + t[0]
                qy = r[1, 0] * px + r[1, 1] * py + r[1, 2] * z + t[1]
                qz = r[2, 0] * px + r[2, 1] * py + r[2, 2] * z + t[2]
                if qz <= 1e-6:
                    continue
                if by_flow:
                    u = int(np.round(x + flow[y, x, 0]))
                    v = int(np.round(y + flow[y, x, 1]))
                else:
                    u = int(np.round(fx * qx / qz + cx))
                    v = int(np.round(fy * qy / qz + cy))
                if u < 0 or u >= w or v < 0 or v >= h or second[v, u] <= 0.0:
                    continue
                out[by, bx, k] = tau * min(abs(qz - fb / second[v, u]), truncation)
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
