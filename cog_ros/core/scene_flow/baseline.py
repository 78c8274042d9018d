"""Baseline scene flow: SGBM disparity per stereo pair, dense optical flow between left images,
and the second-frame disparity mapped into the reference frame (KITTI's ``disp_1``).

This is the initializer of the cascade (thesis Ch. 4 initializes from a non-semantic method).
Conventions: images are rectified, (H, W, 3) RGB or (H, W) grey uint8; disparity is in pixels
with NaN where invalid (left pixel x matches right pixel x - d); flow is (H, W, 2) float32
(u, v) in pixels from the reference (first) left image to the second one.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from cog_ros.core.errors import InputError, check_dtype
from cog_ros.core.scene_flow.params import BaselineSceneFlowParams, FlowParams, StereoParams

_SGBM_MODE = {
    'sgbm': cv2.STEREO_SGBM_MODE_SGBM,
    'hh': cv2.STEREO_SGBM_MODE_HH,
    'sgbm_3way': cv2.STEREO_SGBM_MODE_SGBM_3WAY,
    'hh4': cv2.STEREO_SGBM_MODE_HH4,
}
_DIS_PRESET = {
    'ultrafast': cv2.DISOPTICAL_FLOW_PRESET_ULTRAFAST,
    'fast': cv2.DISOPTICAL_FLOW_PRESET_FAST,
    'medium': cv2.DISOPTICAL_FLOW_PRESET_MEDIUM,
}


def _check_image(name: str, image: np.ndarray) -> None:
    check_dtype(name, image, [np.uint8])
    if image.ndim not in (2, 3) or (image.ndim == 3 and image.shape[2] != 3):
        raise InputError(f'{name}: expected shape (H, W) or (H, W, 3), got {image.shape}')


def _check_pair(name_a: str, a: np.ndarray, name_b: str, b: np.ndarray) -> None:
    _check_image(name_a, a)
    _check_image(name_b, b)
    if a.shape != b.shape:
        raise InputError(
            f'{name_a} and {name_b} must have the same shape, got {a.shape} vs {b.shape}'
        )


# OpenCV's DIS flow raises for images with a side shorter than this (its coarsest patch grid).
DIS_MIN_SIDE_PX = 12


def flow_size_problem(shape: tuple[int, ...], params: FlowParams) -> str | None:
    """Why ``params.method`` cannot compute flow on images of ``shape`` (None when it can)."""
    height, width = shape[:2]
    if params.method == 'dis' and min(height, width) < DIS_MIN_SIDE_PX:
        return (
            f'{width}x{height} px is too small for DIS optical flow '
            f'(both sides must be >= {DIS_MIN_SIDE_PX} px)'
        )
    return None


def to_grey(image: np.ndarray) -> np.ndarray:
    """The luma of an RGB image (a grey image as it is)."""
    return image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)


def compute_disparity(left: np.ndarray, right: np.ndarray, *, params: StereoParams) -> np.ndarray:
    """SGBM disparity of a rectified pair: (H, W) float32 pixels, NaN where invalid (a matched
    disparity of exactly 0 too: KITTI's PNGs cannot hold it, and it means infinite depth)."""
    _check_pair('left', left, 'right', right)
    if params.match_on == 'grey':
        left, right = to_grey(left), to_grey(right)
    block = params.block_size_px
    matcher = cv2.StereoSGBM_create(
        minDisparity=params.min_disparity_px,
        numDisparities=params.num_disparities_px,
        blockSize=block,
        P1=params.p1_px2 * block * block,
        P2=params.p2_px2 * block * block,
        disp12MaxDiff=params.disp12_max_diff_px,
        uniquenessRatio=params.uniqueness_ratio_pct,
        speckleWindowSize=params.speckle_window_px,
        speckleRange=params.speckle_range_px,
        preFilterCap=params.pre_filter_cap,
        mode=_SGBM_MODE[params.mode],
    )
    # SGBM leaves the leftmost min+num disparity columns empty; padding the pair with replicated
    # border columns lets those pixels be matched (the uniqueness test rejects flat-pad matches).
    pad = params.min_disparity_px + params.num_disparities_px if params.pad_left else 0
    pad = max(pad, 0)
    if pad:
        left_in = cv2.copyMakeBorder(left, 0, 0, pad, 0, cv2.BORDER_REPLICATE)
        right_in = cv2.copyMakeBorder(right, 0, 0, pad, 0, cv2.BORDER_REPLICATE)
    else:
        left_in, right_in = left, right
    raw = matcher.compute(left_in, right_in)[:, pad:]
    disparity = raw.astype(np.float32) / 16.0
    disparity[raw < params.min_disparity_px * 16] = np.nan
    disparity[disparity <= 0] = np.nan
    return disparity


def compute_optical_flow(
    first: np.ndarray, second: np.ndarray, *, params: FlowParams
) -> np.ndarray:
    """Dense flow from ``first`` to ``second``: (H, W, 2) float32 (u, v) pixels."""
    _check_pair('first', first, 'second', second)
    problem = flow_size_problem(first.shape, params)
    if problem is not None:
        raise InputError(problem)
    a, b = to_grey(first), to_grey(second)
    if params.method == 'dis':
        dis = cv2.DISOpticalFlow_create(_DIS_PRESET[params.dis_preset])
        dis.setVariationalRefinementIterations(params.dis_variational_iterations)
        if params.dis_finest_scale >= 0:
            dis.setFinestScale(params.dis_finest_scale)
        flow = dis.calc(a, b, None)
    elif params.method == 'deepflow':
        flow = cv2.optflow.createOptFlow_DeepFlow().calc(a, b, None)
    else:
        flow = cv2.calcOpticalFlowFarneback(
            a,
            b,
            None,
            pyr_scale=0.5,
            levels=5,
            winsize=15,
            iterations=3,
            poly_n=5,
            poly_sigma=1.2,
            flags=0,
        )
    return np.ascontiguousarray(flow, dtype=np.float32)


def flow_targets(flow: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(H, W) float32 x and y of each reference pixel's match p + flow(p) in the second image,
    for ``cv2.remap``; −1 (outside any image) where the flow is NaN."""
    h, w = flow.shape[:2]
    grid_x, grid_y = np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32))
    with np.errstate(invalid='ignore'):
        map_x = grid_x + flow[..., 0]
        map_y = grid_y + flow[..., 1]
    map_x = np.where(np.isfinite(map_x), map_x, -1.0).astype(np.float32)
    map_y = np.where(np.isfinite(map_y), map_y, -1.0).astype(np.float32)
    return map_x, map_y


def warp_to_reference(values_next: np.ndarray, flow: np.ndarray) -> np.ndarray:
    """Sample a second-frame map at ``p + flow(p)``: the value seen by each reference pixel.

    Bilinear; NaN where the flow leaves the image, where the flow is NaN, or where any of the four
    neighbours is NaN (so invalid regions are never blurred into valid ones).
    """
    if flow.shape != (*values_next.shape[:2], 2):
        raise InputError(f'flow: expected shape {(*values_next.shape[:2], 2)}, got {flow.shape}')
    h, w = values_next.shape[:2]
    map_x, map_y = flow_targets(flow)
    warped = cv2.remap(
        values_next.astype(np.float32),
        map_x,
        map_y,
        interpolation=cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=np.nan,
    )
    outside = (map_x < 0) | (map_y < 0) | (map_x > w - 1) | (map_y > h - 1)
    warped[outside] = np.nan
    return warped


@dataclass(frozen=True, slots=True, eq=False)
class BaselineSceneFlow:
    """Result for one frame pair, everything in the reference (first left) image.

    Attributes:
        disparity_0: (H, W) float32 disparity of the first pair, NaN invalid.
        disparity_1: (H, W) float32 disparity of the second pair in its own image.
        disparity_1_ref: (H, W) float32 second-frame disparity at the reference pixel
            (``disparity_1`` sampled at ``p + flow(p)``), as KITTI's ``disp_1``.
        flow: (H, W, 2) float32 optical flow from the first to the second left image.
    """

    disparity_0: np.ndarray
    disparity_1: np.ndarray
    disparity_1_ref: np.ndarray
    flow: np.ndarray


def estimate_baseline_scene_flow(
    left_0: np.ndarray,
    right_0: np.ndarray,
    left_1: np.ndarray,
    right_1: np.ndarray,
    *,
    params: BaselineSceneFlowParams = BaselineSceneFlowParams(),
    disparity_0: np.ndarray | None = None,
    disparity_1: np.ndarray | None = None,
) -> BaselineSceneFlow:
    """Scene flow of two consecutive rectified stereo pairs.

    ``disparity_0`` / ``disparity_1`` may be passed when already computed (a node computes each
    pair's disparity once, when the pair arrives); they must equal :func:`compute_disparity`.
    """
    _check_pair('left_0', left_0, 'left_1', left_1)
    _check_pair('right_0', right_0, 'right_1', right_1)
    _check_pair('left_0', left_0, 'right_0', right_0)
    if disparity_0 is None:
        disparity_0 = compute_disparity(left_0, right_0, params=params.stereo)
    if disparity_1 is None:
        disparity_1 = compute_disparity(left_1, right_1, params=params.stereo)
    flow = compute_optical_flow(left_0, left_1, params=params.flow)
    return BaselineSceneFlow(
        disparity_0=disparity_0,
        disparity_1=disparity_1,
        disparity_1_ref=warp_to_reference(disparity_1, flow),
        flow=flow,
    )
