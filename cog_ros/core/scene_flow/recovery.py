"""Objects the optical flow lost (thesis §4.3, "recovery from a poor optical flow
initialization"), first form.

A small object moving fast (a car crossing the view at 70 px per frame) is lost by
coarse-to-fine flow: DIS gives it neither the right flow nor a forward-backward consistent one,
so the motion test never marks it and the per-object fit has nothing to fit. The thesis recovers
such motions from the shape of the object's second-frame mask (a chamfer silhouette cost,
Eq. 4.10), which needs a second-frame segmentation; the cue here is appearance instead: SIFT
keypoints of the region matched into a window of the second image (Lowe's ratio test), and
PnP-RANSAC plus the Charbonnier fit of Eq. 4.5 on their 3D points. A recovered motion is kept
only where it explains the region's appearance clearly better than the flow its pixels have
(mean truncated grey difference between p and p + flow(p)), so occlusions of the static
background, which are untrusted too, stay as they are.

Candidate regions: without an instance map, the large connected regions of untrusted flow that
no object covers and that do not touch the image border (pixels leaving the view are the
ego-motion's job); the recovered object's mask is the region's surroundings that the new motion
explains better, within a disparity band of the region's. With an instance map, every large
instance without a motion whose flow is mostly untrusted; its mask is the instance.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from cog_ros.core.camera import StereoCamera
from cog_ros.core.config import param
from cog_ros.core.scene_flow.baseline import to_grey
from cog_ros.core.scene_flow.ego_motion import EgoMotion, points_at, project_points
from cog_ros.core.scene_flow.masks import mask_box
from cog_ros.core.scene_flow.object_motion import (
    ObjectMotion,
    ObjectMotionParams,
    fit_object_motion,
)

GREY_TRUNCATION = 40.0  # grey levels: one mismatched pixel counts at most this much
_COST_SMOOTHING_PX = 7
_CROP_PADDING_PX = 8


@dataclass(frozen=True, slots=True)
class RecoveryParams:
    """Finding and keeping the motions of objects the optical flow lost."""

    enabled: bool = param(True, 'recover lost objects from keypoint matches (last pass)')
    min_region_px: int = param(
        1500, 'untrusted regions (or instances) smaller than this are left alone', (1, 10**7)
    )
    open_px: int = param(9, 'morphological opening of the untrusted mask', (0, 101))
    untrusted_fraction: float = param(
        0.5, 'instance maps: an instance without a motion is a candidate past this', (0.0, 1.0)
    )
    search_columns_px: int = param(
        250, 'second-image window: the region box widened by this on each side', (0, 10000)
    )
    search_rows_px: int = param(60, '... and heightened by this', (0, 10000))
    ratio_test: float = param(0.8, "Lowe's ratio for a keypoint match", (0.1, 1.0))
    min_inliers: int = param(20, 'PnP-RANSAC inliers a recovered motion needs', (6, 10**6))
    min_cost_gain: float = param(
        0.3,
        'keep a motion when its photometric cost is below (1 - this) x that of the current flow',
        (0.0, 1.0),
    )
    disparity_ratio: float = param(
        0.2, 'the recovered mask keeps pixels within this fraction of the region disparity',
        (0.0, 10.0),
    )  # fmt: skip
    mask_margin_px: int = param(
        20, 'the recovered mask may reach this far beyond the region box', (0, 1000)
    )


@dataclass(frozen=True, slots=True)
class _Frames:
    """What every candidate needs: grey images, the keypoint detector and the current flow."""

    grey_0: np.ndarray
    grey_1: np.ndarray
    disparity: np.ndarray
    flow: np.ndarray
    stereo: StereoCamera
    sift: Any  # cv2.SIFT


def recover_lost_objects(
    left_0: np.ndarray,
    left_1: np.ndarray,
    filled_disparity_0: np.ndarray,
    flow: np.ndarray,
    trusted: np.ndarray,
    objects: list[ObjectMotion],
    stereo: StereoCamera,
    *,
    instances: np.ndarray | None = None,
    params: RecoveryParams = RecoveryParams(),
    object_params: ObjectMotionParams = ObjectMotionParams(),
    rng: np.random.Generator,
) -> list[ObjectMotion]:
    """The objects ``objects`` missed whose motions keypoint matches recover (see the module
    doc); ``flow`` is the current estimate (what their pixels would keep), ``trusted`` the
    pixels whose optical flow passed the forward-backward check."""
    if not params.enabled:
        return []
    frames = _Frames(
        to_grey(left_0), to_grey(left_1), filled_disparity_0, flow, stereo, cv2.SIFT_create()
    )
    taken = np.zeros(trusted.shape, dtype=bool)
    for obj in objects:
        taken |= obj.mask
    found = []
    given = instances is not None
    for region, instance_id in _candidates(trusted, taken, instances, objects, params):
        motion = _match_motion(region, frames, params, object_params, rng)
        if motion is None:
            continue
        if given:
            mask, costs = region, _cost_maps(region, motion, frames)
        else:
            explained = _explained_mask(region, motion, taken, frames, params)
            if explained is None:
                continue
            mask, costs = explained
        if not _clearly_better(mask, *costs, params):
            continue
        ident = instance_id if given else len(objects) + len(found) + 1
        points = points_at(*np.nonzero(mask)[::-1], filled_disparity_0[mask], stereo)
        found.append(
            ObjectMotion(
                motion.r, motion.t, mask, motion.inliers, motion.matches,
                np.nanmean(points, axis=0), instance_id=ident,
            )
        )  # fmt: skip
        taken |= mask
    return found


def _candidates(
    trusted: np.ndarray,
    taken: np.ndarray,
    instances: np.ndarray | None,
    objects: list[ObjectMotion],
    params: RecoveryParams,
) -> list[tuple[np.ndarray, int]]:
    """(region mask, instance id or 0) of every candidate, largest first."""
    if instances is not None:
        with_motion = {obj.instance_id for obj in objects}
        ids, areas = np.unique(instances[instances > 0], return_counts=True)
        out = []
        for ident, area in sorted(zip(ids, areas, strict=True), key=lambda p: -p[1]):
            region = instances == ident
            lost = np.count_nonzero(region & ~trusted) >= params.untrusted_fraction * area
            if area >= params.min_region_px and int(ident) not in with_motion and lost:
                out.append((region, int(ident)))
        return out
    untrusted = (~trusted & ~taken).astype(np.uint8)
    if params.open_px > 1:
        kernel = np.ones((params.open_px, params.open_px), np.uint8)
        untrusted = cv2.morphologyEx(untrusted, cv2.MORPH_OPEN, kernel)
    _, labels, stats, _ = cv2.connectedComponentsWithStats(untrusted, connectivity=8)
    h, w = trusted.shape
    out = []
    for label in np.argsort(-stats[:, cv2.CC_STAT_AREA]):
        x, y, bw, bh, area = stats[label]
        if label == 0 or area < params.min_region_px:
            continue
        if x == 0 or y == 0 or x + bw == w or y + bh == h:
            continue  # leaves the view: the ego-motion's flow is all there is
        out.append((labels == label, 0))
    return out


def _match_motion(
    region: np.ndarray,
    frames: _Frames,
    params: RecoveryParams,
    object_params: ObjectMotionParams,
    rng: np.random.Generator,
) -> EgoMotion | None:
    """The rigid motion of ``region``'s keypoints matched into the second image, or None."""
    h, w = region.shape
    box = mask_box(region, _CROP_PADDING_PX)  # padded: SIFT keeps off the crop's border
    first, desc_0 = _keypoints(frames.sift, frames.grey_0, box, region[box])
    if len(first) < params.min_inliers:
        return None
    window = mask_box(region, params.search_rows_px, params.search_columns_px)
    second, desc_1 = _keypoints(frames.sift, frames.grey_1, window, None)
    if len(second) < 2:
        return None
    pairs = cv2.BFMatcher(cv2.NORM_L2).knnMatch(desc_0, desc_1, k=2)
    good = [
        p[0] for p in pairs if len(p) == 2 and p[0].distance < params.ratio_test * p[1].distance
    ]
    if len(good) < params.min_inliers:
        return None
    seen = second[[m.trainIdx for m in good]]
    first = first[[m.queryIdx for m in good]]
    cols = np.clip(np.round(first[:, 0]).astype(int), 0, w - 1)
    rows = np.clip(np.round(first[:, 1]).astype(int), 0, h - 1)
    d = frames.disparity[rows, cols]
    with np.errstate(invalid='ignore'):
        ok = np.isfinite(d) & (d > 0)
    if np.count_nonzero(ok) < params.min_inliers:
        return None
    points = points_at(first[ok, 0], first[ok, 1], d[ok], frames.stereo)
    fit = fit_object_motion(points, seen[ok], frames.stereo, params=object_params, rng=rng)
    if fit is None or fit[2] < params.min_inliers:
        return None
    r, t, inliers = fit
    return EgoMotion(r=r, t=t, inliers=inliers, matches=len(points))


def _keypoints(
    sift: Any, grey: np.ndarray, box: tuple[slice, slice], mask: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray]:
    """(N, 2) image positions and (N, 128) descriptors of the SIFT keypoints inside ``box``
    (and ``mask``, given in the box). The crop is what makes this cheap: OpenCV builds the
    scale space of the whole image it is given, mask or not."""
    crop = np.ascontiguousarray(grey[box])
    keypoints, descriptors = sift.detectAndCompute(
        crop, None if mask is None else mask.astype(np.uint8)
    )
    if descriptors is None or not keypoints:  # OpenCV returns (0, 128) for none found
        return np.zeros((0, 2)), np.zeros((0, 128), np.float32)
    offset = np.array([box[1].start, box[0].start], dtype=np.float64)
    return np.array([k.pt for k in keypoints]) + offset, descriptors


def pixel_costs(
    mask: np.ndarray, flow: np.ndarray, grey_0: np.ndarray, grey_1: np.ndarray
) -> np.ndarray:
    """Truncated |I_0(p) - I_1(p + flow)| of the ``mask`` pixels given their (N, 2) flow (a
    match without a flow or off the image costs the truncation)."""
    ys, xs = np.nonzero(mask)
    lost = ~np.isfinite(flow).all(axis=1)  # no disparity or behind the camera: off the image
    qx = np.where(lost, -1e4, xs + flow[:, 0]).astype(np.float32)[None]
    qy = np.where(lost, -1e4, ys + flow[:, 1]).astype(np.float32)[None]
    seen = cv2.remap(grey_1.astype(np.float32), qx, qy, cv2.INTER_LINEAR, borderValue=np.nan)[0]
    diff = np.abs(grey_0[ys, xs].astype(np.float32) - seen)
    return np.where(np.isfinite(diff), np.minimum(diff, GREY_TRUNCATION), GREY_TRUNCATION)


def _cost_maps(
    area: np.ndarray, motion: EgoMotion, frames: _Frames
) -> tuple[np.ndarray, np.ndarray]:
    """(H, W) photometric costs of ``area``'s pixels under ``motion`` and under the current
    flow (truncation elsewhere)."""
    moved, _ = project_points(frames.disparity, frames.stereo, motion, area)
    recovered = np.full(area.shape, GREY_TRUNCATION, np.float32)
    current = recovered.copy()
    recovered[area] = pixel_costs(area, moved, frames.grey_0, frames.grey_1)
    current[area] = pixel_costs(area, frames.flow[area], frames.grey_0, frames.grey_1)
    return recovered, current


def _explained_mask(
    region: np.ndarray,
    motion: EgoMotion,
    taken: np.ndarray,
    frames: _Frames,
    params: RecoveryParams,
) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray]] | None:
    """The connected pixels around ``region`` (within ``mask_margin_px`` of its box and the
    disparity band) that ``motion`` explains better than the current flow, with the cost maps
    (:func:`_cost_maps`) of every pixel it may contain; None if there is no such mask."""
    rows, cols = mask_box(region, params.mask_margin_px)
    median = float(np.nanmedian(frames.disparity[region]))
    area = np.zeros(region.shape, dtype=bool)
    with np.errstate(invalid='ignore'):
        band = np.abs(frames.disparity[rows, cols] - median) <= params.disparity_ratio * median
    area[rows, cols] = band & ~taken[rows, cols]
    if not area.any():
        return None
    recovered, current = _cost_maps(area, motion, frames)
    size = (_COST_SMOOTHING_PX, _COST_SMOOTHING_PX)
    better = area & (cv2.blur(recovered, size) < cv2.blur(current, size))
    count, labels, stats, _ = cv2.connectedComponentsWithStats(
        better.astype(np.uint8), connectivity=8
    )
    if count < 2:
        return None
    overlap = np.bincount(labels[region], minlength=count)
    overlap[0] = 0
    best = int(np.argmax(overlap))
    if overlap[best] == 0 or stats[best, cv2.CC_STAT_AREA] < params.min_region_px:
        return None
    return labels == best, (recovered, current)


def _clearly_better(
    mask: np.ndarray, recovered: np.ndarray, current: np.ndarray, params: RecoveryParams
) -> bool:
    """Whether the recovered motion explains ``mask``'s appearance clearly better than the
    current flow (``recovered``, ``current``: :func:`_cost_maps` over a superset of ``mask``)."""
    return float(recovered[mask].mean()) < (1.0 - params.min_cost_gain) * float(
        current[mask].mean()
    )
