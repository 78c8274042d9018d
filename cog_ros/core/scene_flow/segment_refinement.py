"""Segmentation refinement of a moving segment (thesis §4.2.1): GrabCut, then the thesis' CRF.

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

Then the thesis' own CRF (:mod:`segment_crf`: Eqs. 4.1-4.2, signed-distance unaries, colour and
disparity pairwise terms, §4.3's temporal terms when the second frame's segmentation is given,
weights learned by S-SVM with ``cog-ros train segmentation``) moves the GrabCut mask's border
onto the image and disparity edges near it. GrabCut first because the
CRF alone cannot grow a segment far beyond its border (its unaries come from the initial mask
only), while the colour models can; measured on held-out synthetic road scenes (seed 2018, 17
segments, mask IoU with the true instance): motion segment 0.833, GrabCut 0.918, the CRF alone
0.877, GrabCut then the CRF 0.929 (in another run: GrabCut 0.923, + the CRF 0.933, + its temporal
terms linked to the second frame's segmentation 0.942).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from cog_ros.core.config import param
from cog_ros.core.errors import InputError
from cog_ros.core.scene_flow.joint_segmentation import SecondFrame, refine_jointly
from cog_ros.core.scene_flow.masks import mask_box
from cog_ros.core.scene_flow.segment_crf import CRF_WEIGHTS, CrfSettings, refine_with_crf

# Learned jointly over both frames (thesis 4.3) on 141 segments of 80 synthetic road scenes
# (seeds 5, 31, 77, 404; README: the command, `cog-ros train segmentation --joint`).
# fmt: off
CRF_DEFAULT_WEIGHTS = (
    1.8571, 1.3856, 0.5221, 1.0099, 0.6043, 2.9474, -0.045,  # lambda 1-7, Eqs. 4.1-4.2
    0.3937, 1.0118, -1.4055, 1.4527,  # lambda 8-11, the temporal terms
)
# fmt: on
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
    crf: bool = param(True, "after GrabCut, the thesis' CRF with ``crf_weights``")
    instances: bool = param(
        False,
        "also refine a segmenter's instance masks (left/segmentation; without the temporal "
        'terms, which were learned on moving segments); off: instances are used as given',
    )
    crf_joint: bool = param(
        True,
        "infer the segment's second-frame mask together with its first-frame one (thesis 4.3: "
        'one graph cut over both frames); false: the second frame is a fixed estimate',
    )
    crf_weights: tuple[float, ...] = param(
        CRF_DEFAULT_WEIGHTS,
        'the CRF weights lambda_1..11 (Eqs. 4.1-4.2 and the temporal terms of 4.3), learned by '
        'cog-ros train segmentation',
    )
    crf_distance_scale_px: float = param(
        5.0, 'signed distance to the mask border mapped to 0..1 by sigmoid(d / this)', (0.01, 1e3)
    )
    crf_sigma_img: float = param(
        30.0, 'colour similarity exp(-|I_i - I_j| / this), RGB levels', (0.01, 1e4)
    )
    crf_sigma_disp_px: float = param(
        2.0, 'disparity similarity exp(-|d_i - d_j| / this)', (0.01, 1e4)
    )
    crf_band_px: float = param(
        15.0, 'the CRF labels pixels this close to the mask border; the rest keep it', (1.0, 1e4)
    )

    @property
    def crf_settings(self) -> CrfSettings:
        return CrfSettings(
            margin_px=self.margin_px,
            distance_scale_px=self.crf_distance_scale_px,
            sigma_img=self.crf_sigma_img,
            sigma_disp_px=self.crf_sigma_disp_px,
            band_px=self.crf_band_px,
        )

    def __post_init__(self) -> None:
        if len(self.crf_weights) != CRF_WEIGHTS:
            raise InputError(
                f'crf_weights: expected {CRF_WEIGHTS} values, got {len(self.crf_weights)}'
            )


def refine_segment(
    image_rgb: np.ndarray,
    mask: np.ndarray,
    filled_disparity: np.ndarray,
    *,
    params: SegmentRefinementParams = SegmentRefinementParams(),
    second_frame: SecondFrame | None = None,
) -> np.ndarray:
    """The refined (H, W) bool mask of one segment (see the module doc); the input mask itself
    when refinement is off or has nothing to work with (an empty mask; a crop so thin that its
    certain-background border covers the segment). ``second_frame``: the CRF's temporal link
    (:mod:`second_frame`), None without one."""
    return refine_segment_pair(
        image_rgb, mask, filled_disparity, params=params, second_frame=second_frame
    )[0]


def refine_segment_pair(
    image_rgb: np.ndarray,
    mask: np.ndarray,
    filled_disparity: np.ndarray,
    *,
    params: SegmentRefinementParams = SegmentRefinementParams(),
    second_frame: SecondFrame | None = None,
) -> tuple[np.ndarray, np.ndarray | None]:
    """:func:`refine_segment`'s mask and, when the CRF inferred it jointly (``crf_joint``,
    :mod:`joint_segmentation`), the segment's (H, W) bool mask in the second frame (else None)."""
    refined = _grabcut(image_rgb, mask, filled_disparity, params)
    if not params.crf or not refined.any():
        return refined, None
    pair = None
    if second_frame is not None and params.crf_joint:
        pair = refine_jointly(
            image_rgb, refined, filled_disparity, second_frame, params.crf_weights,
            params.crf_settings,
        )  # fmt: skip
    if pair is None:
        cue = None if second_frame is None else second_frame.cue
        crf = refine_with_crf(
            image_rgb, refined, filled_disparity, params.crf_weights, params.crf_settings,
            second_frame=cue,
        )  # fmt: skip
        pair = crf, None
    rows, cols = mask_box(mask, params.margin_px)  # the CRF's box is around the GrabCut mask
    within = np.zeros_like(pair[0])
    within[rows, cols] = pair[0][rows, cols]
    return within, pair[1]


def refine_instance_map(
    image_rgb: np.ndarray,
    instances: np.ndarray,
    filled_disparity: np.ndarray,
    *,
    params: SegmentRefinementParams,
    min_px: int,
) -> np.ndarray:
    """A copy of the (H, W) instance id map (ids <= 0: no object) with every instance of at
    least ``min_px`` pixels refined by :func:`refine_segment` (thesis §4.2.1: the segmenter's
    instances are the CRF's initial masks). A refined instance never takes another instance's
    pixels; pixels it gives up become 0."""
    out = instances.copy()
    ids, areas = np.unique(instances[instances > 0], return_counts=True)
    for instance_id in ids[areas >= min_px]:
        mask = instances == instance_id
        refined = refine_segment(image_rgb, mask, filled_disparity, params=params)
        out[mask & ~refined] = 0
        out[refined & (instances <= 0) & (out <= 0)] = instance_id
    return out


def _grabcut(
    image_rgb: np.ndarray,
    mask: np.ndarray,
    filled_disparity: np.ndarray,
    params: SegmentRefinementParams,
) -> np.ndarray:
    if params.iterations == 0 or not mask.any():
        return mask
    rows, cols = mask_box(mask, params.margin_px)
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
