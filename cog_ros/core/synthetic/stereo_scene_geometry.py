"""Analytic surfaces, ray casting and band-limited solid textures for synthetic stereo scenes.

Frame: the optical frame of the left camera at t0 ("world"): x right, y down, z forward, metres.
Surfaces are a ground plane ``y = camera height``, fronto-parallel rectangles (the first one is an
unbounded far wall, so every forward ray hits something) and moving boxes. Textures are functions
of a surface's *material* coordinates (its own frame at t0), so they move with the surface, and are
band-limited by the pixel footprint of the left camera at t0, so that no view aliases them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

_CHUNK_ROWS = 1 << 15


def yaw_rotation(yaw_rad: float) -> np.ndarray:
    """(3, 3) rotation about the optical y axis (down); positive yaw turns +z towards +x."""
    c, s = np.cos(yaw_rad), np.sin(yaw_rad)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


@dataclass(frozen=True, slots=True, eq=False)
class MovingBox:
    """A box resting on the ground that moves rigidly between t0 and t1.

    Attributes:
        object_id: id in ``obj_map`` (1, 2, ...).
        center_m: (3,) box centre at t0, world frame.
        size_m: (3,) full extents along the box's own x (width), y (height), z (length, heading).
        yaw_rad: heading at t0 about the world y axis (0 = facing +z).
        velocity_mps: (3,) velocity of the centre, world frame.
        yaw_rate_rad_s: rotation rate about the box's vertical axis through its centre.
    """

    object_id: int
    center_m: np.ndarray
    size_m: np.ndarray
    yaw_rad: float
    velocity_mps: np.ndarray
    yaw_rate_rad_s: float

    def pose_at(self, time_s: float) -> tuple[np.ndarray, np.ndarray]:
        """(rotation (3, 3), centre (3,)) of the box at ``time_s`` after t0; local -> world."""
        rotation = yaw_rotation(self.yaw_rad + self.yaw_rate_rad_s * time_s)
        return rotation, self.center_m + self.velocity_mps * time_s

    def move_points(self, points_t0: np.ndarray, time_s: float) -> np.ndarray:
        """Where (N, 3) world points attached to the box at t0 are at ``time_s``.

        Written as ``p + displacement`` so that a box at rest leaves points bit-identical.
        """
        turn = yaw_rotation(self.yaw_rate_rad_s * time_s) - np.eye(3)
        offset = (points_t0 - self.center_m) @ turn.T
        return points_t0 + (offset + self.velocity_mps * time_s)


@dataclass(frozen=True, slots=True, eq=False)
class FrontoPlane:
    """A static rectangle ``z = depth_m`` with ``x`` and ``y`` bounds (infinite for a wall)."""

    depth_m: float
    x_range_m: tuple[float, float]
    y_range_m: tuple[float, float]


@dataclass(frozen=True, slots=True, eq=False)
class SceneSurfaces:
    """Everything the renderer intersects, plus the appearance of each surface.

    Surface ids: 0 ground, ``1 .. len(planes)`` fronto planes, then one id per box.

    Attributes:
        ground_y_m: the ground plane ``y = ground_y_m`` (the camera height).
        planes: static fronto-parallel rectangles.
        boxes: moving boxes.
        base_rgb: (S, 3) base colour of each surface id, 0..255.
        contrast: (S,) texture contrast of each surface id.
        material_offset_m: (S, 3) offset added to material coordinates (decorrelates surfaces).
        face_gain: (len(boxes), 6) brightness of each box face (axis * 2 + positive side).
        wave_vectors: (K, 3) texture wave vectors in rad/m.
        wave_phases: (K,) texture phases in rad.
        wave_rgb: (K, 3) per-component colour weights.
        shadow_gain: brightness of the ground where a box blocks the sun (1: no shadows).
        sun_direction: (3,) unit vector towards the sun, world frame (y down), or None.
    """

    ground_y_m: float
    planes: tuple[FrontoPlane, ...]
    boxes: tuple[MovingBox, ...]
    base_rgb: np.ndarray
    contrast: np.ndarray
    material_offset_m: np.ndarray
    face_gain: np.ndarray
    wave_vectors: np.ndarray
    wave_phases: np.ndarray
    wave_rgb: np.ndarray
    shadow_gain: float = 1.0
    sun_direction: np.ndarray | None = None

    @property
    def first_box_surface(self) -> int:
        return 1 + len(self.planes)


@dataclass(frozen=True, slots=True, eq=False)
class RayHits:
    """Nearest hits of N rays (``surface`` is -1 where nothing was hit; then ``depth`` is inf).

    Attributes:
        depth: (N,) ray parameter: the depth in the casting camera for rays ``R @ [x, y, 1]``.
        surface: (N,) surface id.
        point_t0: (N, 3) the hit material point where it was at t0, world frame.
        normal_t0: (N, 3) its surface normal at t0, world frame.
        material: (N, 3) material coordinates used by the texture.
        gain: (N,) face brightness.
    """

    depth: np.ndarray
    surface: np.ndarray
    point_t0: np.ndarray
    normal_t0: np.ndarray
    material: np.ndarray
    gain: np.ndarray


def _safe_inverse(values: np.ndarray) -> np.ndarray:
    tiny = np.where(values < 0, -1e-12, 1e-12)
    return 1.0 / np.where(np.abs(values) < 1e-12, tiny, values)


def _slabs(
    origins: np.ndarray,
    dirs: np.ndarray,
    rotation: np.ndarray,
    center: np.ndarray,
    half: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Slab test in box coordinates for rays ``origins + t * dirs`` (either (3,) or (N, 3)):
    (per-axis entry distances (N, 3), exit distance (N,), directions in box coordinates)."""
    d_local = dirs @ rotation
    inv = _safe_inverse(d_local)
    o_local = (origins - center) @ rotation
    t_a = (-half - o_local) * inv
    t_b = (half - o_local) * inv
    return np.minimum(t_a, t_b), np.maximum(t_a, t_b).min(axis=1), d_local


def _box_entry(
    origin: np.ndarray,
    dirs: np.ndarray,
    rotation: np.ndarray,
    center: np.ndarray,
    half: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Slab test in box coordinates: (entry distance (N,) or inf, face index (N,))."""
    t_near, t_exit, d_local = _slabs(origin, dirs, rotation, center, half)
    t_enter = t_near.max(axis=1)
    axis = t_near.argmax(axis=1)
    # The entered face's outward normal points against the ray along that axis.
    positive_side = np.take_along_axis(d_local, axis[:, None], axis=1)[:, 0] < 0
    hit = (t_enter <= t_exit) & (t_enter > 0)
    return np.where(hit, t_enter, np.inf), axis * 2 + positive_side


def cast_rays(
    scene: SceneSurfaces,
    origin: np.ndarray,
    dirs: np.ndarray,
    time_s: float,
) -> RayHits:
    """Intersect rays ``origin + t * dirs`` (origin (3,), dirs (N, 3)) with the scene at a time."""
    n = dirs.shape[0]
    best = np.full(n, np.inf)
    surface = np.full(n, -1, dtype=np.int32)
    face = np.zeros(n, dtype=np.int64)
    with np.errstate(divide='ignore', invalid='ignore'):
        t = (scene.ground_y_m - origin[1]) / dirs[:, 1]
    t = np.where((dirs[:, 1] > 0) & (t > 0), t, np.inf)
    closer = t < best
    best[closer], surface[closer] = t[closer], 0
    for index, plane in enumerate(scene.planes, start=1):
        with np.errstate(divide='ignore', invalid='ignore'):
            t = (plane.depth_m - origin[2]) / dirs[:, 2]
            x = origin[0] + t * dirs[:, 0]
            y = origin[1] + t * dirs[:, 1]
        inside = (
            (dirs[:, 2] > 0)
            & (t > 0)
            & (x >= plane.x_range_m[0])
            & (x <= plane.x_range_m[1])
            & (y >= plane.y_range_m[0])
            & (y <= plane.y_range_m[1])
        )
        closer = inside & (t < best)
        best[closer], surface[closer] = t[closer], index
    dir_sq = np.einsum('ij,ij->i', dirs, dirs)
    for k, box in enumerate(scene.boxes):
        rotation, center = box.pose_at(time_s)
        # Cull with the bounding sphere: the slab test is only run on rays that pass near.
        to_center = center - origin
        along = dirs @ to_center
        radius_sq = float(np.sum((box.size_m / 2) ** 2))
        near = np.flatnonzero(to_center @ to_center - along * along / dir_sq <= radius_sq * 1.01)
        t, box_face = _box_entry(origin, dirs[near], rotation, center, box.size_m / 2)
        closer = t < best[near]
        rows = near[closer]
        best[rows], face[rows] = t[closer], box_face[closer]
        surface[rows] = scene.first_box_surface + k
    return _describe_hits(scene, origin, dirs, time_s, best, surface, face)


def _describe_hits(
    scene: SceneSurfaces,
    origin: np.ndarray,
    dirs: np.ndarray,
    time_s: float,
    depth: np.ndarray,
    surface: np.ndarray,
    face: np.ndarray,
) -> RayHits:
    hit = surface >= 0
    points = origin + np.where(hit, depth, 0.0)[:, None] * dirs
    point_t0 = points.copy()
    material = points.copy()
    normal = np.zeros_like(points)
    normal[:, 2] = -1.0  # fronto planes face the camera
    normal[surface == 0] = (0.0, -1.0, 0.0)
    gain = np.ones(points.shape[0])
    for k, box in enumerate(scene.boxes):
        on_box = surface == scene.first_box_surface + k
        if not np.any(on_box):
            continue
        r0, c0 = box.pose_at(0.0)
        r1, c1 = box.pose_at(time_s)
        local = (points[on_box] - c1) @ r1
        material[on_box] = local
        point_t0[on_box] = local @ r0.T + c0
        box_face = face[on_box]
        local_normal = np.zeros_like(local)
        local_normal[np.arange(local.shape[0]), box_face // 2] = np.where(box_face % 2, 1.0, -1.0)
        normal[on_box] = local_normal @ r0.T
        gain[on_box] = scene.face_gain[k, box_face]
    if scene.shadow_gain < 1.0 and scene.sun_direction is not None:
        ground = np.flatnonzero(surface == 0)
        shadowed = np.zeros(ground.size, dtype=bool)
        for box in scene.boxes:  # the shadows move with the boxes; the ground stays put
            rotation, center = box.pose_at(time_s)
            shadowed |= _blocks(
                points[ground], scene.sun_direction, rotation, center, box.size_m / 2
            )
        gain[ground[shadowed]] *= scene.shadow_gain
    return RayHits(depth, surface, point_t0, normal, material, gain)


def _blocks(
    points: np.ndarray,
    direction: np.ndarray,
    rotation: np.ndarray,
    center: np.ndarray,
    half: np.ndarray,
) -> np.ndarray:
    """(N,) bool: whether the box lies on the ray from each of the (N, 3) points towards
    ``direction`` (one origin per point)."""
    t_near, t_exit, _ = _slabs(points, direction, rotation, center, half)
    return (t_near.max(axis=1) <= t_exit) & (t_exit > 0)


def shade(
    scene: SceneSurfaces,
    hits: RayHits,
    *,
    focal_px: float,
    max_cycles_per_px: float,
) -> np.ndarray:
    """(N, 3) float RGB (0..255) of the hits; black where nothing was hit.

    Each texture component is faded out where its frequency, measured in the left image at t0
    (from the material point's depth and surface normal there), exceeds ``max_cycles_per_px``;
    the fade starts at half that. This depends on the material point only, so all views agree.
    """
    out = np.zeros((hits.depth.shape[0], 3), dtype=np.float32)
    waves_t = scene.wave_vectors.T.astype(np.float32)
    # Per-surface phases (material offset folded in, reduced mod 2 pi) keep float32 accurate.
    phase_table = np.mod(
        scene.material_offset_m @ scene.wave_vectors.T + scene.wave_phases, 2 * np.pi
    ).astype(np.float32)
    wave_rgb = scene.wave_rgb.astype(np.float32)
    fade_start = np.float32(2 * np.pi * max_cycles_per_px / 2)
    floor = np.float32(0.15 * scene.wave_vectors.shape[0])
    for start in range(0, out.shape[0], _CHUNK_ROWS):
        rows = slice(start, start + _CHUNK_ROWS)
        sid = hits.surface[rows]
        valid = sid >= 0
        sid_safe = np.where(valid, sid, 0)
        ju, jv = _pixel_jacobian(hits.point_t0[rows], hits.normal_t0[rows], focal_px)
        # rate in rad/px; fade from 1 at half the limit to 0 at the limit (smoothstep).
        rate = np.abs(ju.astype(np.float32) @ waves_t)
        np.maximum(rate, np.abs(jv.astype(np.float32) @ waves_t), out=rate)
        fade = np.subtract(np.float32(2.0), rate / fade_start, out=rate)
        np.clip(fade, 0.0, 1.0, out=fade)
        fade *= fade * (np.float32(3.0) - np.float32(2.0) * fade)
        phase = hits.material[rows].astype(np.float32) @ waves_t
        phase += phase_table[sid_safe]
        waves = np.sin(phase, out=phase)
        waves *= fade
        # Renormalise so that far surfaces, left with the coarse waves only, keep their contrast.
        energy = np.maximum(np.einsum('ij,ij->i', fade, fade), floor)
        texture = (waves @ wave_rgb) / np.sqrt(energy / 2)[:, None]
        gain = (hits.gain[rows] * valid).astype(np.float32)
        rgb = scene.base_rgb[sid_safe].astype(np.float32) * gain[:, None]
        rgb *= 1.0 + scene.contrast[sid_safe].astype(np.float32)[:, None] * texture
        out[rows] = np.clip(rgb, 0.0, 255.0)
    return out


def _pixel_jacobian(
    points: np.ndarray,
    normals: np.ndarray,
    focal_px: float,
) -> tuple[np.ndarray, np.ndarray]:
    """d(surface point)/du and /dv (metres per pixel) in the left camera at t0, (N, 3) each.

    For the ray ``r = p / p_z`` meeting the plane with normal ``n``:
    ``dp/du = (p_z / f) * (e_x - r * n_x / (n . r))`` and likewise for v.
    """
    z = np.maximum(points[:, 2], 0.1)
    ray = points / z[:, None]
    n_dot_r = np.sum(normals * ray, axis=1)
    n_dot_r = np.where(np.abs(n_dot_r) < 1e-6, 1e-6, n_dot_r)
    scale = (z / focal_px)[:, None]
    ju = scale * (np.array([1.0, 0.0, 0.0]) - ray * (normals[:, 0] / n_dot_r)[:, None])
    jv = scale * (np.array([0.0, 1.0, 0.0]) - ray * (normals[:, 1] / n_dot_r)[:, None])
    return ju, jv
