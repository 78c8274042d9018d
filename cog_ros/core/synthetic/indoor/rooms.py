"""Room types (sizes, surfaces, what furniture they hold) and Manhattan room shells.

Room frame: x, y on the floor (metres), z up with the floor at z = 0; the floor polygon is
rectilinear and counter-clockwise (a rectangle, or an L where one corner is cut off). Walls are
boxes outside the polygon, so the room's inner faces are exactly the polygon edges.

Room sizes are typical residential/office/classroom dimensions (Neufert, *Architects' Data*:
bedrooms 9-20 m², bathrooms 3-8 m², classrooms ~50-80 m²; ceilings 2.4-3.3 m).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cog_ros.core.errors import InputError
from cog_ros.core.synthetic.indoor import materials as mat
from cog_ros.core.synthetic.indoor.furniture import Part, box
from cog_ros.core.synthetic.indoor.materials import Material

WALL_THICKNESS_M = 0.1


@dataclass(frozen=True, slots=True)
class Item:
    """``count`` (lo, hi) objects of ``category`` placed by ``mode`` (see ``placement.py``);
    ``variants`` restricts the prior variants (None = all, by weight)."""

    category: str
    count: tuple[int, int]
    mode: str
    variants: tuple[str, ...] | None = None


@dataclass(frozen=True, slots=True)
class RoomType:
    """A SUN RGB-D scene label with its size ranges (x, y, height in metres) and recipe."""

    scene: str
    size_x: tuple[float, float]
    size_y: tuple[float, float]
    height: tuple[float, float]
    floors: tuple[str, ...]
    items: tuple[Item, ...]
    weight: float
    tiled_walls: float = 0.0


_COMMON_SMALL = (Item('box', (0, 3), 'on'), Item('garbage_bin', (0, 1), 'wall'))
ROOM_TYPES: dict[str, RoomType] = {
    r.scene: r
    for r in (
        RoomType(
            'bedroom',
            (3.0, 4.6),
            (3.2, 5.0),
            (2.4, 2.8),
            ('plank', 'carpet'),
            (
                Item('door', (1, 1), 'wall'),
                Item('bed', (1, 1), 'wall'),
                Item('night_stand', (1, 2), 'beside:bed'),
                Item('dresser', (0, 1), 'wall'),
                Item('desk', (0, 1), 'wall'),
                Item('chair', (0, 1), 'front:desk', ('office', 'dining')),
                Item('bookshelf', (0, 1), 'wall'),
                Item('pillow', (1, 4), 'on', ('bed',)),
                Item('lamp', (0, 2), 'on'),
                Item('tv', (0, 1), 'on'),
                Item('monitor', (0, 1), 'on'),
                *_COMMON_SMALL,
            ),
            0.30,
        ),
        RoomType(
            'office',
            (3.5, 6.0),
            (3.5, 7.0),
            (2.5, 3.0),
            ('carpet', 'tile'),
            (
                Item('door', (1, 1), 'wall'),
                Item('desk', (1, 4), 'wall'),
                Item('chair', (1, 4), 'front:desk', ('office',)),
                Item('bookshelf', (0, 2), 'wall'),
                Item('table', (0, 1), 'free', ('dining', 'side')),
                Item('chair', (0, 3), 'around:table', ('dining', 'office')),
                Item('sofa', (0, 1), 'wall', ('two_seat',)),
                Item('counter', (0, 1), 'wall'),
                Item('monitor', (1, 3), 'on'),
                Item('lamp', (0, 1), 'on', ('desk',)),
                Item('box', (0, 4), 'on'),
                Item('garbage_bin', (0, 2), 'wall', ('office',)),
            ),
            0.18,
        ),
        RoomType(
            'living_room',
            (3.5, 6.0),
            (4.0, 7.0),
            (2.4, 3.0),
            ('plank', 'carpet', 'tile'),
            (
                Item('door', (1, 1), 'wall'),
                Item('sofa', (1, 2), 'wall'),
                Item('table', (1, 1), 'facing:sofa', ('coffee',)),
                Item('table', (0, 2), 'beside:sofa', ('side',)),
                Item('chair', (0, 2), 'free', ('armchair',)),
                Item('dresser', (0, 1), 'wall', ('low',)),
                Item('bookshelf', (0, 2), 'wall'),
                Item('tv', (0, 1), 'on'),
                Item('lamp', (0, 2), 'on'),
                Item('pillow', (1, 4), 'on', ('throw',)),
                *_COMMON_SMALL,
            ),
            0.13,
        ),
        RoomType(
            'bathroom',
            (1.8, 3.0),
            (2.0, 3.5),
            (2.3, 2.7),
            ('tile',),
            (
                Item('door', (1, 1), 'wall'),
                Item('toilet', (1, 1), 'wall'),
                Item('bathtub', (0, 1), 'corner'),
                Item('sink', (0, 1), 'wall', ('pedestal',)),
                Item('counter', (0, 1), 'wall', ('vanity',)),
                Item('sink', (0, 1), 'on', ('vessel',)),
                Item('garbage_bin', (0, 1), 'wall', ('office',)),
                Item('box', (0, 1), 'on'),
            ),
            0.10,
            tiled_walls=0.6,
        ),
        RoomType(
            'classroom',
            (6.0, 9.0),
            (6.0, 10.0),
            (2.7, 3.3),
            ('tile', 'carpet'),
            (
                Item('door', (1, 2), 'wall'),
                Item('desk', (4, 16), 'grid', ('student',)),
                Item('chair', (4, 16), 'front:desk', ('dining', 'office')),
                Item('desk', (0, 1), 'wall', ('office',)),
                Item('table', (0, 1), 'wall', ('dining',)),
                Item('bookshelf', (0, 2), 'wall'),
                Item('counter', (0, 1), 'wall', ('kitchen',)),
                Item('tv', (0, 1), 'on'),
                Item('monitor', (0, 1), 'on'),
                Item('garbage_bin', (0, 2), 'wall'),
                Item('box', (0, 2), 'on'),
            ),
            0.12,
        ),
        RoomType(
            'kitchen',
            (2.8, 4.5),
            (3.0, 5.0),
            (2.4, 2.8),
            ('tile', 'plank'),
            (
                Item('door', (1, 1), 'wall'),
                Item('counter', (1, 3), 'wall', ('kitchen',)),
                Item('sink', (0, 1), 'on', ('vessel',)),
                Item('table', (0, 1), 'free', ('dining', 'side')),
                Item('chair', (0, 4), 'around:table', ('dining',)),
                Item('garbage_bin', (0, 1), 'wall', ('kitchen',)),
                Item('box', (0, 3), 'on'),
                Item('tv', (0, 1), 'on'),
            ),
            0.10,
            tiled_walls=0.4,
        ),
        RoomType(
            'dining_room',
            (3.5, 5.0),
            (3.5, 6.0),
            (2.4, 3.0),
            ('plank', 'tile', 'carpet'),
            (
                Item('door', (1, 1), 'wall'),
                Item('table', (1, 1), 'center', ('dining',)),
                Item('chair', (2, 6), 'around:table', ('dining',)),
                Item('dresser', (0, 1), 'wall'),
                Item('bookshelf', (0, 1), 'wall'),
                Item('lamp', (0, 1), 'on'),
                Item('tv', (0, 1), 'on'),
                *_COMMON_SMALL,
            ),
            0.08,
        ),
        RoomType(
            'conference_room',
            (4.5, 7.0),
            (5.0, 9.0),
            (2.6, 3.2),
            ('carpet', 'tile'),
            (
                Item('door', (1, 1), 'wall'),
                Item('table', (1, 1), 'center', ('conference',)),
                Item('chair', (4, 10), 'around:table', ('office', 'dining')),
                Item('counter', (0, 1), 'wall', ('kitchen',)),
                Item('tv', (0, 1), 'on'),
                Item('monitor', (0, 2), 'on'),
                Item('bookshelf', (0, 1), 'wall'),
                *_COMMON_SMALL,
            ),
            0.09,
        ),
    )
}


@dataclass(frozen=True, slots=True)
class Room:
    """A room shell: floor polygon (N, 2) CCW, ceiling height and surface materials."""

    room_type: RoomType
    polygon: np.ndarray
    height_m: float
    floor: Material
    wall: Material
    ceiling: Material
    trim: Material

    @property
    def scene(self) -> str:
        return self.room_type.scene

    def edges(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """Wall segments (start, end) in polygon order; the room lies to their left."""
        p = self.polygon
        return [(p[i], p[(i + 1) % len(p)]) for i in range(len(p))]


def point_in_polygon(x: float, y: float, polygon: np.ndarray) -> bool:
    """Even-odd rule; points on an edge count as outside or inside arbitrarily."""
    inside = False
    n = len(polygon)
    for i in range(n):
        x0, y0 = polygon[i]
        x1, y1 = polygon[(i + 1) % n]
        if (y0 > y) != (y1 > y) and x < x0 + (y - y0) * (x1 - x0) / (y1 - y0):
            inside = not inside
    return inside


def sample_room_type(rng: np.random.Generator, name: str | None = None) -> RoomType:
    """A room type by SUN-RGB-D-like frequency, or the named one."""
    if name is not None:
        if name not in ROOM_TYPES:
            raise InputError(f'room_type: expected one of {sorted(ROOM_TYPES)}, got {name!r}')
        return ROOM_TYPES[name]
    types = list(ROOM_TYPES.values())
    weights = np.array([t.weight for t in types])
    return types[int(rng.choice(len(types), p=weights / weights.sum()))]


def sample_room(rng: np.random.Generator, room_type: RoomType) -> Room:
    """A rectangular (80 %) or L-shaped (20 %) room of the type's size ranges."""
    sx, sy = rng.uniform(*room_type.size_x), rng.uniform(*room_type.size_y)
    poly = np.array([[0.0, 0.0], [sx, 0.0], [sx, sy], [0.0, sy]])
    if rng.random() < 0.2 and min(sx, sy) > 2.5:
        cx, cy = sx * rng.uniform(0.25, 0.4), sy * rng.uniform(0.25, 0.4)
        poly = np.array(
            [[0.0, 0.0], [sx, 0.0], [sx, sy - cy], [sx - cx, sy - cy], [sx - cx, sy], [0.0, sy]]
        )
        if rng.random() < 0.5:  # mirror so that any of the four corners can be the cut one
            poly[:, 0] = sx - poly[:, 0]
        if rng.random() < 0.5:
            poly[:, 1] = sy - poly[:, 1]
        if _signed_area(poly) < 0:
            poly = poly[::-1].copy()
    floor_kind = room_type.floors[int(rng.integers(len(room_type.floors)))]
    floor = {'plank': mat.plank_floor, 'carpet': mat.carpet, 'tile': mat.tile}[floor_kind](rng)
    wall = mat.tile(rng) if rng.random() < room_type.tiled_walls else mat.paint(rng)
    ceiling = mat.paint(rng, trim=True)
    trim = mat.paint(rng, trim=True)
    return Room(room_type, poly, float(rng.uniform(*room_type.height)), floor, wall, ceiling, trim)


def _signed_area(poly: np.ndarray) -> float:
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def room_shell_parts(room: Room, rng: np.random.Generator) -> list[Part]:
    """Floor, ceiling and wall slabs plus baseboards and (sometimes) a wainscot, room frame."""
    t = WALL_THICKNESS_M
    lo, hi = room.polygon.min(axis=0) - t, room.polygon.max(axis=0) + t
    h = room.height_m
    parts = [
        box(lo[0], hi[0], lo[1], hi[1], -0.05, 0.0, room.floor),
        box(lo[0], hi[0], lo[1], hi[1], h, h + 0.05, room.ceiling),
    ]
    n = len(room.polygon)
    base_h, base_t = rng.uniform(0.06, 0.12), rng.uniform(0.01, 0.018)
    wainscot = mat.wood(rng) if rng.random() < 0.5 else mat.paint(rng)
    wainscot_h = rng.uniform(0.8, 1.0) if rng.random() < 0.25 else 0.0
    for i, (p, q) in enumerate(room.edges()):
        length = float(np.hypot(*(q - p)))
        direction = (q - p) / length
        yaw = math.atan2(direction[1], direction[0])
        prev_dir = room.polygon[i] - room.polygon[i - 1]
        next_dir = room.polygon[(i + 2) % n] - q
        # extend past convex corners (left turns) so neighbouring wall slabs close the corner
        ext0 = t if _cross(prev_dir, direction) > 0 else 0.0
        ext1 = t if _cross(direction, next_dir) > 0 else 0.0
        outward = np.array([direction[1], -direction[0]])
        mid = p + direction * (length + ext1 - ext0) / 2
        centre = mid + outward * t / 2
        parts.append(
            Part(
                'box',
                (centre[0], centre[1], h / 2),
                (length + ext0 + ext1, t, h),
                room.wall,
                yaw=yaw,
            )
        )
        inward_mid = p + direction * length / 2 - outward * base_t / 2
        parts.append(
            Part(
                'box',
                (inward_mid[0], inward_mid[1], base_h / 2),
                (length, base_t, base_h),
                room.trim,
                yaw=yaw,
            )
        )
        if wainscot_h > 0:
            c = p + direction * length / 2 - outward * 0.004
            parts.append(
                Part(
                    'box',
                    (c[0], c[1], (base_h + wainscot_h) / 2),
                    (length, 0.008, wainscot_h - base_h),
                    wainscot,
                    yaw=yaw,
                )
            )
    return parts


def _cross(a: np.ndarray, b: np.ndarray) -> float:
    return float(a[0] * b[1] - a[1] * b[0])
