"""Per-image inputs of the COG cuboid features: upright points, gradients, normals (Sec. 3.2.1).

Everything a cuboid hypothesis needs is computed here once per image, per point, so that
:func:`cog_ros.core.cog.descriptor.cuboid_features` only rotates, bins and counts:

* gradients: [-1, 0, 1] and its transpose on each RGB channel of the unsmoothed image (intensity
  / 255 per pixel); the channel with the largest magnitude gives (dx, dy); dx is 0 in the first
  and last column, dy in the first and last row.
* normals: plane fits (:mod:`cog_ros.core.cog.normals`), oriented towards the camera.
* COG terms: with the edge direction ``e = (-dy, dx)`` (the gradient turned by 90°) and the
  projection Jacobian ``J`` at the point (upright frame, times depth), ``cross(e, J a)`` for the
  three upright axes a = x, y, z. An edge along 3D direction ``d`` at point ``p`` images along
  ``J(p) d``, so these three numbers let any yaw's 3D orientation bins be found in closed form.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cog_ros.core.camera import PinholeCamera
from cog_ros.core.cog.normals import knn_normals, organized_normals
from cog_ros.core.cog.params import CogParams
from cog_ros.core.cog.point_index import BucketGridIndex, build_bucket_grid_index
from cog_ros.core.datasets.sunrgbd import (
    TOOLBOX_MAX_DEPTH_M,
    SunRgbdFrame,
    r_world_camera_from_r_tilt,
    zero_based_camera,
)
from cog_ros.core.errors import InputError, check_dtype, check_shape

_UP_BAND_Z = float(np.sin(np.radians(67.5)))
_RING_BAND_Z = float(np.sin(np.radians(22.5)))


@dataclass(frozen=True, slots=True, eq=False)
class SceneFeatures:
    """One image's valid points with everything the cuboid descriptor needs, in index order.

    Attributes:
        points_m: (N, 3) float64 upright-frame points (x right, y forward, z up; camera at 0).
        pixel_uv: (N, 2) int32 0-based pixel (column u, row v) of each point.
        normals: (N, 3) float32 unit upright-frame normals, facing the camera.
        gradient: (N, 2) float32 image gradient (dx, dy) at each point's pixel, intensity/255
            per pixel.
        gradient_magnitude: (N,) float32.
        cog_terms: (N, 3) float32 ``cross(e, J a)`` for a = upright x, y, z (module docstring).
        normal_azimuth_rad: (N,) float32 azimuth of the normal in the floor plane, from +x.
        normal_band: (N,) int8 elevation band: 0 up (> 67.5°), 1 upper (22.5..67.5°),
            2 horizontal, 3 lower (< -22.5°).
        camera: the (0-based) camera of the image.
        r_upright_optical: (3, 3) rotation with ``upright = r @ optical``.
        point_weight: valid points per kept point (>= 1; > 1 after subsampling).
        index: upright-frame bucket grid; all per-point arrays are sorted in its order.
        orientation_bins: ``CogParams.orientation_bins`` the scene was prepared with: how
            :func:`cog_ros.core.cog.binning.yaw_bins` bins the gradients ('cog' or 'image').
    """

    points_m: np.ndarray
    pixel_uv: np.ndarray
    normals: np.ndarray
    gradient: np.ndarray
    gradient_magnitude: np.ndarray
    cog_terms: np.ndarray
    normal_azimuth_rad: np.ndarray
    normal_band: np.ndarray
    camera: PinholeCamera
    r_upright_optical: np.ndarray
    point_weight: float
    index: BucketGridIndex
    orientation_bins: str = 'cog'

    @property
    def num_points(self) -> int:
        return len(self.points_m)


def check_scene_params(scene: SceneFeatures, params: CogParams) -> None:
    """Raises InputError when ``scene`` was prepared with other orientation bins than
    ``params`` describe (the descriptor's COG channels would mean something else)."""
    if scene.orientation_bins != params.orientation_bins:
        raise InputError(
            f'scene: prepared with orientation_bins {scene.orientation_bins!r}, but params '
            f'bin {params.orientation_bins!r} (prepare it with the same CogParams)'
        )


def image_gradients(rgb: np.ndarray) -> np.ndarray:
    """(H, W, 2) float32 (dx, dy) of the strongest channel, [-1, 0, 1] filters, no smoothing.

    ``rgb`` is (H, W, 3) uint8 (scaled by 1/255) or float in [0, 1]. A derivative is 0 where
    its filter would leave the image (dx in the first/last column, dy in the first/last row).
    """
    check_shape('rgb', rgb, (None, None, 3))
    image = rgb.astype(np.float32) / 255.0 if rgb.dtype == np.uint8 else rgb.astype(np.float32)
    dx = np.zeros_like(image)
    dy = np.zeros_like(image)
    dx[:, 1:-1] = image[:, 2:] - image[:, :-2]
    dy[1:-1, :] = image[2:, :] - image[:-2, :]
    best = np.argmax(dx * dx + dy * dy, axis=-1)[..., None]
    return np.concatenate(
        [np.take_along_axis(dx, best, axis=-1), np.take_along_axis(dy, best, axis=-1)], axis=-1
    )


def _check_rotation(r: np.ndarray) -> np.ndarray:
    """The nearest proper rotation to ``r``; calibration files store rotations rounded (SUN
    RGB-D's Rtilt to 5 decimals), so small deviations are snapped, large ones rejected."""
    r = np.asarray(r, dtype=np.float64)
    check_shape('r_upright_optical', r, (3, 3))
    if (
        not np.all(np.isfinite(r))
        or np.abs(r @ r.T - np.eye(3)).max() > 1e-3
        or np.linalg.det(r) < 0
    ):
        raise InputError(f'r_upright_optical: expected a proper rotation matrix, got {r.tolist()}')
    u, _, vt = np.linalg.svd(r)
    return u @ np.diag([1.0, 1.0, np.linalg.det(u @ vt)]) @ vt


def cog_terms(
    points_up: np.ndarray, gradient: np.ndarray, camera: PinholeCamera, r: np.ndarray
) -> np.ndarray:
    """(N, 3) float32 ``cross(e, J a)`` for upright axes a = x, y, z (module docstring).

    ``points_up`` (N, 3) upright points, ``gradient`` (N, 2) image (dx, dy) there, ``r`` the
    optical-to-upright rotation.
    """
    optical = points_up @ r  # = (r.T @ p) per row
    z = np.maximum(optical[:, 2], 1e-9)
    # Jacobian of the projection times z (a positive factor the bin angle does not depend on).
    j_opt = np.zeros((len(points_up), 2, 3))
    j_opt[:, 0, 0] = camera.fx
    j_opt[:, 0, 2] = -camera.fx * optical[:, 0] / z
    j_opt[:, 1, 1] = camera.fy
    j_opt[:, 1, 2] = -camera.fy * optical[:, 1] / z
    j_up = j_opt @ r.T  # columns: image directions of the upright x, y, z axes
    e_u, e_v = -gradient[:, 1:2], gradient[:, 0:1]
    return (e_u * j_up[:, 1, :] - e_v * j_up[:, 0, :]).astype(np.float32)


def _normal_band(normals: np.ndarray) -> np.ndarray:
    z = normals[:, 2]
    band = np.full(len(z), 3, np.int8)
    band[z > -_RING_BAND_Z] = 2
    band[z >= _RING_BAND_Z] = 1
    band[z > _UP_BAND_Z] = 0
    return band


def prepare_scene(
    rgb: np.ndarray,
    depth_m: np.ndarray,
    camera: PinholeCamera,
    r_upright_optical: np.ndarray,
    *,
    params: CogParams = CogParams(),
    rng: np.random.Generator | None = None,
) -> SceneFeatures:
    """Points, gradients and normals of one RGB-D image for COG cuboid features.

    Args:
        rgb: (H, W, 3) uint8 RGB (or float in [0, 1]).
        depth_m: (H, W) depth along the optical axis in metres; NaN, inf or <= 0 is invalid.
        camera: 0-based pinhole camera of both images (``camera.backproject`` convention).
        r_upright_optical: (3, 3) rotation taking optical-frame vectors to the gravity-aligned
            upright frame (z up); for SUN RGB-D use :func:`prepare_sunrgbd_scene`.
        params: ``max_points`` (subsampling), ``normal_method``, ``normal_neighbors``,
            ``normal_window_px``, ``index_cell_m``, ``orientation_bins``.
        rng: draws the subsample; None means ``np.random.default_rng(0)``.
    """
    h, w = camera.height_px, camera.width_px
    check_shape('rgb', rgb, (h, w, 3))
    check_dtype('rgb', rgb, [np.uint8, np.float32, np.float64])
    check_shape('depth_m', depth_m, (h, w))
    check_dtype('depth_m', depth_m, [np.float32, np.float64])
    r = _check_rotation(r_upright_optical)
    depth = np.where(np.isfinite(depth_m) & (depth_m > 0), depth_m, np.nan)
    optical_hw3 = camera.backproject(depth)
    valid_index = np.flatnonzero(np.isfinite(depth).reshape(-1))
    cloud_up = optical_hw3.reshape(-1, 3)[valid_index] @ r.T
    kept = np.arange(len(valid_index))
    if len(valid_index) > params.max_points:
        rng = np.random.default_rng(0) if rng is None else rng
        kept = np.sort(rng.choice(len(valid_index), size=params.max_points, replace=False))
    pixel = valid_index[kept]
    points = cloud_up[kept]
    if len(cloud_up) < 3:  # no plane to fit: zero normals fall in no orientation's favour
        normals = np.zeros((len(points), 3), np.float32)
    elif params.normal_method == 'knn':
        normals = knn_normals(points, cloud_up, neighbors=params.normal_neighbors)
    else:
        organised = organized_normals(optical_hw3, window_px=params.normal_window_px)
        normals = organised.reshape(-1, 3)[pixel] @ r.T.astype(np.float32)
    normals = np.nan_to_num(normals, nan=0.0).astype(np.float32)
    gradient = image_gradients(rgb).reshape(-1, 2)[pixel]
    index, order = build_bucket_grid_index(points, cell_m=params.index_cell_m)
    points, pixel, normals, gradient = points[order], pixel[order], normals[order], gradient[order]
    v, u = np.divmod(pixel, w)
    arrays = {
        'points_m': points,
        'pixel_uv': np.column_stack([u, v]).astype(np.int32),
        'normals': normals,
        'gradient': gradient,
        'gradient_magnitude': np.hypot(gradient[:, 0], gradient[:, 1]).astype(np.float32),
        'cog_terms': cog_terms(points, gradient, camera, r),
        'normal_azimuth_rad': np.arctan2(normals[:, 1], normals[:, 0]).astype(np.float32),
        'normal_band': _normal_band(normals),
    }
    for value in arrays.values():
        value.setflags(write=False)
    r.setflags(write=False)
    return SceneFeatures(
        **arrays,
        camera=camera,
        r_upright_optical=r,
        point_weight=len(valid_index) / max(len(kept), 1),
        index=index,
        orientation_bins=params.orientation_bins,
    )


def sunrgbd_upright_rotation(r_tilt: np.ndarray) -> np.ndarray:
    """(3, 3) ``r_upright_optical`` of a SUN RGB-D frame: ``r_tilt @ T``, T: xyz -> (x, z, -y)."""
    return r_world_camera_from_r_tilt(r_tilt)


def sunrgbd_rgbd(
    frame: SunRgbdFrame,
) -> tuple[np.ndarray, np.ndarray, PinholeCamera, np.ndarray]:
    """A SUN RGB-D frame as the RGB-D inputs a robot gives (as ``cog-ros convert`` writes
    them): rgb, depth in metres (NaN missing, not clamped), 0-based camera, r_upright_optical."""
    depth_m = np.where(frame.depth_mm > 0, frame.depth_mm / 1000.0, np.nan)
    camera = zero_based_camera(frame.camera)
    return frame.rgb, depth_m, camera, sunrgbd_upright_rotation(frame.r_tilt)


def toolbox_depth_m(
    depth_m: np.ndarray, *, max_depth_m: float = TOOLBOX_MAX_DEPTH_M
) -> np.ndarray:
    """Float64 depth with NaN for invalid (NaN, inf, <= 0) and the rest clamped to
    ``max_depth_m``, as the SUN RGB-D toolbox reads depth (``read3dPoints``)."""
    depth = np.asarray(depth_m, np.float64)
    valid = np.isfinite(depth) & (depth > 0)
    return np.where(valid, np.minimum(depth, max_depth_m), np.nan)


def prepare_sunrgbd_scene(
    frame: SunRgbdFrame,
    *,
    params: CogParams = CogParams(),
    rng: np.random.Generator | None = None,
    max_depth_m: float = TOOLBOX_MAX_DEPTH_M,
) -> SceneFeatures:
    """:func:`prepare_scene` for a SUN RGB-D frame: toolbox points (0-based camera, depth clamped
    to ``max_depth_m``) in the toolbox upright frame, so the frame's annotated cuboids apply."""
    rgb, depth_m, camera, r_upright_optical = sunrgbd_rgbd(frame)
    depth_m = toolbox_depth_m(depth_m, max_depth_m=max_depth_m)
    return prepare_scene(rgb, depth_m, camera, r_upright_optical, params=params, rng=rng)
