"""Temporal geometric consistency (thesis §4.3, cascade iterations 2 and 3), first form.

After an iteration every reference pixel has a rigid motion (the camera's for the static
background, its object's otherwise). A pixel without a first-frame disparity (a stereo hole:
occlusion, no texture, failed uniqueness) can still have one in the *second* pair: the point
seen at p + f(p) in the second left image (f: the optical flow, a measurement independent of
the disparity), moved back by the pixel's motion, is a first-frame point. When that point
projects back onto p (within ``round_trip_px``: flow, motion and second disparity agree), its
disparity fills the hole. Measured disparities
are kept as they are; the thesis' CRF over both frames (Eq. 4.9) is not built yet.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from cog_ros.core.camera import StereoCamera
from cog_ros.core.config import param
from cog_ros.core.errors import check_shape
from cog_ros.core.scene_flow.baseline import flow_targets
from cog_ros.core.scene_flow.ego_motion import points_at


@dataclass(frozen=True, slots=True)
class TemporalParams:
    """How second-frame disparities fill first-frame holes in iterations 2 and 3."""

    round_trip_px: float = param(
        0.5,
        'a hole takes the second pair disparity only if its point moved back lands this close',
        (0.0, 100.0),
    )


def fill_holes_from_second_pair(
    disparity_0: np.ndarray,
    disparity_1: np.ndarray,
    flow: np.ndarray,
    motions: Sequence[tuple[np.ndarray, np.ndarray, np.ndarray]],
    stereo: StereoCamera,
    *,
    params: TemporalParams = TemporalParams(),
) -> np.ndarray:
    """``disparity_0`` with holes (NaN) filled from ``disparity_1`` (the second pair's, in the
    second left image) through ``flow`` and each pixel's motion.

    ``motions``: (r, t, mask) per motion, X_1 = r @ X_0 + t for the pixels of the (H, W) bool
    ``mask`` (the first one found wins where masks overlap). Returns a new float32 array.
    """
    check_shape('disparity_0', disparity_0, (None, None))
    check_shape('disparity_1', disparity_1, disparity_0.shape)
    check_shape('flow', flow, (*disparity_0.shape, 2))
    h, w = disparity_0.shape
    ys, xs = np.mgrid[0:h, 0:w]
    qx, qy = flow_targets(flow)
    known = np.where(np.isfinite(disparity_1) & (disparity_1 > 0), disparity_1, 0)
    seen = cv2.remap(known.astype(np.float32), qx, qy, cv2.INTER_NEAREST, borderValue=0)
    out = disparity_0.astype(np.float32, copy=True)
    todo = ~np.isfinite(disparity_0) & (seen > 0)
    camera = stereo.left
    for r, t, mask in motions:
        pick = todo & mask
        if not pick.any():
            continue
        todo &= ~pick
        second = points_at(
            qx[pick].astype(np.float64), qy[pick].astype(np.float64), seen[pick], stereo
        )
        first = (second - t) @ r  # r.T @ (X_1 - t), row-wise
        z = first[:, 2]
        with np.errstate(divide='ignore', invalid='ignore'):
            u = camera.fx * first[:, 0] / z + camera.cx
            v = camera.fy * first[:, 1] / z + camera.cy
            back = np.hypot(u - xs[pick], v - ys[pick])
            ok = (z > 1e-6) & (back <= params.round_trip_px)
            values = np.where(ok, stereo.focal_px * stereo.baseline_m / z, np.nan)
        out[pick] = values
    return out
