"""Per-object rigid motion (thesis §4.2.3) for the moving segments of the cascade.

Each connected segment of moving pixels is one object. Its 6-DoF motion M = (R, t) is fitted to
the segment's first-frame points and trusted flow: PnP inside RANSAC for a start, then the
thesis' energy (Eq. 4.5) — the L1 distance between the motion flow x(M, d) and the optical flow,
plus a Charbonnier penalty nu * rho(angle) on each rotation component — minimised with a smooth
L1 (soft_l1) least-squares solver. The segment is then grown into neighbouring pixels that the
ego-motion does not explain and whose disparity is close to the object's (where optical flow
failed on the object, e.g. at its leading edge or leaving the image), and every segment pixel
gets the motion flow and the second-frame disparity of its point under M.

With an instance map from a segmenter (or ground truth), each instance is one object instead
(the thesis' cascade segments instances first): an instance enough of whose trusted pixels
move gets its motion fitted the same way, and its whole mask (no growth: the mask is the
segmenter's) takes it; a static instance (a parked car) keeps the ego-motion.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import cv2
import numpy as np
from scipy.optimize import least_squares

from cog_ros.core.camera import StereoCamera
from cog_ros.core.config import param
from cog_ros.core.scene_flow.ego_motion import EgoMotion, pnp_ransac, points_at, project_points
from cog_ros.core.scene_flow.joint_segmentation import SecondFrame
from cog_ros.core.scene_flow.segment_refinement import (
    SegmentRefinementParams,
    refine_segment_pair,
)


@dataclass(frozen=True, slots=True)
class ObjectMotionParams:
    """Segments, fitting and growth of the per-object rigid motions."""

    min_object_px: int = param(
        800, 'moving segments smaller than this keep their optical flow', (1, 10**7)
    )
    max_fit_points: int = param(3000, 'points per object in the motion fit', (10, 10**6))
    ransac_reprojection_px: float = param(2.0, 'PnP-RANSAC inlier threshold', (0.01, 100.0))
    charbonnier_nu: float = param(
        1.0, 'weight of the Charbonnier penalty on the rotation angles (Eq. 4.5)', (0.0, 1e6)
    )
    grow_px: int = param(
        0, 'grow each object this far into pixels the ego-motion does not explain', (0, 200)
    )
    grow_disparity_ratio: float = param(
        0.05, 'grown pixels must be within this fraction of the object disparity', (0.0, 10.0)
    )
    instance_moving_fraction: float = param(
        0.25,
        'with an instance map: an instance gets its own motion when at least this fraction of '
        'its trusted pixels moves (else it keeps the ego-motion, e.g. a parked car)',
        (0.0, 1.0),
    )
    refine: SegmentRefinementParams = SegmentRefinementParams()


@dataclass(frozen=True, slots=True, eq=False)
class ObjectMotion:
    """One object: X_1 = r @ X_0 + t for its points; ``mask`` its (grown) pixels;
    ``centre_m`` the mean of its fitted points at t (left camera frame at t); ``instance_id``
    its id in the segmentation output (the input instance's id when an instance map was given,
    else 1, 2, ... in the order found); ``mask_next`` its pixels in the second frame when the
    refinement inferred them (thesis 4.3), else None."""

    r: np.ndarray
    t: np.ndarray
    mask: np.ndarray
    inliers: int
    points: int
    centre_m: np.ndarray
    instance_id: int
    mask_next: np.ndarray | None = None


def _charbonnier_fit(
    points: np.ndarray,
    seen: np.ndarray,
    k: np.ndarray,
    rvec: np.ndarray,
    tvec: np.ndarray,
    nu: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Minimise sum |proj(R X + t) - seen|_1 + nu * sum rho(angle) (soft_l1 losses)."""
    weight = np.sqrt(nu / max(len(points), 1))

    def residuals(x: np.ndarray) -> np.ndarray:
        projected, _ = cv2.projectPoints(points, x[:3], x[3:], k, None)
        return np.concatenate([(projected[:, 0, :] - seen).ravel(), weight * x[:3]])

    start = np.concatenate([rvec.ravel(), tvec.ravel()])
    found = least_squares(residuals, start, loss='soft_l1', f_scale=1.0, max_nfev=50)
    return found.x[:3], found.x[3:]


def fit_object_motion(
    points: np.ndarray,
    seen: np.ndarray,
    stereo: StereoCamera,
    *,
    params: ObjectMotionParams,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray, int] | None:
    """(r, t, inliers) of one object from its (N, 3) points and (N, 2) second-frame pixels."""
    if len(points) < 6:
        return None
    if len(points) > params.max_fit_points:
        pick = rng.choice(len(points), params.max_fit_points, replace=False)
        points, seen = points[pick], seen[pick]
    k = stereo.left.p[:, :3].astype(np.float64)
    found = pnp_ransac(
        points,
        seen,
        k,
        reprojection_px=params.ransac_reprojection_px,
        iterations=200,
        min_inliers=6,
        rng=rng,
    )
    if found is None:
        return None
    rvec, tvec, index = found
    rvec, tvec = _charbonnier_fit(points[index], seen[index], k, rvec, tvec, params.charbonnier_nu)
    return cv2.Rodrigues(rvec)[0], tvec.copy(), len(index)


def _fit_points(disparity_0: np.ndarray, flow: np.ndarray, trusted: np.ndarray) -> np.ndarray:
    """(H, W) pixels a motion can be fitted to: trusted flow, a finite flow and a disparity."""
    with np.errstate(invalid='ignore'):
        usable = trusted & np.isfinite(disparity_0) & (disparity_0 > 0)
    return usable & np.isfinite(flow).all(axis=-1)


def _fit_segment(
    segment: np.ndarray,
    usable: np.ndarray,
    disparity_0: np.ndarray,
    flow: np.ndarray,
    stereo: StereoCamera,
    params: ObjectMotionParams,
    rng: np.random.Generator,
) -> ObjectMotion | None:
    """The motion of a segment's ``usable`` pixels (:func:`_fit_points`; mask: the segment,
    id 0)."""
    ys, xs = np.nonzero(segment & usable)
    use = (ys, xs)
    points = points_at(xs, ys, disparity_0[use], stereo)
    seen = np.stack([xs + flow[use][:, 0], ys + flow[use][:, 1]], axis=-1)
    fit = fit_object_motion(points, seen.astype(np.float64), stereo, params=params, rng=rng)
    if fit is None:
        return None
    r, t, inliers = fit
    return ObjectMotion(r, t, segment, inliers, len(points), points.mean(0), instance_id=0)


def _grown_box(stat: np.ndarray, grow_px: int, shape: tuple[int, int]) -> tuple[slice, slice]:
    """The rows and columns of a component's bounding box (OpenCV stats row) plus ``grow_px``
    on every side, clipped to the image: all a dilation by ``grow_px`` can reach."""
    x, y = int(stat[cv2.CC_STAT_LEFT]), int(stat[cv2.CC_STAT_TOP])
    w, h = int(stat[cv2.CC_STAT_WIDTH]), int(stat[cv2.CC_STAT_HEIGHT])
    rows = slice(max(y - grow_px, 0), min(y + h + grow_px, shape[0]))
    cols = slice(max(x - grow_px, 0), min(x + w + grow_px, shape[1]))
    return rows, cols


def estimate_object_motions(
    moving: np.ndarray,
    explained: np.ndarray,
    disparity_0: np.ndarray,
    filled_disparity_0: np.ndarray,
    flow: np.ndarray,
    trusted: np.ndarray,
    stereo: StereoCamera,
    *,
    params: ObjectMotionParams,
    rng: np.random.Generator,
    image: np.ndarray | None = None,
    second_frame: SecondFrame | None = None,
) -> list[ObjectMotion]:
    """The rigid motion of every large moving segment.

    ``moving``: pixels judged moving; ``explained``: pixels whose flow the ego-motion explains
    (never grown into); ``disparity_0`` the estimate (NaN holes), ``filled_disparity_0`` with
    holes filled; ``trusted``: pixels whose flow passed the forward-backward check; ``image``:
    the reference image, when given each grown mask is refined on it (``params.refine``,
    :mod:`cog_ros.core.scene_flow.segment_refinement`), with ``second_frame`` as its temporal
    link when given.
    """
    count, labels, stats, _ = cv2.connectedComponentsWithStats(
        moving.astype(np.uint8), connectivity=8
    )
    usable = _fit_points(disparity_0, flow, trusted)
    objects = []
    for label in range(1, count):
        if stats[label, cv2.CC_STAT_AREA] < params.min_object_px:
            continue
        segment = labels == label
        found = _fit_segment(segment, usable, disparity_0, flow, stereo, params, rng)
        if found is None:
            continue
        mask = segment
        if params.grow_px > 0:
            box = _grown_box(stats[label], params.grow_px, segment.shape)
            median = float(np.nanmedian(filled_disparity_0[segment]))
            kernel = cv2.getStructuringElement(
                cv2.MORPH_ELLIPSE, (2 * params.grow_px + 1, 2 * params.grow_px + 1)
            )
            band = cv2.dilate(segment[box].astype(np.uint8), kernel).astype(bool)
            with np.errstate(invalid='ignore'):
                near = filled_disparity_0[box] - median
                close = np.abs(near) <= params.grow_disparity_ratio * median
            mask = segment.copy()
            mask[box] |= band & close & ~explained[box]
        mask_next = None
        if image is not None:
            mask, mask_next = refine_segment_pair(
                image, mask, filled_disparity_0, params=params.refine, second_frame=second_frame
            )
        objects.append(
            replace(found, mask=mask, instance_id=len(objects) + 1, mask_next=mask_next)
        )
    return objects


def estimate_instance_motions(
    instances: np.ndarray,
    moving: np.ndarray,
    disparity_0: np.ndarray,
    flow: np.ndarray,
    trusted: np.ndarray,
    stereo: StereoCamera,
    *,
    params: ObjectMotionParams,
    rng: np.random.Generator,
) -> list[ObjectMotion]:
    """The rigid motion of every moving instance of an (H, W) id map (ids <= 0 are no object)
    with at least ``min_object_px`` pixels, in increasing id order; its mask is the instance.
    An instance moves when ``instance_moving_fraction`` of its trusted pixels are ``moving``;
    the others are left to the ego-motion, which is fitted to far more points."""
    ids, areas = np.unique(instances[instances > 0], return_counts=True)
    usable = _fit_points(disparity_0, flow, trusted)
    objects = []
    for instance_id in ids[areas >= params.min_object_px]:
        segment = instances == instance_id
        seen = np.count_nonzero(segment & trusted)
        if np.count_nonzero(segment & moving) < params.instance_moving_fraction * max(seen, 1):
            continue
        found = _fit_segment(segment, usable, disparity_0, flow, stereo, params, rng)
        if found is not None:
            objects.append(replace(found, instance_id=int(instance_id)))
    return objects


def apply_object_motions(
    objects: list[ObjectMotion],
    filled_disparity_0: np.ndarray,
    stereo: StereoCamera,
    flow: np.ndarray,
    disparity_1_ref: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Flow and second-frame disparity with every object's pixels moved by its motion."""
    flow, disparity_1_ref = flow.copy(), disparity_1_ref.copy()
    for obj in objects:
        motion = EgoMotion(r=obj.r, t=obj.t, inliers=obj.inliers, matches=obj.points)
        object_flow, object_d1 = project_points(filled_disparity_0, stereo, motion, obj.mask)
        moved = np.isfinite(object_flow).all(axis=-1)
        target = np.zeros(obj.mask.shape, dtype=bool)
        target[obj.mask] = moved
        flow[target] = object_flow[moved]
        moved_d1 = moved & np.isfinite(object_d1) & (object_d1 > 0)
        target[:] = False
        target[obj.mask] = moved_d1
        disparity_1_ref[target] = object_d1[moved_d1]
    return flow, disparity_1_ref


def segmentation_image(objects: Sequence[ObjectMotion], shape: tuple[int, int]) -> np.ndarray:
    """(H, W) uint16 ids: 0 static background, else each object's ``instance_id`` (later
    objects win where grown masks overlap)."""
    ids = np.zeros(shape, dtype=np.uint16)
    for obj in objects:
        ids[obj.mask] = obj.instance_id
    return ids


def object_travel(obj: ObjectMotion, ego: EgoMotion) -> np.ndarray:
    """Where the object's centre is at t+1, in the camera frame at t (so that start -> end is
    the object's own motion, not the camera's)."""
    moved = obj.r @ obj.centre_m + obj.t  # camera frame at t+1
    return ego.r.T @ (moved - ego.t)


def object_arrows_px(
    objects: Sequence[ObjectMotion], ego: EgoMotion, stereo: StereoCamera
) -> list[tuple[tuple[float, float], tuple[float, float], str]]:
    """Per object, for pictures: its centre's pixel at t, the pixel of where its own motion takes
    that centre (in the camera frame at t, see :func:`object_travel`), and a label
    ``"<id>: <metres> m"`` with the distance travelled. Objects behind the camera are skipped."""
    camera, arrows = stereo.left, []
    for obj in objects:
        end = object_travel(obj, ego)
        if obj.centre_m[2] <= 1e-6 or end[2] <= 1e-6:
            continue
        pixels = [
            (camera.fx * p[0] / p[2] + camera.cx, camera.fy * p[1] / p[2] + camera.cy)
            for p in (obj.centre_m, end)
        ]
        metres = float(np.linalg.norm(end - obj.centre_m))
        arrows.append((pixels[0], pixels[1], f'{obj.instance_id}: {metres:.2f} m'))
    return arrows
