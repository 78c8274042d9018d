"""Per-yaw point bins, cell silhouette areas and the view-to-camera feature.

Yaw frame: for a cuboid yaw θ the heading axis is ``h = (cos θ, sin θ, 0)``, the side axis
``s = (-sin θ, cos θ, 0)``, and up ``z``; yaw-frame coordinates are ``q = (p·h, p·s, p_z)``.

COG bins (9): 3D edge directions ``d(α) = cos α · s + sin α · z``, α = 0°, 20°, ..., 160°, i.e.
the vertical half-disk through the side axis (the plane of the faces normal to the heading, which
a camera facing the object sees best). An image edge direction ``e`` at point ``p`` is the image
of exactly one disk direction: ``J d(α) ∥ e`` gives ``tan α = -cross(e, J s) / cross(e, J z)``.
The magnitude is split linearly in α between the two nearest bins (cyclic over 180°), which is
bilinear interpolation between neighbouring bins measured in the warped (projected) bin space.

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


def normal_bins(band: np.ndarray, azimuth_rad: np.ndarray, yaw_rad: float) -> np.ndarray:
    """(N,) int64 normal bins from elevation bands and upright azimuths (module docstring)."""
    local = azimuth_rad.astype(np.float64) - yaw_rad
    sector = np.floor(local / _SECTOR_RAD + 0.5).astype(np.int64) % 8
    return np.where(band == 0, 0, 1 + 8 * (band.astype(np.int64) - 1) + sector)


def cog_bin_coordinate(cog_terms: np.ndarray, yaw_rad: float) -> np.ndarray:
    """(N,) continuous COG bin coordinate in [0, 9): α / 20° of each point's disk direction."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    terms = cog_terms.astype(np.float64)
    cross_side = -s * terms[:, 0] + c * terms[:, 1]
    alpha = np.arctan2(-cross_side, terms[:, 2]) % math.pi
    return np.minimum(alpha / _COG_BIN_RAD, np.nextafter(COG_BINS, 0))


def yaw_bins(scene: SceneFeatures, yaw_rad: float, ids: np.ndarray | None = None) -> YawBins:
    """Yaw-frame coordinates and bins of the scene points ``ids`` (None: all) for one yaw."""

    def pick(array: np.ndarray) -> np.ndarray:
        return array if ids is None else np.take(array, ids, axis=0)

    p = pick(scene.points_m)
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    points_q = np.stack([c * p[:, 0] + s * p[:, 1], c * p[:, 1] - s * p[:, 0], p[:, 2]])
    t = cog_bin_coordinate(pick(scene.cog_terms), yaw_rad)
    low = np.floor(t).astype(np.int64)
    frac = t - low
    magnitude = pick(scene.gradient_magnitude).astype(np.float64)
    return YawBins(
        yaw_rad=float(yaw_rad),
        points_q=points_q,
        normal_bin=normal_bins(pick(scene.normal_band), pick(scene.normal_azimuth_rad), yaw_rad),
        cog_low=low % COG_BINS,
        cog_weight_low=magnitude * (1.0 - frac),
        cog_weight_high=magnitude * frac,
    )


def _project(
    points_up: np.ndarray, camera: PinholeCamera, r: np.ndarray, near_m: float
) -> np.ndarray:
    optical = points_up @ r
    z = np.maximum(optical[..., 2], near_m)
    u = camera.fx * optical[..., 0] / z + camera.cx
    v = camera.fy * optical[..., 1] / z + camera.cy
    return np.stack([u, v], axis=-1)


def _quad_area(d1: np.ndarray, d2: np.ndarray) -> np.ndarray:
    return 0.5 * np.abs(d1[..., 0] * d2[..., 1] - d1[..., 1] * d2[..., 0])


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
    ni, nj, nk = shape
    steps = [np.arange(n + 1, dtype=np.float64) for n in shape]
    bounds = [lower_q[:, a, None] + cell_q[:, a, None] * steps[a] for a in range(3)]  # (B, n+1)
    c, s = np.cos(yaw_rad), np.sin(yaw_rad)
    zero, one = np.zeros_like(c), np.ones_like(c)
    axes = np.stack(  # (B, 3, 3) rows h, s, z
        [np.stack([c, s, zero], -1), np.stack([-s, c, zero], -1), np.stack([zero, zero, one], -1)],
        axis=1,
    )
    nodes = (
        bounds[0][:, :, None, None, None] * axes[:, None, None, None, 0]
        + bounds[1][:, None, :, None, None] * axes[:, None, None, None, 1]
        + bounds[2][:, None, None, :, None] * axes[:, None, None, None, 2]
    )
    px = _project(nodes, camera, r_upright_optical, params.near_clip_m)  # (B, I+1, J+1, K+1, 2)
    # Faces normal to each yaw-frame axis, indexed by the node at their lowest corner.
    face_i = _quad_area(
        px[:, :, 1:, 1:] - px[:, :, :-1, :-1], px[:, :, :-1, 1:] - px[:, :, 1:, :-1]
    )
    face_j = _quad_area(
        px[:, 1:, :, 1:] - px[:, :-1, :, :-1], px[:, :-1, :, 1:] - px[:, 1:, :, :-1]
    )
    face_k = _quad_area(
        px[:, 1:, 1:, :] - px[:, :-1, :-1, :], px[:, :-1, 1:, :] - px[:, 1:, :-1, :]
    )
    # The camera centre (upright origin) in yaw-frame coordinates is 0 for every yaw.
    area = np.zeros((len(lower_q), ni, nj, nk))
    for axis, face in enumerate((face_i, face_j, face_k)):
        b = bounds[axis]
        near_low = b[:, :-1] > 0  # camera below the cell's lower face plane: that face shows
        near_high = b[:, 1:] < 0
        low = np.take(face, np.arange(shape[axis]), axis=axis + 1)
        high = np.take(face, np.arange(1, shape[axis] + 1), axis=axis + 1)
        view = [None, None, None]
        view[axis] = slice(None)
        index = (slice(None), *view)
        area += np.where(near_low[index], low, 0.0) + np.where(near_high[index], high, 0.0)
    return area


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
