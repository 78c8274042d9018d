"""Ray casting of an :class:`IndoorScenePlan` with Open3D (``RaycastingScene``, CPU).

One primary ray per pixel centre (MATLAB 1-based convention of SUN RGB-D's K), then
per-pixel procedural albedo, Lambertian + Blinn-Phong shading from the plan's point lights with
ray-cast shadows and a hemispherical ambient term, and one occlusion ray per sensor viewpoint
(projector / IR camera) so the sensor model can cut the shadow bands of active depth sensors.
Outputs are in the optical frame of the camera; depth is the optical z (what SUN RGB-D stores).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import open3d as o3d

from cog_ros.core.camera import PinholeCamera
from cog_ros.core.synthetic.indoor.furniture import Part
from cog_ros.core.synthetic.indoor.materials import EMISSIVE_KINDS, Material
from cog_ros.core.synthetic.indoor.scene import IndoorScenePlan
from cog_ros.core.synthetic.indoor.textures import albedo

_CYL_SEGMENTS = 24
_BOX_CORNERS = (
    np.array(
        [[(i & 1) * 2 - 1, (i >> 1 & 1) * 2 - 1, (i >> 2 & 1) * 2 - 1] for i in range(8)],
        dtype=np.float64,
    )
    / 2
)
_BOX_QUADS = ((0, 2, 6, 4), (1, 5, 7, 3), (0, 4, 5, 1), (2, 3, 7, 6), (0, 1, 3, 2), (4, 6, 7, 5))
_BOX_TRIS = np.array([t for a, b, c, d in _BOX_QUADS for t in ((a, b, c), (a, c, d))])
_AMBIENT = 0.22
_SHININESS = 40.0
_OFFSET_M = 2e-3
# radiance of emissive kinds relative to a white surface lit at ~1 m
_GLOW = {'emissive': 4.0, 'glass': 2.5, 'display': 1.2}
assert set(_GLOW) == set(EMISSIVE_KINDS)


@dataclass(frozen=True, slots=True, eq=False)
class RenderedView:
    """Per-pixel render outputs, all (H, W) unless noted.

    Attributes:
        depth_m: float32 optical z of the first hit, NaN where nothing was hit.
        object_index: int32 plan object index of the hit part, -1 for room/clutter/no hit.
        radiance: (H, W, 3) float32 linear RGB (arbitrary exposure; emissive surfaces > 1).
        emissive: bool, pixels showing a light-emitting surface.
        cos_incidence: float32 |cos| of the angle between surface normal and view ray.
        ir: float32 near-infrared reflectance factor of the hit surface (0 glass .. 1).
        sensor_visible: bool, the point is also seen from every sensor viewpoint.
    """

    depth_m: np.ndarray
    object_index: np.ndarray
    radiance: np.ndarray
    emissive: np.ndarray
    cos_incidence: np.ndarray
    ir: np.ndarray
    sensor_visible: np.ndarray


@dataclass(frozen=True, slots=True)
class _PartTable:
    center: np.ndarray  # (P, 3) room frame
    yaw: np.ndarray  # (P,)
    size: np.ndarray  # (P, 3)
    taper: np.ndarray  # (P,)
    is_cylinder: np.ndarray  # (P,) bool
    material: np.ndarray  # (P,) int
    owner: np.ndarray  # (P,) int, -1 = not an annotated object


def _world_parts(plan: IndoorScenePlan) -> tuple[list[Part], list[int]]:
    parts: list[Part] = []
    owners: list[int] = []
    for i, obj in enumerate(plan.objects):
        for p in obj.model.parts:
            x, y = obj.to_room(p.center[0], p.center[1])
            parts.append(
                Part(
                    p.shape,
                    (x, y, obj.z + p.center[2]),
                    p.size,
                    p.material,
                    obj.yaw + p.yaw,
                    p.taper,
                )
            )
            owners.append(i)
    for p in (*plan.shell, *plan.clutter):
        parts.append(p)
        owners.append(-1)
    return parts, owners


def _rotate_z(points: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    x, y = points[..., 0], points[..., 1]
    return np.stack([c * x - s * y, s * x + c * y, points[..., 2]], axis=-1)


def _cylinder_template() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    n = _CYL_SEGMENTS
    a = np.arange(n) * 2 * math.pi / n
    ring = np.column_stack([np.cos(a) / 2, np.sin(a) / 2])
    k = np.arange(n)
    k1 = (k + 1) % n
    bottom_c, top_c = 2 * n, 2 * n + 1
    tris = np.concatenate(
        [
            np.column_stack([k, k1, n + k1]),
            np.column_stack([k, n + k1, n + k]),
            np.column_stack([np.full(n, bottom_c), k1, k]),
            np.column_stack([np.full(n, top_c), n + k, n + k1]),
        ]
    )
    return ring, tris, np.array([bottom_c, top_c])


_RING, _CYL_TRIS, _ = _cylinder_template()


def _build_mesh(
    parts: list[Part], owners: list[int]
) -> tuple[np.ndarray, np.ndarray, np.ndarray, _PartTable, list[Material]]:
    materials: dict[Material, int] = {}
    mat_index = np.array([materials.setdefault(p.material, len(materials)) for p in parts])
    table = _PartTable(
        center=np.array([p.center for p in parts], dtype=np.float64),
        yaw=np.array([p.yaw for p in parts], dtype=np.float64),
        size=np.array([p.size for p in parts], dtype=np.float64),
        taper=np.array([p.taper for p in parts], dtype=np.float64),
        is_cylinder=np.array([p.shape == 'cylinder' for p in parts]),
        material=mat_index,
        owner=np.array(owners, dtype=np.int64),
    )
    verts, tris, tri_part = [], [], []
    offset = 0
    boxes = np.flatnonzero(~table.is_cylinder)
    if len(boxes):
        local = _BOX_CORNERS[None] * table.size[boxes, None, :]
        v = _rotate_z(local, table.yaw[boxes, None]) + table.center[boxes, None, :]
        verts.append(v.reshape(-1, 3))
        t = _BOX_TRIS[None] + (offset + 8 * np.arange(len(boxes)))[:, None, None]
        tris.append(t.reshape(-1, 3))
        tri_part.append(np.repeat(boxes, len(_BOX_TRIS)))
        offset += 8 * len(boxes)
    cyls = np.flatnonzero(table.is_cylinder)
    if len(cyls):
        n = _CYL_SEGMENTS
        size, taper = table.size[cyls], table.taper[cyls]
        bottom = np.concatenate(
            [
                _RING[None] * size[:, None, :2],
                np.broadcast_to(-size[:, None, 2:3] / 2, (len(cyls), n, 1)),
            ],
            2,
        )
        top = np.concatenate(
            [
                _RING[None] * size[:, None, :2] * taper[:, None, None],
                np.broadcast_to(size[:, None, 2:3] / 2, (len(cyls), n, 1)),
            ],
            2,
        )
        centres = np.zeros((len(cyls), 2, 3))
        centres[:, 0, 2], centres[:, 1, 2] = -size[:, 2] / 2, size[:, 2] / 2
        local = np.concatenate([bottom, top, centres], axis=1)
        v = _rotate_z(local, table.yaw[cyls, None]) + table.center[cyls, None, :]
        verts.append(v.reshape(-1, 3))
        per = 2 * n + 2
        t = _CYL_TRIS[None] + (offset + per * np.arange(len(cyls)))[:, None, None]
        tris.append(t.reshape(-1, 3))
        tri_part.append(np.repeat(cyls, len(_CYL_TRIS)))
    return (
        np.concatenate(verts).astype(np.float32),
        np.concatenate(tris).astype(np.uint32),
        np.concatenate(tri_part),
        table,
        list(materials),
    )


def _pixel_rays(plan: IndoorScenePlan, camera: PinholeCamera) -> np.ndarray:
    """(H*W, 3) room-frame ray directions with unit optical z (t_hit = depth)."""
    v, u = np.mgrid[0 : camera.height_px, 0 : camera.width_px]
    d = np.stack(
        [(u + 1 - camera.cx) / camera.fx, (v + 1 - camera.cy) / camera.fy, np.ones(u.shape)],
        axis=-1,
    ).reshape(-1, 3)
    return d @ plan.pose.optical_to_room_rotation().T


def _occluded(scene, origins: np.ndarray, targets: np.ndarray, threads: int) -> np.ndarray:
    rays = np.concatenate([origins, targets - origins], axis=1).astype(np.float32)
    hit = scene.test_occlusions(o3d.core.Tensor(rays), tnear=0.0, tfar=0.999, nthreads=threads)
    return hit.numpy().astype(bool)


def _surface_frame(points, normals, part, table):
    """Hit points in part frames, smooth cylinder normals, face uv coordinates."""
    yaw, size = table.yaw[part], table.size[part]
    local = _rotate_z(points - table.center[part], -yaw)
    n_local = _rotate_z(normals, -yaw)
    cyl = table.is_cylinder[part]
    side = cyl & (np.abs(n_local[:, 2]) < 0.9)
    if np.any(side):
        rx, ry = size[side, 0] / 2, size[side, 1] / 2
        nl = np.column_stack(
            [local[side, 0] / rx**2, local[side, 1] / ry**2, np.zeros(int(side.sum()))]
        )
        nl /= np.linalg.norm(nl, axis=1, keepdims=True) + 1e-12
        n_local[side] = nl
        normals = normals.copy()
        normals[side] = _rotate_z(nl, yaw[side])
    axis = np.argmax(np.abs(n_local), axis=1)
    pick = np.array([[1, 2], [0, 2], [0, 1]])[axis]
    rows = np.arange(len(points))
    uv = np.column_stack([local[rows, pick[:, 0]], local[rows, pick[:, 1]]])
    extent = np.column_stack([size[rows, pick[:, 0]], size[rows, pick[:, 1]]])
    if np.any(side):
        ang = np.arctan2(local[side, 1] / size[side, 1], local[side, 0] / size[side, 0])
        uv[side, 0] = ang * (size[side, 0] + size[side, 1]) / 4
        uv[side, 1] = local[side, 2]
        extent[side] = np.column_stack(
            [math.pi * (size[side, 0] + size[side, 1]) / 2, size[side, 2]]
        )
    uv01 = np.clip(uv / np.maximum(extent, 1e-9) + 0.5, 0.0, 1.0)
    return local, normals, uv, uv01


def render_view(
    plan: IndoorScenePlan, camera: PinholeCamera, *, shadows: bool = True, threads: int = 0
) -> RenderedView:
    """Ray cast the plan from ``plan.pose`` with the given intrinsics (see module docstring).

    ``threads`` = ray-casting threads (0 = all cores; 1 when running one process per core).
    """
    parts, owners = _world_parts(plan)
    verts, tris, tri_part, table, materials = _build_mesh(parts, owners)
    scene = o3d.t.geometry.RaycastingScene(nthreads=threads)
    scene.add_triangles(o3d.core.Tensor(verts), o3d.core.Tensor(tris))
    h, w = camera.height_px, camera.width_px
    dirs = _pixel_rays(plan, camera)
    origin = np.asarray(plan.pose.position, dtype=np.float64)
    rays = np.concatenate([np.broadcast_to(origin, dirs.shape), dirs], 1).astype(np.float32)
    hit = scene.cast_rays(o3d.core.Tensor(rays), nthreads=threads)
    t = hit['t_hit'].numpy().astype(np.float64)
    ok = np.isfinite(t)
    idx = np.flatnonzero(ok)
    part = tri_part[hit['primitive_ids'].numpy()[idx].astype(np.int64)]
    d = dirs[idx]
    points = origin + d * t[idx, None]
    normals = hit['primitive_normals'].numpy()[idx].astype(np.float64)
    local, normals, uv, uv01 = _surface_frame(points, normals, part, table)
    normals *= -np.sign(np.sum(normals * d, axis=1, keepdims=True) + 1e-12)
    view_dir = -d / np.linalg.norm(d, axis=1, keepdims=True)
    cos_inc = np.abs(np.sum(normals * view_dir, axis=1))

    mat_of = table.material[part]
    alb = np.zeros((len(idx), 3))
    order = np.argsort(mat_of, kind='stable')
    bounds = np.searchsorted(mat_of[order], np.arange(len(materials) + 1))
    for m, material in enumerate(materials):
        sel = order[bounds[m] : bounds[m + 1]]
        if len(sel):
            alb[sel] = albedo(material, local[sel], uv[sel], uv01[sel], table.size[part[sel]])
    spec_strength = np.array([m.specular for m in materials])[mat_of]
    ir_factor = np.array([m.ir for m in materials])[mat_of]
    glow = np.array([_GLOW.get(m.kind, 0.0) for m in materials])[mat_of]
    emissive = glow > 0

    shade = _AMBIENT * (0.75 + 0.25 * normals[:, 2])[:, None] * np.ones(3)
    spec = np.zeros((len(idx), 3))
    lit_origin = points + normals * _OFFSET_M
    for light in plan.lights:
        to_light = np.asarray(light.position) - points
        dist2 = np.sum(to_light**2, axis=1)
        ldir = to_light / np.sqrt(dist2)[:, None]
        ndl = np.clip(np.sum(normals * ldir, axis=1), 0.0, None)
        vis = ndl > 0
        if shadows and np.any(vis):
            sel = np.flatnonzero(vis)
            vis[sel] = ~_occluded(
                scene,
                lit_origin[sel],
                np.broadcast_to(np.asarray(light.position), (len(sel), 3)),
                threads,
            )
        gain = vis * ndl / (dist2 + 0.3)
        shade += gain[:, None] * np.asarray(light.power)
        half = ldir + view_dir
        half /= np.linalg.norm(half, axis=1, keepdims=True) + 1e-12
        ndh = np.clip(np.sum(normals * half, axis=1), 0.0, None)
        spec += (vis * ndh**_SHININESS / (dist2 + 0.3))[:, None] * np.asarray(light.power)
    colour = alb * shade + spec_strength[:, None] * spec * 0.5
    colour[emissive] = alb[emissive] * glow[emissive, None]

    seen = np.ones(len(idx), dtype=bool)
    rot = plan.pose.optical_to_room_rotation()
    for offset in plan.sensor.viewpoints_m:
        viewpoint = origin + rot @ np.asarray(offset)
        seen &= ~_occluded(scene, lit_origin, np.broadcast_to(viewpoint, (len(idx), 3)), threads)

    def full(values, fill, dtype):
        out = np.full((h * w, *values.shape[1:]), fill, dtype=dtype)
        out[idx] = values
        return out.reshape(h, w, *values.shape[1:])

    return RenderedView(
        depth_m=full(t[idx], np.nan, np.float32),
        object_index=full(table.owner[part], -1, np.int32),
        radiance=full(colour, 0.0, np.float32),
        emissive=full(emissive, False, bool),
        cos_incidence=full(cos_inc, 0.0, np.float32),
        ir=full(ir_factor * np.clip(alb.mean(axis=1) * 8.0, 0.05, 1.0), 0.0, np.float32),
        sensor_visible=full(seen, False, bool),
    )
