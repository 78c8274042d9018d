"""Procedural two-frame stereo scenes (a driving-like street) with exact scene-flow ground truth.

A ground plane, a far wall, static fronto-parallel panels and 0-3 moving boxes are ray cast in
numpy for the left and right cameras at t0 and t1 (the camera moves forward and yaws between the
two). Ground truth follows the KITTI 2015 scene-flow conventions, all at pixel centres of the t0
left image: ``disp_*_0`` = f*B/z at t0, ``disp_*_1`` = disparity at t1 of the same 3D point,
``flow_*`` = its t1 projection minus the t0 pixel; ``occ`` maps are valid wherever the point is
in front of the camera at t1, ``noc`` maps only where it is also inside the image and visible
(not hidden by another surface) in the views involved. Frame: optical (x right, y down, z forward).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cog_ros.core.camera import StereoCamera
from cog_ros.core.errors import InputError
from cog_ros.core.synthetic.stereo_scene_geometry import (
    FrontoPlane,
    MovingBox,
    SceneSurfaces,
    cast_rays,
    shade,
    yaw_rotation,
)

MAX_OBJECTS = 3
_N_OCTAVES = 9
_WAVES_PER_OCTAVE = 4
_FINEST_WAVELENGTH_M = 0.04
_VISIBLE_REL_TOL = 1e-6


@dataclass(frozen=True, slots=True)
class StereoSceneParams:
    """Tunables of :func:`render_stereo_scene` (defaults: a KITTI-like camera at ~0.3 scale).

    ``n_static_planes`` panels are placed within ``static_plane_depth_range_m``; moving boxes have
    centres within ``object_depth_range_m`` and random speeds in +-``max_object_speed_mps`` along
    their heading. The camera moves ``ego_speed_mps * dt_s`` forward and yaws
    ``ego_yaw_rate_rad_s * dt_s`` between t0 and t1.
    """

    width_px: int = 384
    height_px: int = 128
    focal_px: float = 224.0
    baseline_m: float = 0.54
    camera_height_m: float = 1.65
    dt_s: float = 0.1
    n_objects: int = 2
    n_static_planes: int = 3
    ego_speed_mps: float = 8.0
    ego_yaw_rate_rad_s: float = 0.1
    max_object_speed_mps: float = 10.0
    max_object_yaw_rate_rad_s: float = 0.3
    object_depth_range_m: tuple[float, float] = (9.0, 22.0)
    static_plane_depth_range_m: tuple[float, float] = (28.0, 45.0)
    wall_depth_m: float = 60.0
    supersampling: int = 2
    texture_max_cycles_per_px: float = 0.25
    image_noise_std: float = 0.0
    shadow_gain: float = 1.0
    sun_elevation_deg: float = 40.0
    sun_azimuth_deg: float = 30.0

    def __post_init__(self) -> None:
        def require(ok: bool, what: str, value: object) -> None:
            if not ok:
                raise InputError(f'StereoSceneParams: expected {what}, got {value!r}')

        def require_int(name: str, lo: int, hi: int) -> None:
            value = getattr(self, name)
            require(isinstance(value, int) and lo <= value <= hi, f'{name} in [{lo}, {hi}]', value)

        require_int('width_px', 16, 4096)
        require_int('height_px', 16, 4096)
        require_int('n_objects', 0, MAX_OBJECTS)
        require_int('n_static_planes', 0, 16)
        require_int('supersampling', 1, 4)
        for name in ('focal_px', 'baseline_m', 'camera_height_m', 'dt_s', 'wall_depth_m'):
            value = getattr(self, name)
            require(math.isfinite(value) and value > 0, f'{name} > 0', value)
        for name in (
            'ego_speed_mps',
            'max_object_speed_mps',
            'max_object_yaw_rate_rad_s',
            'image_noise_std',
        ):
            value = getattr(self, name)
            require(math.isfinite(value) and value >= 0, f'{name} >= 0', value)
        require(
            abs(self.ego_speed_mps * self.dt_s) <= 3.0,
            'ego_speed_mps * dt_s <= 3 m per frame',
            self.ego_speed_mps * self.dt_s,
        )
        require(
            math.isfinite(self.ego_yaw_rate_rad_s)
            and abs(self.ego_yaw_rate_rad_s * self.dt_s) <= 0.2,
            '|ego_yaw_rate_rad_s * dt_s| <= 0.2 rad per frame',
            self.ego_yaw_rate_rad_s,
        )
        require(
            self.max_object_speed_mps * self.dt_s <= 3.0,
            'max_object_speed_mps * dt_s <= 3 m per frame',
            self.max_object_speed_mps,
        )
        near, far = self.object_depth_range_m
        require(
            6.0 <= near <= far,
            'object_depth_range_m (near, far) with 6 <= near <= far',
            self.object_depth_range_m,
        )
        lo, hi = self.static_plane_depth_range_m
        require(
            far + 5.0 <= lo <= hi < self.wall_depth_m,
            'static_plane_depth_range_m (lo, hi) with object far + 5 <= lo <= hi < '
            f'wall_depth_m={self.wall_depth_m}',
            self.static_plane_depth_range_m,
        )
        require(0.0 <= self.shadow_gain <= 1.0, 'shadow_gain in [0, 1]', self.shadow_gain)
        require(
            5.0 <= self.sun_elevation_deg <= 90.0,
            'sun_elevation_deg in [5, 90]',
            self.sun_elevation_deg,
        )
        require(
            math.isfinite(self.sun_azimuth_deg), 'a finite sun_azimuth_deg', self.sun_azimuth_deg
        )
        require(
            0.05 <= self.texture_max_cycles_per_px <= 0.5,
            'texture_max_cycles_per_px in [0.05, 0.5]',
            self.texture_max_cycles_per_px,
        )


@dataclass(frozen=True, slots=True, eq=False)
class SyntheticStereoScene:
    """Two rectified stereo frames and their exact ground truth.

    Attributes:
        stereo: the rectified camera pair (left is the reference).
        left_0, right_0, left_1, right_1: (H, W, 3) uint8 RGB images at t0 and t1.
        ground_truth: 'disp_occ_0', 'disp_noc_0', 'disp_occ_1', 'disp_noc_1' (H, W) float32 px;
            'flow_occ', 'flow_noc' (H, W, 2) float32 px (u, v); NaN = invalid; 'obj_map' (H, W)
            uint8 (0 background, k = ``objects[k - 1]``).
        dt_s: time between t0 and t1.
        camera_motion: (4, 4) pose of the left camera at t1 in the left-camera-at-t0 frame.
        objects: the moving boxes, in the left-camera-at-t0 frame.
    """

    stereo: StereoCamera
    left_0: np.ndarray
    right_0: np.ndarray
    left_1: np.ndarray
    right_1: np.ndarray
    ground_truth: dict[str, np.ndarray]
    dt_s: float
    camera_motion: np.ndarray
    objects: tuple[MovingBox, ...]


def render_stereo_scene(
    params: StereoSceneParams,
    *,
    rng: np.random.Generator,
) -> SyntheticStereoScene:
    """Sample a random street scene; render it with exact ground truth (same rng, same bytes)."""
    w, h = params.width_px, params.height_px
    stereo = StereoCamera.from_focal_baseline(
        params.focal_px,
        params.baseline_m,
        (w - 1) / 2,
        (h - 1) / 2,
        w,
        h,
    )
    scene = _sample_scene(params, rng)
    yaw = params.ego_yaw_rate_rad_s * params.dt_s
    rotation_1 = yaw_rotation(yaw)
    # Drive along the mean heading of the frame interval.
    origin_1 = yaw_rotation(yaw / 2) @ np.array([0.0, 0.0, params.ego_speed_mps * params.dt_s])
    motion = np.eye(4)
    motion[:3, :3], motion[:3, 3] = rotation_1, origin_1
    views = {
        'left_0': (np.eye(3), np.zeros(3), 0.0),
        'right_0': (np.eye(3), np.array([params.baseline_m, 0.0, 0.0]), 0.0),
        'left_1': (rotation_1, origin_1, params.dt_s),
        'right_1': (rotation_1, origin_1 + rotation_1[:, 0] * params.baseline_m, params.dt_s),
    }
    images = {
        name: _render_view(scene, params, stereo, *view, rng) for name, view in views.items()
    }
    ground_truth = _ground_truth(scene, params, stereo, views)
    return SyntheticStereoScene(
        stereo=stereo,
        ground_truth=ground_truth,
        dt_s=params.dt_s,
        camera_motion=motion,
        objects=scene.boxes,
        **images,
    )


def _pixel_rays(
    stereo: StereoCamera,
    rotation: np.ndarray,
    u: np.ndarray,
    v: np.ndarray,
) -> np.ndarray:
    """(N, 3) world-frame ray directions with unit depth in the camera for pixels (u, v)."""
    cam = stereo.left
    local = np.stack(
        [(u.ravel() - cam.cx) / cam.fx, (v.ravel() - cam.cy) / cam.fy, np.ones(u.size)],
        axis=1,
    )
    return local @ rotation.T


def _render_view(
    scene: SceneSurfaces,
    params: StereoSceneParams,
    stereo: StereoCamera,
    rotation: np.ndarray,
    origin: np.ndarray,
    time_s: float,
    rng: np.random.Generator,
) -> np.ndarray:
    s, w, h = params.supersampling, params.width_px, params.height_px
    sub = (np.arange(s) + 0.5) / s - 0.5
    u = (np.arange(w)[:, None] + sub[None, :]).ravel()
    v = (np.arange(h)[:, None] + sub[None, :]).ravel()
    uu, vv = np.meshgrid(u, v)
    hits = cast_rays(scene, origin, _pixel_rays(stereo, rotation, uu, vv), time_s)
    rgb = shade(
        scene, hits, focal_px=params.focal_px, max_cycles_per_px=params.texture_max_cycles_per_px
    )
    image = rgb.reshape(h, s, w, s, 3).mean(axis=(1, 3))
    if params.image_noise_std > 0:
        image = image + rng.normal(0.0, params.image_noise_std, image.shape)
    return np.clip(np.rint(image), 0, 255).astype(np.uint8)


def _visible(
    scene: SceneSurfaces,
    stereo: StereoCamera,
    view: tuple[np.ndarray, np.ndarray, float],
    u: np.ndarray,
    v: np.ndarray,
    depth: np.ndarray,
) -> np.ndarray:
    """Whether points at ``depth`` on the rays through (u, v) are in the image and unoccluded."""
    rotation, origin, time_s = view
    cam = stereo.left
    # The image spans the pixel areas [-0.5, W - 0.5] x [-0.5, H - 0.5].
    inside = (u >= -0.5) & (u <= cam.width_px - 0.5) & (v >= -0.5) & (v <= cam.height_px - 0.5)
    out = np.zeros(u.shape, dtype=bool)
    if np.any(inside):
        rays = _pixel_rays(stereo, rotation, u[inside], v[inside])
        hits = cast_rays(scene, origin, rays, time_s)
        out[inside] = hits.depth >= depth[inside] * (1 - _VISIBLE_REL_TOL)
    return out


def _ground_truth(
    scene: SceneSurfaces,
    params: StereoSceneParams,
    stereo: StereoCamera,
    views: dict[str, tuple[np.ndarray, np.ndarray, float]],
) -> dict[str, np.ndarray]:
    w, h = params.width_px, params.height_px
    cam = stereo.left
    fb = params.focal_px * params.baseline_m
    uu, vv = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    u0, v0 = uu.ravel(), vv.ravel()
    hits = cast_rays(scene, np.zeros(3), _pixel_rays(stereo, np.eye(3), uu, vv), 0.0)
    hit = hits.surface >= 0
    depth_0 = np.where(hit, hits.point_t0[:, 2], np.nan)
    points_1 = hits.point_t0.copy()
    obj_map = np.zeros(u0.shape, dtype=np.uint8)
    for k, box in enumerate(scene.boxes):
        on_box = hits.surface == scene.first_box_surface + k
        points_1[on_box] = box.move_points(hits.point_t0[on_box], params.dt_s)
        obj_map[on_box] = box.object_id
    rotation_1, origin_1, _ = views['left_1']
    cam_1 = (points_1 - origin_1) @ rotation_1
    front = hit & (cam_1[:, 2] > 1e-3)
    depth_1 = np.where(front, cam_1[:, 2], np.nan)
    # Both ends of the flow are projections of the same point, so a static scene gives exactly 0.
    with np.errstate(divide='ignore', invalid='ignore'):
        disp_0 = fb / depth_0
        disp_1 = fb / depth_1
        start = np.stack(
            [
                cam.fx * hits.point_t0[:, 0] / depth_0 + cam.cx,
                cam.fy * hits.point_t0[:, 1] / depth_0 + cam.cy,
            ],
            axis=1,
        )
        end = np.stack(
            [cam.fx * cam_1[:, 0] / depth_1 + cam.cx, cam.fy * cam_1[:, 1] / depth_1 + cam.cy],
            axis=1,
        )
    # NaN coordinates (no hit, or behind the camera) compare False, i.e. count as outside.
    stereo_0 = _visible(scene, stereo, views['right_0'], u0 - disp_0, v0, depth_0)
    temporal = _visible(scene, stereo, views['left_1'], end[:, 0], end[:, 1], depth_1)
    stereo_1 = temporal & _visible(
        scene,
        stereo,
        views['right_1'],
        end[:, 0] - disp_1,
        end[:, 1],
        depth_1,
    )
    flow = end - start

    def image(values: np.ndarray, valid: np.ndarray) -> np.ndarray:
        masked = np.where(valid.reshape(valid.shape + (1,) * (values.ndim - 1)), values, np.nan)
        return masked.astype(np.float32).reshape((h, w, *values.shape[1:]))

    return {
        'disp_occ_0': image(disp_0, hit),
        'disp_noc_0': image(disp_0, stereo_0),
        'disp_occ_1': image(disp_1, front),
        'disp_noc_1': image(disp_1, stereo_1),
        'flow_occ': image(flow, front),
        'flow_noc': image(flow, temporal),
        'obj_map': obj_map.reshape(h, w),
    }


def _sample_scene(params: StereoSceneParams, rng: np.random.Generator) -> SceneSurfaces:
    ground_y = params.camera_height_m
    wall = FrontoPlane(params.wall_depth_m, (-np.inf, np.inf), (-np.inf, np.inf))
    planes = [wall]
    for _ in range(params.n_static_planes):
        depth = rng.uniform(*params.static_plane_depth_range_m)
        half_fov = depth * (params.width_px / 2) / params.focal_px
        x0 = rng.uniform(-1.2 * half_fov, 0.9 * half_fov)
        height = rng.uniform(3.0, 12.0)
        planes.append(
            FrontoPlane(depth, (x0, x0 + rng.uniform(4.0, 15.0)), (ground_y - height, ground_y))
        )
    boxes = _sample_boxes(params, rng)
    n_surfaces = 1 + len(planes) + len(boxes)
    base_rgb = rng.uniform(60.0, 190.0, (n_surfaces, 3))
    base_rgb[1 + len(planes) :] = rng.uniform(40.0, 215.0, (len(boxes), 3))
    k = _N_OCTAVES * _WAVES_PER_OCTAVE
    octave = np.repeat(np.arange(_N_OCTAVES), _WAVES_PER_OCTAVE) + rng.uniform(0.0, 1.0, k)
    wavelength = _FINEST_WAVELENGTH_M * 2.0**octave
    directions = rng.normal(size=(k, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    return SceneSurfaces(
        ground_y_m=ground_y,
        planes=tuple(planes),
        boxes=boxes,
        base_rgb=base_rgb,
        contrast=rng.uniform(0.3, 0.45, n_surfaces),
        material_offset_m=rng.uniform(-1000.0, 1000.0, (n_surfaces, 3)),
        face_gain=rng.uniform(0.6, 1.1, (len(boxes), 6)),
        wave_vectors=directions * (2 * np.pi / wavelength)[:, None],
        wave_phases=rng.uniform(0.0, 2 * np.pi, k),
        wave_rgb=1.0 + 0.35 * rng.normal(size=(k, 3)),
        shadow_gain=params.shadow_gain,
        sun_direction=_sun_direction(params),
    )


def _sun_direction(params: StereoSceneParams) -> np.ndarray:
    """Unit vector towards the sun (world frame, y down): azimuth from +z (ahead) towards +x."""
    elevation, azimuth = np.radians(params.sun_elevation_deg), np.radians(params.sun_azimuth_deg)
    return np.array(
        [
            np.cos(elevation) * np.sin(azimuth),
            -np.sin(elevation),
            np.cos(elevation) * np.cos(azimuth),
        ]
    )


def _sample_boxes(params: StereoSceneParams, rng: np.random.Generator) -> tuple[MovingBox, ...]:
    """Car-sized boxes on the ground, inside the t0 view, not overlapping at t0 or t1."""
    boxes: list[MovingBox] = []
    near_face_min_m = params.object_depth_range_m[0] - 2.5
    for _ in range(200 * max(params.n_objects, 1)):
        if len(boxes) == params.n_objects:
            break
        size = np.array([rng.uniform(1.5, 2.0), rng.uniform(1.3, 1.9), rng.uniform(3.2, 4.6)])
        depth = rng.uniform(*params.object_depth_range_m)
        lateral = depth * rng.uniform(-0.6, 0.6) * (params.width_px / 2) / params.focal_px
        yaw = rng.uniform(-0.4, 0.4)
        speed = rng.uniform(-1.0, 1.0) * params.max_object_speed_mps
        yaw_rate = rng.uniform(-1.0, 1.0) * params.max_object_yaw_rate_rad_s
        box = MovingBox(
            object_id=len(boxes) + 1,
            center_m=np.array([lateral, params.camera_height_m - size[1] / 2, depth]),
            size_m=size,
            yaw_rad=yaw,
            velocity_mps=yaw_rotation(yaw) @ np.array([0.0, 0.0, speed]),
            yaw_rate_rad_s=yaw_rate,
        )
        if _box_fits(box, boxes, params.dt_s, near_face_min_m):
            boxes.append(box)
    if len(boxes) != params.n_objects:
        raise InputError(
            f'could not place {params.n_objects} non-overlapping objects within '
            f'object_depth_range_m={params.object_depth_range_m}; placed {len(boxes)}'
        )
    return tuple(boxes)


def _box_fits(
    box: MovingBox,
    others: list[MovingBox],
    dt_s: float,
    near_face_min_m: float,
) -> bool:
    """Clear of the camera and of the other boxes at t0 and t1, and not mostly hidden at t0."""
    radius = _footprint_radius(box)
    for time_s in (0.0, dt_s):
        center = box.pose_at(time_s)[1]
        if center[2] - radius < near_face_min_m:
            return False
        for other in others:
            gap = np.hypot(*(center - other.pose_at(time_s)[1])[[0, 2]])
            if gap < radius + _footprint_radius(other) + 0.5:
                return False
    lo, hi = _view_interval(box)
    for other in others:
        other_lo, other_hi = _view_interval(other)
        if min(hi, other_hi) - max(lo, other_lo) > 0.5 * min(hi - lo, other_hi - other_lo):
            return False
    return True


def _footprint_radius(box: MovingBox) -> float:
    return float(np.hypot(box.size_m[0], box.size_m[2])) / 2


def _view_interval(box: MovingBox) -> tuple[float, float]:
    """Approximate x/z extent (tangent of the viewing angle) of the box seen from the origin."""
    x, _, z = box.center_m
    radius = _footprint_radius(box)
    return (x - radius) / z, (x + radius) / z
