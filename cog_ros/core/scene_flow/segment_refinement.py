"""Segmentation refinement of a moving segment (thesis §4.2.1, first form).

The motion test finds an object where its optical flow is trusted and disagrees with the
ego-motion, which misses its textureless paint, its windows and the edges where flow fails. The
thesis refines each instance mask with a binary CRF: a unary from the initial mask and
colour/disparity pairwise terms. Here the CRF is OpenCV's GrabCut — colour Gaussian mixtures
for object and background as unaries, a contrast-sensitive Potts term between neighbours,
solved by graph cut — on the segment's box plus a margin, started from the segment (its eroded
core certain, the rest probable, the margin probably background, the border certain background).
Disparity enters as a gate afterwards: a refined pixel must lie within ``disparity_ratio`` of
the segment's median disparity (the thesis' disparity pairwise term keeps the mask on one
surface in the same way).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from cog_ros.core.config import param

_CORE_ERODE_PX = 5  # the segment's pixels this far inside are certain object


@dataclass(frozen=True, slots=True)
class SegmentRefinementParams:
    """GrabCut refinement of each moving segment's mask (0 iterations: off)."""

    iterations: int = param(
        1, 'GrabCut iterations per moving segment (colour GMMs + graph cut); 0 = off', (0, 20)
    )
    margin_px: int = param(30, 'how far around the segment box the mask may grow', (1, 1000))
    disparity_ratio: float = param(
        0.2, 'refined pixels must be within this fraction of the segment disparity', (0.0, 10.0)
    )


def refine_segment(
    image_rgb: np.ndarray,
    mask: np.ndarray,
    filled_disparity: np.ndarray,
    *,
    params: SegmentRefinementParams = SegmentRefinementParams(),
) -> np.ndarray:
    """The refined (H, W) bool mask of one segment (see the module doc); the input mask itself
    when refinement is off or has nothing to work with (an empty mask; a crop so thin that its
    certain-background border covers the segment)."""
    if params.iterations == 0 or not mask.any():
        return mask
    h, w = mask.shape
    ys, xs = np.nonzero(mask)
    m = params.margin_px
    rows = slice(max(int(ys.min()) - m, 0), min(int(ys.max()) + m + 1, h))
    cols = slice(max(int(xs.min()) - m, 0), min(int(xs.max()) + m + 1, w))
    crop = mask[rows, cols]
    labels = np.full(crop.shape, cv2.GC_PR_BGD, np.uint8)
    labels[crop] = cv2.GC_PR_FGD
    kernel = np.ones((_CORE_ERODE_PX, _CORE_ERODE_PX), np.uint8)
    labels[cv2.erode(crop.astype(np.uint8), kernel).astype(bool)] = cv2.GC_FGD
    labels[0, :] = labels[-1, :] = cv2.GC_BGD
    labels[:, 0] = labels[:, -1] = cv2.GC_BGD
    if not (labels == cv2.GC_BGD).any() or not (labels % 2 == 1).any():
        return mask
    image = image_rgb if image_rgb.ndim == 3 else cv2.cvtColor(image_rgb, cv2.COLOR_GRAY2RGB)
    background, foreground = np.zeros((1, 65)), np.zeros((1, 65))
    try:
        cv2.grabCut(
            np.ascontiguousarray(image[rows, cols]),
            labels,
            None,
            background,
            foreground,
            params.iterations,
            cv2.GC_INIT_WITH_MASK,
        )
    except cv2.error:  # degenerate colours (too few distinct samples for a mixture): keep it
        return mask
    median = float(np.nanmedian(filled_disparity[mask]))
    with np.errstate(invalid='ignore'):
        close = np.abs(filled_disparity[rows, cols] - median) <= params.disparity_ratio * median
    refined = np.zeros_like(mask)
    refined[rows, cols] = (labels % 2 == 1) & close  # GC_FGD = 1, GC_PR_FGD = 3
    return refined
