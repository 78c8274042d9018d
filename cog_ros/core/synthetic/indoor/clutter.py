"""Unannotated scene dressing (room frame): ceiling lights, windows, pictures, books, desk items,
rugs. Nothing here intersects an annotated object other than the one it stands on, so depth
points inside an annotated box belong to that object (or to the floor under it)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cog_ros.core.synthetic.indoor import materials as mat
from cog_ros.core.synthetic.indoor.furniture import Part, rotated_box
from cog_ros.core.synthetic.indoor.placement import (
    PlacedObject,
    footprint_corners,
    footprint_within,
    footprints_overlap,
)
from cog_ros.core.synthetic.indoor.rooms import Room, point_in_polygon


@dataclass(frozen=True, slots=True)
class Light:
    """A point light in the room frame; ``power`` = linear RGB intensity at 1 m."""

    position: tuple[float, float, float]
    power: tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class _Solid:
    """A clutter item's box for overlap tests: footprint + height range."""

    footprint: tuple[float, float, float, float, float]
    z0: float
    z1: float


def _solid_of(o: PlacedObject) -> _Solid:
    return _Solid(o.footprint(), o.z, o.z + o.model.size_m[2])


def _hits(a: _Solid, others: list[_Solid], margin: float = 0.003) -> bool:
    """Overlap in height and a footprint closer than ``margin``."""
    return any(
        a.z0 < b.z1 and b.z0 < a.z1 and footprints_overlap(a.footprint, b.footprint, margin)
        for b in others
    )


def ceiling_lights(room: Room, rng: np.random.Generator) -> tuple[list[Part], list[Light]]:
    """1-6 ceiling panels on a grid over the room, each a light source just below it."""
    lo, hi = room.polygon.min(axis=0), room.polygon.max(axis=0)
    area = float(np.prod(hi - lo))
    n = int(np.clip(round(area / rng.uniform(6, 14)), 1, 6))
    cols = max(1, round(math.sqrt(n * (hi[0] - lo[0]) / (hi[1] - lo[1]))))
    rows = max(1, math.ceil(n / cols))
    parts, lights = [], []
    size = rng.uniform(0.3, 0.6)
    warm = rng.uniform(0.85, 1.0)
    per_light = rng.uniform(2.0, 4.0) * area / (rows * cols) / 10
    for r in range(rows):
        for c in range(cols):
            x = lo[0] + (c + 0.5) * (hi[0] - lo[0]) / cols
            y = lo[1] + (r + 0.5) * (hi[1] - lo[1]) / rows
            if not point_in_polygon(x, y, room.polygon):
                continue
            h = room.height_m
            parts.append(rotated_box(x, y, h - 0.02, h, size, size, 0.0, mat.emissive()))
            lights.append(
                Light((x, y, h - 0.1), (per_light, per_light * warm, per_light * warm**2))
            )
    return parts, lights


def wall_items(
    room: Room, objects: list[PlacedObject], rng: np.random.Generator
) -> tuple[list[Part], list[Light]]:
    """0-1 window (glass: no depth return; a daylight source) and 0-4 framed pictures."""
    solids = [_solid_of(o) for o in objects]
    parts: list[Part] = []
    lights: list[Light] = []
    edges = room.edges()
    wanted = [('window', 1 if rng.random() < 0.5 else 0), ('picture', int(rng.integers(0, 5)))]
    for kind, count in wanted:
        for _ in range(count):
            for _try in range(20):
                p, q = edges[int(rng.integers(len(edges)))]
                length = float(np.hypot(*(q - p)))
                if kind == 'window':
                    w, z0, depth = rng.uniform(0.8, 1.6), rng.uniform(0.8, 1.0), 0.06
                    z1 = min(room.height_m - 0.25, z0 + rng.uniform(1.0, 1.5))
                else:
                    w, depth = rng.uniform(0.3, 1.0), 0.025
                    z0 = rng.uniform(1.1, 1.6)
                    z1 = min(room.height_m - 0.2, z0 + w * rng.uniform(0.6, 1.2))
                if length < w + 0.4 or z1 <= z0 + 0.2:
                    continue
                t = rng.uniform(w / 2 + 0.2, length - w / 2 - 0.2)
                direction = (q - p) / length
                inward = np.array([-direction[1], direction[0]])
                yaw = math.atan2(inward[1], inward[0])
                c = p + direction * t + inward * depth / 2
                solid = _Solid((float(c[0]), float(c[1]), depth / 2, w / 2, yaw), z0, z1)
                if _hits(solid, solids, 0.03):
                    continue
                solids.append(solid)
                parts += _framed(c, inward, direction, w, z0, z1, depth, kind, rng)
                if kind == 'window':
                    glow = rng.uniform(1.5, 4.0)
                    for f in (-0.25, 0.25):
                        lp = c + direction * f * w + inward * 0.3
                        lights.append(
                            Light(
                                (float(lp[0]), float(lp[1]), (z0 + z1) / 2),
                                (glow * 0.9, glow * 0.95, glow),
                            )
                        )
                break
    return parts, lights


def _framed(
    c: np.ndarray,
    inward: np.ndarray,
    direction: np.ndarray,
    w: float,
    z0: float,
    z1: float,
    depth: float,
    kind: str,
    rng: np.random.Generator,
) -> list[Part]:
    yaw = math.atan2(inward[1], inward[0])
    frame = mat.paint(rng, trim=True) if kind == 'window' or rng.random() < 0.5 else mat.wood(rng)
    fw = rng.uniform(0.03, 0.06)
    back = c - inward * depth / 2
    parts = []
    for sign in (-1, 1):  # side bars
        s = c + direction * sign * (w / 2 - fw / 2)
        parts.append(rotated_box(s[0], s[1], z0, z1, depth, fw, yaw, frame))
    parts.append(rotated_box(c[0], c[1], z0, z0 + fw, depth, w - 2 * fw, yaw, frame))
    parts.append(rotated_box(c[0], c[1], z1 - fw, z1, depth, w - 2 * fw, yaw, frame))
    face = mat.glass(rng) if kind == 'window' else mat.poster(rng)
    pane = back + inward * (0.004 if kind == 'window' else depth * 0.6)
    parts.append(rotated_box(pane[0], pane[1], z0 + fw, z1 - fw, 0.008, w - 2 * fw, yaw, face))
    if kind == 'window' and rng.random() < 0.6:  # mullion
        parts.append(rotated_box(pane[0], pane[1], z0 + fw, z1 - fw, 0.02, 0.03, yaw, frame))
    return parts


def surface_items(objects: list[PlacedObject], rng: np.random.Generator) -> list[Part]:
    """Books on shelves, mugs, bottles, papers and keyboards on tops; nothing touches an
    annotated object except the one it stands on."""
    solids = [_solid_of(o) for o in objects]
    parts: list[Part] = []
    for i, o in enumerate(objects):
        if o.supporter is not None:
            continue
        others = [s for j, s in enumerate(solids) if j != i]
        for surface in o.model.surfaces:
            if o.category == 'bookshelf' and surface.name.startswith('shelf'):
                parts += _books(o, surface, others, rng)
            elif surface.name == 'top' and o.category in (
                'desk',
                'table',
                'counter',
                'dresser',
                'night_stand',
            ):
                for _ in range(int(rng.integers(0, 4))):
                    parts += _tabletop_item(o, surface, others, rng)
    return parts


def _books(o, surface, others, rng) -> list[Part]:
    x0, x1, y0, y1 = surface.rect
    z = o.z + surface.z_m
    parts, y = [], y0 + rng.uniform(0.0, 0.3) * (y1 - y0)
    while y < y1 - 0.03:
        if rng.random() < 0.1:
            y += rng.uniform(0.05, 0.3)
            continue
        t = rng.uniform(0.015, 0.06)
        h = min(rng.uniform(0.15, 0.3), surface.clearance_m - 0.01)
        dep = min(rng.uniform(0.12, 0.24), x1 - x0)
        if y + t > y1 or h < 0.05:
            break
        u = x0 + dep / 2
        cx, cy = o.to_room(u, y + t / 2)
        solid = _Solid((cx, cy, dep / 2, t / 2, o.yaw), z, z + h)
        if not _hits(solid, others):
            cover = mat.plastic if rng.random() < 0.3 else mat.fabric
            parts.append(rotated_box(cx, cy, z, z + h, dep, t, o.yaw, cover(rng)))
        y += t + rng.uniform(0.0, 0.004)
    return parts


def _tabletop_item(o, surface, others, rng) -> list[Part]:
    x0, x1, y0, y1 = surface.rect
    kind = ('mug', 'bottle', 'paper', 'keyboard', 'book')[int(rng.integers(5))]
    dims = {
        'mug': (0.08, 0.08, 0.1),
        'bottle': (0.07, 0.07, 0.25),
        'paper': (0.3, 0.21, 0.004),
        'keyboard': (0.15, 0.44, 0.025),
        'book': (0.24, 0.17, 0.03),
    }[kind]
    d, w, h = dims
    if x1 - x0 < d + 0.02 or y1 - y0 < w + 0.02:
        return []
    u, v = rng.uniform(x0 + d / 2, x1 - d / 2), rng.uniform(y0 + w / 2, y1 - w / 2)
    phi = 0.0 if kind == 'keyboard' else rng.uniform(-math.pi, math.pi)
    if not footprint_within(footprint_corners((u, v, d / 2, w / 2, phi)), x0, x1, y0, y1):
        return []
    cx, cy = o.to_room(u, v)
    z = o.z + surface.z_m
    solid = _Solid((cx, cy, d / 2, w / 2, o.yaw + phi), z, z + h)
    if _hits(solid, others):
        return []
    others.append(solid)
    material = {
        'mug': mat.ceramic,
        'bottle': mat.plastic,
        'paper': mat.cardboard,
        'keyboard': mat.plastic,
        'book': mat.fabric,
    }[kind](rng)
    shape = 'cylinder' if kind in ('mug', 'bottle') else 'box'
    return [rotated_box(cx, cy, z, z + h, d, w, o.yaw + phi, material, shape)]


def rug(room: Room, objects: list[PlacedObject], rng: np.random.Generator) -> list[Part]:
    """Sometimes a thin rug on the floor (under furniture is fine: it is 8 mm thick)."""
    if rng.random() > 0.35:
        return []
    lo, hi = room.polygon.min(axis=0), room.polygon.max(axis=0)
    c = (lo + hi) / 2 + rng.normal(0, 0.3, 2)
    size = np.minimum(hi - lo - 0.6, rng.uniform([1.2, 1.6], [2.2, 3.0]))
    if np.any(size < 0.8) or not point_in_polygon(float(c[0]), float(c[1]), room.polygon):
        return []
    material = mat.fabric(rng) if rng.random() < 0.6 else mat.carpet(rng)
    return [
        rotated_box(
            float(c[0]), float(c[1]), 0.0, 0.008, float(size[0]), float(size[1]), 0.0, material
        )
    ]
