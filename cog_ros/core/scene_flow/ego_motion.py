"""Camera motion between two stereo frames from first-frame depth and optical flow, and the rigid
flow and second-frame disparity that motion explains (cascade stage 2).

Most of a road scene is static, so one rigid motion (R, t) of the camera explains the flow of
most pixels: a first-frame point X (back-projected from disparity) appears in the second left
image at the projection of R X + t. The motion is fitted to sparse point / flow-match pairs with
PnP inside RANSAC (moving objects and bad matches become outliers), then refined by
Levenberg-Marquardt on the inliers.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from cog_ros.core.camera import StereoCamera
from cog_ros.core.config import param
from cog_ros.core.errors import InputError, check_shape


@dataclass(frozen=True, slots=True)
class EgoMotionParams:
    """Sampling and RANSAC settings of the ego-motion fit."""

    sample_step_px: int = param(4, 'use every n-th pixel in x and y as a 3D-2D match', (1, 64))
    min_disparity_px: float = param(
        1.0, 'ignore points farther than this disparity (depth too uncertain)', (0.0, 1000.0)
    )
    ransac_reprojection_px: float = param(
        1.5, 'RANSAC inlier threshold on the reprojection error', (0.01, 100.0)
    )
    ransac_iterations: int = param(300, 'RANSAC iterations', (1, 100000))
    min_inliers: int = param(50, 'fewer inliers than this: no ego-motion', (6, 1000000))


@dataclass(frozen=True, slots=True, eq=False)
class EgoMotion:
    """X_1 = r @ X_0 + t for static points (left optical frames at t and t+1, metres)."""

    r: np.ndarray  # (3, 3)
    t: np.ndarray  # (3,)
    inliers: int
    matches: int

    @property
    def inlier_fraction(self) -> float:
        return self.inliers / self.matches if self.matches else 0.0


def points_at(
    xs: np.ndarray, ys: np.ndarray, disparity_px: np.ndarray, stereo: StereoCamera
) -> np.ndarray:
    """(N, 3) left-camera points of pixels (xs, ys) with (positive) disparities."""
    camera = stereo.left
    z = stereo.focal_px * stereo.baseline_m / np.asarray(disparity_px, dtype=np.float64)
    return np.stack([(xs - camera.cx) * z / camera.fx, (ys - camera.cy) * z / camera.fy, z], -1)


def pnp_ransac(
    points: np.ndarray,
    seen: np.ndarray,
    k: np.ndarray,
    *,
    reprojection_px: float,
    iterations: int,
    min_inliers: int,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """EPnP inside RANSAC (OpenCV's, seeded from ``rng``): (rvec, tvec, inlier indices) of the
    motion taking (N, 3) ``points`` to the (N, 2) pixels ``seen``; None below ``min_inliers``."""
    cv2.setRNGSeed(int(rng.integers(0, 2**31 - 1)))
    found, rvec, tvec, inliers = cv2.solvePnPRansac(
        points,
        seen,
        k,
        None,
        reprojectionError=reprojection_px,
        iterationsCount=iterations,
        confidence=0.999,
        flags=cv2.SOLVEPNP_EPNP,
    )
    if not found or inliers is None or len(inliers) < min_inliers:
        return None
    return rvec, tvec, inliers[:, 0]


def estimate_ego_motion(
    disparity_0: np.ndarray,
    flow: np.ndarray,
    stereo: StereoCamera,
    *,
    params: EgoMotionParams = EgoMotionParams(),
    rng: np.random.Generator,
) -> EgoMotion | None:
    """The camera motion that best explains ``flow`` for the points of ``disparity_0``; None when
    fewer than ``min_inliers`` matches support one. ``rng`` seeds OpenCV's RANSAC."""
    check_shape('disparity_0', disparity_0, (None, None))
    check_shape('flow', flow, (*disparity_0.shape, 2))
    step = params.sample_step_px
    d = disparity_0[::step, ::step]
    f = flow[::step, ::step]
    ys, xs = np.mgrid[0 : disparity_0.shape[0] : step, 0 : disparity_0.shape[1] : step]
    ok = np.isfinite(d) & (d > params.min_disparity_px) & np.isfinite(f).all(axis=-1)
    if np.count_nonzero(ok) < params.min_inliers:
        return None
    points = points_at(xs[ok], ys[ok], d[ok], stereo)
    seen = np.stack([xs[ok] + f[ok][:, 0], ys[ok] + f[ok][:, 1]], axis=-1).astype(np.float64)
    k = stereo.left.p[:, :3].astype(np.float64)
    found = pnp_ransac(
        points,
        seen,
        k,
        reprojection_px=params.ransac_reprojection_px,
        iterations=params.ransac_iterations,
        min_inliers=params.min_inliers,
        rng=rng,
    )
    if found is None:
        return None
    rvec, tvec, index = found
    rvec, tvec = cv2.solvePnPRefineLM(points[index], seen[index], k, None, rvec, tvec)
    return EgoMotion(
        r=cv2.Rodrigues(rvec)[0], t=tvec[:, 0].copy(), inliers=len(index), matches=len(points)
    )


@dataclass(frozen=True, slots=True, eq=False)
class RigidFlow:
    """What the ego-motion predicts per reference pixel (NaN where the disparity is missing)."""

    flow: np.ndarray  # (H, W, 2) float32
    disparity_1_ref: np.ndarray  # (H, W) float32: the second-frame disparity of the same point


def project_points(
    disparity_0: np.ndarray, stereo: StereoCamera, motion: EgoMotion, mask: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(N, 2) flow and (N,) second-frame disparity of the ``mask`` pixels' points moved by
    ``motion`` (NaN where the disparity is missing or the point ends behind the camera)."""
    camera = stereo.left
    ys, xs = np.nonzero(mask)
    d = disparity_0[ys, xs].astype(np.float64)
    with np.errstate(divide='ignore', invalid='ignore'):
        moved = points_at(xs, ys, np.where(d > 0, d, np.nan), stereo) @ motion.r.T + motion.t
        z = np.where(moved[:, 2] > 1e-6, moved[:, 2], np.nan)  # behind the camera: no flow
        u = camera.fx * moved[:, 0] / z + camera.cx - xs
        v = camera.fy * moved[:, 1] / z + camera.cy - ys
        disparity_1 = stereo.focal_px * stereo.baseline_m / z
    return np.stack([u, v], axis=-1).astype(np.float32), disparity_1.astype(np.float32)


def rigid_flow(disparity_0: np.ndarray, stereo: StereoCamera, motion: EgoMotion) -> RigidFlow:
    """Flow and second-frame disparity of every pixel if the scene were static."""
    check_shape('disparity_0', disparity_0, (None, None))
    if disparity_0.shape != (stereo.left.height_px, stereo.left.width_px):
        raise InputError(
            f'disparity_0 is {disparity_0.shape}, camera is '
            f'{(stereo.left.height_px, stereo.left.width_px)}'
        )
    everywhere = np.ones(disparity_0.shape, dtype=bool)
    flow, disparity_1 = project_points(disparity_0, stereo, motion, everywhere)
    h, w = disparity_0.shape
    return RigidFlow(flow=flow.reshape(h, w, 2), disparity_1_ref=disparity_1.reshape(h, w))
