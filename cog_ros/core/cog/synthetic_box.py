"""Ray-cast RGB-D images of one textured box (and an optional floor) for COG ground truth.

Textures are fixed in the box frame, so the same box seen from different camera poses carries
the same 3D edges: faces normal to the heading axis have stripes across the side axis (vertical
3D edges), faces normal to the side axis stripes across z (horizontal edges along the heading),
the top a checkerboard; each face has its own base colour. The floor is a checkerboard in the
upright frame. Colours are supersampled (``supersample``² rays per pixel, box-averaged) so that
edges are anti-aliased as in a real camera and gradient orientations follow the true edge
direction instead of the pixel staircase; depth is the pixel-centre ray's. No lighting.
"""

from __future__ import annotations

import numpy as np

from cog_ros.core.camera import PinholeCamera
from cog_ros.core.scene3d import Cuboid

_FACE_COLOURS = np.array(
    [[200, 60, 60], [60, 200, 60], [60, 60, 200], [200, 200, 60], [60, 200, 200], [200, 60, 200]],
    dtype=np.float64,
)


def _rays_upright(
    camera: PinholeCamera, r_upright_optical: np.ndarray, offset_px: tuple[float, float]
) -> np.ndarray:
    u, v = np.meshgrid(np.arange(camera.width_px), np.arange(camera.height_px))
    u = u + offset_px[0]
    v = v + offset_px[1]
    rays = np.stack(
        [(u - camera.cx) / camera.fx, (v - camera.cy) / camera.fy, np.ones(u.shape)], axis=-1
    )
    return rays @ np.asarray(r_upright_optical).T  # optical z = 1 along every ray


def _box_hit(rays: np.ndarray, box: Cuboid) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    axes = np.vstack([np.column_stack([box.axes_xy(), np.zeros(2)]), [0.0, 0.0, 1.0]])
    origin = -(axes @ box.center_m)  # camera centre in the box frame
    d = rays @ axes.T
    half = box.size_m / 2
    with np.errstate(divide='ignore', invalid='ignore'):
        t1 = (-half - origin) / d
        t2 = (half - origin) / d
    t_near_axis = np.minimum(t1, t2)
    t_near = np.nanmax(t_near_axis, axis=-1)
    t_far = np.nanmin(np.maximum(t1, t2), axis=-1)
    hit = (t_near <= t_far) & (t_near > 0)
    face_axis = np.nanargmax(t_near_axis, axis=-1)
    local = origin + t_near[..., None] * d
    return np.where(hit, t_near, np.inf), face_axis, local


def _stripes(x: np.ndarray, period_m: float) -> np.ndarray:
    return (np.floor(x / (period_m / 2)) % 2).astype(np.float64)


def _render_rays(
    rays: np.ndarray, box: Cuboid, floor_z_m: float | None, stripe_period_m: float
) -> tuple[np.ndarray, np.ndarray]:
    t_box, face_axis, local = _box_hit(rays, box)
    depth = np.full(rays.shape[:2], np.inf)
    rgb = np.zeros((*rays.shape[:2], 3))
    if floor_z_m is not None:
        with np.errstate(divide='ignore', invalid='ignore'):
            t_floor = np.where(rays[..., 2] < 0, floor_z_m / rays[..., 2], np.inf)
        on_floor = np.isfinite(t_floor)
        xy = rays[..., :2] * np.where(on_floor, t_floor, 0.0)[..., None]
        checker = (np.floor(xy[..., 0] / 0.5) + np.floor(xy[..., 1] / 0.5)) % 2
        rgb[on_floor] = (90 + 60 * checker[on_floor])[:, None]
        depth[on_floor] = t_floor[on_floor]
    on_box = t_box < depth
    positive = np.take_along_axis(local, face_axis[..., None], axis=-1)[..., 0] > 0
    face = 2 * face_axis + positive
    top = (_stripes(local[..., 0], stripe_period_m) + _stripes(local[..., 1], stripe_period_m)) % 2
    pattern = np.select(
        [face_axis == 0, face_axis == 1],
        [_stripes(local[..., 1], stripe_period_m), _stripes(local[..., 2], stripe_period_m)],
        top,
    )
    colour = _FACE_COLOURS[face] * (0.45 + 0.55 * pattern[..., None])
    rgb[on_box] = colour[on_box]
    depth[on_box] = t_box[on_box]
    return rgb, depth


def render_box_scene(
    box: Cuboid,
    camera: PinholeCamera,
    r_upright_optical: np.ndarray,
    *,
    floor_z_m: float | None = None,
    stripe_period_m: float = 0.12,
    supersample: int = 4,
) -> tuple[np.ndarray, np.ndarray]:
    """(H, W, 3) uint8 RGB and (H, W) float64 depth (NaN where nothing is hit).

    ``box`` is in the upright frame of a camera at the origin with orientation
    ``r_upright_optical`` (upright = r @ optical).
    """
    offsets = (np.arange(supersample) + 0.5) / supersample - 0.5
    rgb = np.zeros((camera.height_px, camera.width_px, 3))
    for du in offsets:
        for dv in offsets:
            rays = _rays_upright(camera, r_upright_optical, (du, dv))
            rgb += _render_rays(rays, box, floor_z_m, stripe_period_m)[0]
    rgb /= supersample**2
    _, depth = _render_rays(
        _rays_upright(camera, r_upright_optical, (0.0, 0.0)), box, floor_z_m, stripe_period_m
    )
    depth[~np.isfinite(depth)] = np.nan
    return np.clip(np.round(rgb), 0, 255).astype(np.uint8), depth
