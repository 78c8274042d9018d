"""Optical flow refined around the motion flow, and out-of-frame flow fusion (thesis §4.2.4,
Eqs. 4.6-4.8).

The cascade's final flow is a *motion flow*: each object's pixels take the flow of its rigid
3D motion, every other pixel the camera motion's, both computed from the estimated disparity,
so its errors come mostly from imperfect disparity. Three steps correct it:

1. Flow CRF (Eqs. 4.6-4.7) on a grid of every ``downsample``-th pixel: the labels of a node are
   the integer offsets (full-resolution pixels) within ±``radius_px`` of its motion flow; the
   data term is a CSAD-like matching cost between I(i) and J(i + f) (the census transform's
   Hamming distance plus ``grey_weight`` × the truncated absolute grey difference, bilinear in
   J; census of the nearest pixel) plus η₁·(|u−x|+|v−y|); the smoothness term is
   η₂·(|u_i−u_j|+|v_i−v_j|) on the *absolute* flows of 4-neighbours of one segment (no edge
   between segments, so one CRF over the grid is a CRF per segment). Inference: min-sum loopy
   belief propagation, red-black schedule; neighbours have different motion flows, so a
   message is an L1 distance transform sampled at shifted labels
   (:mod:`cog_ros.core.scene_flow.flow_bp`).
2. Back to full resolution: each pixel's correction (the chosen offset) is interpolated
   bilinearly from the surrounding nodes *of its own segment* (normalized by their weights; no
   node of its segment around: no correction, the motion flow stays). The thesis uses EpicFlow;
   OpenCV's ``cv2.ximgproc`` EdgeAwareInterpolator returned an all-zero flow here (OpenCV 5.1)
   and it and the RIC interpolator cost 0.3-0.6 s at 1242×375, more than all of this. With
   ``interpolation_sigma_grey`` > 0 the nodes are also weighted by their grey similarity to the
   pixel (joint bilateral upsampling, edge-aware inside a segment too); measured level with
   bilinear (σ 5-20: road 2018 Fl-fg 1.59 -> 1.60 %, KITTI dev Fl-all 3.96 -> 3.97 %), so off.
3. Flow fusion (Eq. 4.8, :mod:`cog_ros.core.scene_flow.flow_fusion`): per pixel a binary choice
   between the refined flow and the motion flow; a match out of the image pays ω₁ per px away
   from the motion flow (so such pixels keep it), one inside its matching cost. Off by
   default (``fusion``): the thesis needs it against EpicFlow's errors out of frame, but here
   the refined flow there is the motion flow plus corrections carried in from inside the
   image, and the fusion mostly put the wrong motion flow back (numbers:
   :class:`FlowRefinementParams`).

With the disparity the motion flow came from, pixels whose motion-flow match is hidden by a
nearer point (z-buffer, :func:`cog_ros.core.scene_flow.flow_matching.occluded_pixels`) have no
data term in the flow CRF and count as out of frame in the fusion: they keep the motion flow
(without this check the CRF moved background pixels beside moving objects onto spurious
matches). Costs are in census bits (a 7×7 census has 48). All of it is applied to every
segment, the background included.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numba as nb
import numpy as np

from cog_ros.core.config import param
from cog_ros.core.errors import InputError, check_dtype, check_shape
from cog_ros.core.scene_flow.baseline import to_grey
from cog_ros.core.scene_flow.flow_bp import grid_offsets
from cog_ros.core.scene_flow.flow_fusion import fuse_candidates
from cog_ros.core.scene_flow.flow_matching import (
    census_code,
    census_transform,
    match_cost,
    occluded_pixels,
)


@dataclass(frozen=True, slots=True)
class FlowRefinementParams:
    """The flow CRF and the out-of-frame flow fusion of thesis §4.2.4 (module doc).

    Defaults chosen on the synthetic road scenes (``cog-ros synth road``, seeds 2018 and 77;
    ``cog-ros eval sceneflow``): Fl-all 0.35 -> 0.32 and 0.64 -> 0.63 %, SF-all 0.544 ->
    0.538 and 0.762 -> 0.758 %; checked on the KITTI dev frames: Fl-all 3.92 -> 3.87 %, SF-all
    7.41 -> 7.43 % (the pixels it corrects mostly have a wrong disparity too). The fusion is
    off: it put the motion flow back out of frame, where the refined flow (corrections carried
    in from inside) was right (synthetic SF-all 0.538 -> 0.544 with it). +0.1-0.2 s a frame.
    """

    enabled: bool = param(True, 'refine the final motion flow (flow CRF, then fusion)')
    downsample: int = param(4, 'the flow CRF runs on every n-th pixel in x and y', (1, 16))
    radius_px: int = param(
        2, 'flow CRF labels: integer offsets within +-this of the motion flow', (1, 8)
    )
    census_radius_px: int = param(3, 'census window radius (3: 7x7, 48 bits)', (1, 3))
    grey_weight: float = param(
        0.1, 'matching cost: census Hamming + this x truncated grey difference', (0.0, 100.0)
    )
    grey_truncation: float = param(30.0, 'grey difference truncation (levels)', (0.0, 255.0))
    eta_1_per_px: float = param(
        4.0, 'eta_1 of Eq. 4.6: cost per px of L1 distance from the motion flow', (0.0, 1e4)
    )
    eta_2_per_px: float = param(
        4.0, 'eta_2 of Eq. 4.7: cost per px of L1 flow difference of grid neighbours', (0.0, 1e4)
    )
    bp_iterations: int = param(2, 'flow CRF belief propagation iterations', (1, 100))
    occlusion_disparity_px: float = param(
        1.0,
        'a pixel is occluded in the second image when a point this much nearer (disparity) '
        'lands on its motion-flow match; occluded pixels keep the motion flow; 0 = no check',
        (0.0, 1000.0),
    )
    fusion: bool = param(
        False,
        'then choose refined or motion flow per pixel (Eq. 4.8); off: it put the motion flow '
        'back where the refined one was right, out of frame most of all',
    )
    omega_1_per_px: float = param(
        4.0, 'omega_1 of Eq. 4.8: out-of-frame cost per px from the motion flow', (0.0, 1e4)
    )
    omega_2_per_px: float = param(
        1.0, 'omega_2 of Eq. 4.8: cost per px of L1 flow difference of neighbours', (0.0, 1e4)
    )
    fusion_window_px: int = param(
        5, 'fusion matching costs are averaged over this box (odd)', (1, 31)
    )
    fusion_iterations: int = param(5, 'fusion belief propagation iterations', (1, 100))
    interpolation_sigma_grey: float = param(
        0.0,
        'edge-aware upsampling: a grid node also weighs exp(-|grey difference| / this) with the '
        'pixel (joint bilateral); 0 = bilinear within the segment',
        (0.0, 1e4),
    )

    def __post_init__(self) -> None:
        if self.fusion_window_px % 2 == 0:
            raise InputError(f'fusion_window_px must be odd, got {self.fusion_window_px}')
        if not 1 <= self.census_radius_px <= 3:  # (2r + 1)^2 - 1 bits in a uint64
            raise InputError(f'census_radius_px must be 1..3, got {self.census_radius_px}')
        for name in ('downsample', 'radius_px', 'bp_iterations', 'fusion_iterations'):
            if getattr(self, name) < 1:
                raise InputError(f'{name} must be >= 1, got {getattr(self, name)}')


def segment_labels(shape: tuple[int, int], masks: Sequence[np.ndarray]) -> np.ndarray:
    """(H, W) int32 segment ids: 0 the background, k the k-th mask's pixels (later masks win
    where they overlap, as :func:`apply_object_motions` does)."""
    labels = np.zeros(shape, np.int32)
    for k, mask in enumerate(masks, start=1):
        check_shape('mask', mask, shape)
        labels[mask] = k
    return labels


def refine_flow(
    image_0: np.ndarray,
    image_1: np.ndarray,
    motion_flow: np.ndarray,
    segments: np.ndarray,
    *,
    disparity: np.ndarray | None = None,
    params: FlowRefinementParams = FlowRefinementParams(),
) -> np.ndarray:
    """The (H, W, 2) float32 flow from ``image_0`` to ``image_1`` refined around
    ``motion_flow`` ((H, W, 2), px; NaN pixels stay NaN) by the flow CRF, interpolation and
    fusion of the module doc; ``segments``: (H, W) integer segment ids (no smoothness across
    them, e.g. :func:`segment_labels`); ``disparity``: the (H, W) first-frame disparity (px, NaN
    holes) the motion flow was computed from, for the occlusion check (None: no check). Images:
    (H, W) or (H, W, 3) uint8."""
    grey_0, grey_1 = _check(image_0, image_1, motion_flow, segments)
    motion = np.ascontiguousarray(motion_flow, dtype=np.float32)
    if not params.enabled or min(grey_0.shape) < 2:  # a single row or column: nothing to match
        return motion.copy()
    seg = np.ascontiguousarray(segments, dtype=np.int32)
    occluded = np.zeros(seg.shape, bool)
    if disparity is not None and params.occlusion_disparity_px > 0:
        check_shape('disparity', disparity, seg.shape)
        occluded = occluded_pixels(motion, disparity, params.occlusion_disparity_px)
    radius = params.census_radius_px
    census_1 = census_transform(grey_1, radius)
    step = params.downsample
    ys = np.arange(step // 2, grey_0.shape[0], step)
    xs = np.arange(step // 2, grey_0.shape[1], step)
    base = np.ascontiguousarray(motion[ys][:, xs])
    node_seg = np.ascontiguousarray(seg[ys][:, xs])
    valid = np.isfinite(base).all(axis=-1)
    blind = np.ascontiguousarray(occluded[ys][:, xs])
    costs = _grid_costs(
        grey_0, census_1, grey_1, ys, xs, base, valid, blind, params.radius_px, radius,
        np.float32(params.grey_weight), np.float32(params.grey_truncation),
        np.float32(params.eta_1_per_px),
    )  # fmt: skip
    offsets = grid_offsets(
        costs, base, node_seg, valid, params.radius_px, np.float32(params.eta_2_per_px),
        params.bp_iterations,
    )  # fmt: skip
    node_grey = np.ascontiguousarray(grey_0[ys][:, xs], dtype=np.float32)
    sigma = np.float32(params.interpolation_sigma_grey)
    refined = motion + _upsample(offsets, node_seg, valid, seg, step, grey_0, node_grey, sigma)
    if not params.fusion:
        return refined
    census_0 = census_transform(grey_0, radius)
    return _fuse(census_0, census_1, grey_0, grey_1, refined, motion, seg, occluded, params)


def _fuse(census_0, census_1, grey_0, grey_1, optical, motion, seg, occluded, params):
    """:func:`fuse_candidates` with ``params``."""
    return fuse_candidates(
        census_0, census_1, grey_0, grey_1, optical, motion, seg, occluded,
        grey_weight=params.grey_weight, grey_truncation=params.grey_truncation,
        omega_1_per_px=params.omega_1_per_px, omega_2_per_px=params.omega_2_per_px,
        window_px=params.fusion_window_px, iterations=params.fusion_iterations,
    )  # fmt: skip


def fuse_flows(
    image_0: np.ndarray,
    image_1: np.ndarray,
    optical_flow: np.ndarray,
    motion_flow: np.ndarray,
    segments: np.ndarray,
    *,
    params: FlowRefinementParams = FlowRefinementParams(),
) -> np.ndarray:
    """Eq. 4.8 alone: per pixel ``optical_flow`` or ``motion_flow`` (both (H, W, 2) px), the
    binary CRF of the module doc's step 3. Returns (H, W, 2) float32."""
    grey_0, grey_1 = _check(image_0, image_1, motion_flow, segments)
    check_shape('optical_flow', optical_flow, motion_flow.shape)
    if min(grey_0.shape) < 2:
        return np.array(motion_flow, dtype=np.float32)
    radius = params.census_radius_px
    census_0, census_1 = census_transform(grey_0, radius), census_transform(grey_1, radius)
    return _fuse(
        census_0, census_1, grey_0, grey_1, np.ascontiguousarray(optical_flow, np.float32),
        np.ascontiguousarray(motion_flow, np.float32),
        np.ascontiguousarray(segments, dtype=np.int32), np.zeros(segments.shape, bool), params,
    )  # fmt: skip


def _check(
    image_0: np.ndarray, image_1: np.ndarray, motion_flow: np.ndarray, segments: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """InputError on bad inputs; the two (H, W) float32 grey images."""
    for name, image in (('image_0', image_0), ('image_1', image_1)):
        check_dtype(name, image, [np.uint8])
        if image.ndim not in (2, 3) or (image.ndim == 3 and image.shape[2] != 3):
            raise InputError(f'{name}: expected shape (H, W) or (H, W, 3), got {image.shape}')
    if image_0.shape != image_1.shape:
        raise InputError(f'image_1: expected shape {image_0.shape}, got {image_1.shape}')
    shape = image_0.shape[:2]
    check_shape('motion_flow', motion_flow, (*shape, 2))
    check_shape('segments', segments, shape)
    if segments.dtype.kind not in 'iu':
        raise InputError(f'segments: expected integer ids, got {segments.dtype}')
    return tuple(np.ascontiguousarray(to_grey(i), dtype=np.float32) for i in (image_0, image_1))


@nb.njit(cache=True)
def _grid_costs(grey_0, census_1, grey_1, ys, xs, base, valid, blind, radius, census_radius,
                weight, truncation, eta_1):  # fmt: skip
    """(h, w, K) Eq. 4.6 costs of the grid nodes, label k = (oy + R)(2R + 1) + ox + R; labels
    whose match leaves the image cost the mean of the node's other labels (no evidence), and
    ``blind`` (occluded) nodes have the prior alone."""
    gh, gw = valid.shape
    side = 2 * radius + 1
    out = np.zeros((gh, gw, side * side), np.float32)
    for i in range(gh):
        y = ys[i]
        for j in range(gw):
            if not valid[i, j]:
                continue
            if blind[i, j]:
                for k in range(side * side):
                    out[i, j, k] = eta_1 * (abs(k // side - radius) + abs(k % side - radius))
                continue
            x = xs[j]
            code_0, value_0 = census_code(grey_0, y, x, census_radius), grey_0[y, x]
            total, count = 0.0, 0
            for k in range(side * side):
                oy, ox = k // side - radius, k % side - radius
                c = match_cost(code_0, value_0, census_1, grey_1, x + base[i, j, 0] + ox,
                               y + base[i, j, 1] + oy, weight, truncation)  # fmt: skip
                out[i, j, k] = c
                if c >= 0.0:
                    total += c
                    count += 1
            fill = total / count if count else 0.0
            for k in range(side * side):
                oy, ox = k // side - radius, k % side - radius
                if out[i, j, k] < 0.0:
                    out[i, j, k] = fill
                out[i, j, k] += eta_1 * (abs(oy) + abs(ox))
    return out


@nb.njit(cache=True)
def _upsample(offsets, node_seg, valid, seg, step, grey, node_grey, sigma):
    """(H, W, 2) float32 full-resolution corrections: per pixel the bilinear mean of the
    surrounding grid nodes of its own segment (0 without one), each node also weighted by
    exp(-|grey - node grey| / sigma) when sigma > 0 (joint bilateral upsampling)."""
    h, w = seg.shape
    gh, gw = valid.shape
    out = np.zeros((h, w, 2), np.float32)
    half = step // 2
    for y in range(h):
        fy = min(max((y - half) / step, 0.0), gh - 1.0)
        i0 = min(int(fy), max(gh - 2, 0))
        ay = fy - i0
        for x in range(w):
            fx = min(max((x - half) / step, 0.0), gw - 1.0)
            j0 = min(int(fx), max(gw - 2, 0))
            ax = fx - j0
            total, su, sv = 0.0, 0.0, 0.0
            for di in range(2):
                i = min(i0 + di, gh - 1)
                wy = ay if di else 1.0 - ay
                for dj in range(2):
                    j = min(j0 + dj, gw - 1)
                    wx = ax if dj else 1.0 - ax
                    weight = wy * wx
                    if sigma > 0.0:
                        weight *= np.exp(-abs(grey[y, x] - node_grey[i, j]) / sigma)
                    if valid[i, j] and node_seg[i, j] == seg[y, x] and weight > 0.0:
                        total += weight
                        su += weight * offsets[i, j, 0]
                        sv += weight * offsets[i, j, 1]
            if total > 1e-6:
                out[y, x, 0] = su / total
                out[y, x, 1] = sv / total
    return out
