"""Per-yaw point bins, cell silhouette areas and the view-to-camera feature.

Yaw frame: for a cuboid yaw θ the heading axis is ``h = (cos θ, sin θ, 0)``, the side axis
``s = (-sin θ, cos θ, 0)``, and up ``z``; yaw-frame coordinates are ``q = (p·h, p·s, p_z)``.

COG bins (9): 3D edge directions ``d(α) = cos α · s + sin α · z``, α = 0°, 20°, ..., 160°, i.e.
the vertical half-disk through the side axis (the plane of the faces normal to the heading, which
a camera facing the object sees best). An image edge direction ``e`` at point ``p`` is the image
of exactly one disk direction: ``J d(α) ∥ e`` gives ``tan α = -cross(e, J s) / cross(e, J z)``.
The magnitude is split linearly in α between the two nearest bins (cyclic over 180°), which is
bilinear interpolation between neighbouring bins measured in the warped (projected) bin space.

Image-angle bins (9, ``CogParams.orientation_bins='image'``, the Geom+HOG ablation): the same
channels, but α is the unsigned image angle of the gradient, ``atan2(dy, dx) mod 180°``, as in
HOG: fixed 2D bins that ignore the cuboid's pose, split between the two nearest bins the same way.

Normal bins (25), normal expressed in the yaw frame: bin 0 = up (elevation > 67.5°);
1-8 = upper ring (22.5°..67.5°), 9-16 = horizontal ring (-22.5°..22.5°), 17-24 = lower ring
(< -22.5°, includes down); within a ring, sector k covers azimuth (from the heading axis towards
the side axis) ``k · 45° ± 22.5°``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cog_ros.core.camera import PinholeCamera
from cog_ros.core.cog.fused import cell_silhouette_areas, yaw_frame_bins
from cog_ros.core.cog.params import COG_BINS, VIEW_RBF_CENTERS, CogParams
from cog_ros.core.cog.scene_features import SceneFeatures

_SECTOR_RAD = math.pi / 4
_COG_BIN_RAD = math.pi / COG_BINS


@dataclass(frozen=True, slots=True, eq=False)
class YawBins:
    """Per-point quantities that depend only on the cuboid yaw, for a subset of a scene's points.

    Attributes:
        yaw_rad: the yaw.
        points_q: (3, K) float64 yaw-frame point coordinates (rows: heading, side, z; rows
            keep the per-axis work on contiguous memory).
        normal_bin: (K,) int64 in 0..24.
        cog_low: (K,) int64 lower COG bin in 0..8; the upper one is ``(cog_low + 1) % 9``.
        cog_weight_low, cog_weight_high: (K,) float64 gradient magnitude split between them.
    """

    yaw_rad: float
    points_q: np.ndarray
    normal_bin: np.ndarray
    cog_low: np.ndarray
    cog_weight_low: np.ndarray
    cog_weight_high: np.ndarray

    def take(self, ids: np.ndarray) -> YawBins:
        """The bins of a subset (indices into this one)."""
        return YawBins(
            self.yaw_rad,
            np.take(self.points_q, ids, axis=1),
            np.take(self.normal_bin, ids),
            np.take(self.cog_low, ids),
            np.take(self.cog_weight_low, ids),
            np.take(self.cog_weight_high, ids),
        )


def yaw_axes(yaw_rad: float) -> np.ndarray:
    """(3, 3) rows: heading axis, side axis, up, in the upright frame."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    return np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])


def cog_bin_coordinate(cog_terms: np.ndarray, yaw_rad: float) -> np.ndarray:
    """(N,) continuous COG bin coordinate in [0, 9): α / 20° of each point's disk direction
    (``cog_low + fraction`` of :func:`yaw_bins`, from the same compiled pass)."""
    terms = np.ascontiguousarray(cog_terms, np.float32)
    n = len(terms)
    _, _, low, _, fraction = yaw_frame_bins(
        np.zeros((n, 3)), terms, np.ones(n, np.float32), np.ones(n, np.int8),
        np.zeros(n, np.float32), float(yaw_rad),
    )  # fmt: skip
    return low + fraction  # unit magnitude: the upper weight is the fraction


def yaw_bins(scene: SceneFeatures, yaw_rad: float, ids: np.ndarray | None = None) -> YawBins:
    """Yaw-frame coordinates and bins of the scene points ``ids`` (None: all) for one yaw
    (one compiled pass, :func:`cog_ros.core.cog.fused.yaw_frame_bins`; bins as the module
    docstring defines them)."""

    def pick(array: np.ndarray) -> np.ndarray:
        return np.ascontiguousarray(array if ids is None else np.take(array, ids, axis=0))

    magnitude = pick(scene.gradient_magnitude)
    q, normal_bin, low, w_low, w_high = yaw_frame_bins(
        pick(scene.points_m).astype(np.float64, copy=False),
        pick(scene.cog_terms),
        magnitude,
        pick(scene.normal_band),
        pick(scene.normal_azimuth_rad),
        float(yaw_rad),
    )
    if scene.orientation_bins == 'image':
        low, w_low, w_high = image_angle_bins(pick(scene.gradient), magnitude)
    return YawBins(float(yaw_rad), q, normal_bin, low, w_low, w_high)


def image_angle_bins(
    gradient: np.ndarray, magnitude: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """HOG-style bins of (N, 2) gradients (dx, dy): lower bin (N,) int64 of the unsigned image
    angle in 20° steps and the magnitude split linearly between it and the next (cyclic)."""
    angle = np.mod(np.arctan2(gradient[:, 1], gradient[:, 0]).astype(np.float64), math.pi)
    t = np.minimum(angle / (math.pi / COG_BINS), np.nextafter(COG_BINS, 0))
    low = np.floor(t)
    fraction = t - low
    m = np.asarray(magnitude, np.float64)
    return low.astype(np.int64) % COG_BINS, m * (1.0 - fraction), m * fraction


def grid_cell_areas(
    lower_q: np.ndarray,
    cell_q: np.ndarray,
    shape: tuple[int, int, int],
    yaw_rad: np.ndarray,
    camera: PinholeCamera,
    r_upright_optical: np.ndarray,
    *,
    params: CogParams,
) -> np.ndarray:
    """(B, I, J, K) image areas (px²) of the silhouettes of B grids of yaw-frame box cells.

    Grid b has cells of size ``cell_q[b]`` (3,) starting at yaw-frame corner ``lower_q[b]``
    (3,) for yaw ``yaw_rad[b]``. A convex cell's silhouette is covered exactly once by its
    camera-facing faces, so its area is the sum of their projected quadrilateral areas (exact
    for cells in front of the camera; corners nearer than ``near_clip_m`` are clamped).
    """
    r = np.ascontiguousarray(r_upright_optical, np.float64)
    lower_q = np.asarray(lower_q, np.float64)
    cell_q = np.asarray(cell_q, np.float64)
    yaw_rad = np.asarray(yaw_rad, np.float64)
    out = np.empty((len(lower_q), *shape))
    for b in range(len(lower_q)):
        out[b] = cell_silhouette_areas(
            lower_q[b], cell_q[b], *shape, float(yaw_rad[b]), r,
            camera.fx, camera.fy, camera.cx, camera.cy, float(params.near_clip_m),
        )  # fmt: skip
    return out


def view_to_camera(centers_m: np.ndarray, yaw_rad: np.ndarray, *, sigma: float) -> np.ndarray:
    """(M, 11) RBF expansion of x = heading · (floor-plane ray from the camera to the centre)."""
    ray = centers_m[:, :2]
    length = np.hypot(ray[:, 0], ray[:, 1])
    with np.errstate(invalid='ignore', divide='ignore'):
        x = np.where(
            length > 0,
            (np.cos(yaw_rad) * ray[:, 0] + np.sin(yaw_rad) * ray[:, 1]) / length,
            0.0,
        )
    return np.exp(-((x[:, None] - VIEW_RBF_CENTERS[None, :]) ** 2) / (2 * sigma**2))
