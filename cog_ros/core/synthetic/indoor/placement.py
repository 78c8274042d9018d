"""Physically plausible furniture placement in a room (room frame, see ``rooms.py``).

Large objects stand on the floor, inside the room polygon, against walls where typical (their
back 2-6 cm from the wall, front facing into the room) or in relation to another object (night
stands beside the bed, chairs in front of desks or around tables, a coffee table in front of the
sofa, classroom desks in a grid). No two floor objects overlap in the floor plane (oriented-box
separating-axis test with a 1 cm margin); doors keep the floor in front of them free. Small
objects (pillows, lamps, monitors, TVs, boxes, vessel sinks) rest exactly on a support surface of
a large object (bottom z = surface height) or, for boxes, on the floor, and intersect nothing but
their supporter.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cog_ros.core.scene3d import Cuboid
from cog_ros.core.synthetic.indoor.furniture import FurnitureModel, SupportSurface, build_furniture
from cog_ros.core.synthetic.indoor.priors import SUPPORTERS, sample_size
from cog_ros.core.synthetic.indoor.rooms import Item, Room, point_in_polygon

FLOOR_MARGIN_M = 0.01
WALL_GAP_M = (0.02, 0.06)
_TRIES = 40

Footprint = tuple[float, float, float, float, float]  # cx, cy, half x, half y, yaw


@dataclass(frozen=True, slots=True)
class PlacedObject:
    """A furniture model at a pose in the room frame: bottom centre (x, y, z), heading ``yaw``.

    ``supporter`` = index of the object it rests on (None: the floor), ``surface`` = name of that
    support surface, ``mode`` = how it was placed.
    """

    model: FurnitureModel
    x: float
    y: float
    z: float
    yaw: float
    supporter: int | None = None
    surface: str = 'floor'
    mode: str = ''

    @property
    def category(self) -> str:
        return self.model.category

    def cuboid(self) -> Cuboid:
        d, w, h = self.model.size_m
        return Cuboid(self.category, [self.x, self.y, self.z + h / 2], [d, w, h], self.yaw)

    def footprint(self) -> Footprint:
        d, w, _ = self.model.size_m
        return (self.x, self.y, d / 2, w / 2, self.yaw)

    def to_room(self, u: float, v: float) -> tuple[float, float]:
        """Object-frame floor point (u, v) -> room-frame (x, y)."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        return self.x + c * u - s * v, self.y + s * u + c * v


def footprints_overlap(a: Footprint, b: Footprint, margin_m: float = 0.0) -> bool:
    """True when two oriented rectangles come closer than ``margin_m`` (separating axes)."""
    ax, ay, ahx, ahy, ayaw = a
    bx, by, bhx, bhy, byaw = b
    ca, sa, cb, sb = math.cos(ayaw), math.sin(ayaw), math.cos(byaw), math.sin(byaw)
    tx, ty = bx - ax, by - ay
    for lx, ly in ((ca, sa), (-sa, ca), (cb, sb), (-sb, cb)):
        ra = ahx * abs(ca * lx + sa * ly) + ahy * abs(-sa * lx + ca * ly)
        rb = bhx * abs(cb * lx + sb * ly) + bhy * abs(-sb * lx + cb * ly)
        if abs(tx * lx + ty * ly) > ra + rb + margin_m:
            return False
    return True


def footprint_within(corners: np.ndarray, x0: float, x1: float, y0: float, y1: float) -> bool:
    """Whether (4, 2) footprint corners all lie in the rectangle [x0, x1] x [y0, y1]."""
    return bool(
        corners[:, 0].min() >= x0
        and corners[:, 0].max() <= x1
        and corners[:, 1].min() >= y0
        and corners[:, 1].max() <= y1
    )


def footprint_corners(f: Footprint) -> np.ndarray:
    """(4, 2) corners of a footprint."""
    cx, cy, hx, hy, yaw = f
    c, s = math.cos(yaw), math.sin(yaw)
    signs = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]], dtype=np.float64)
    local = signs * [hx, hy]
    return np.column_stack(
        [cx + c * local[:, 0] - s * local[:, 1], cy + s * local[:, 0] + c * local[:, 1]]
    )


def footprint_in_room(f: Footprint, polygon: np.ndarray, margin_m: float = 0.0) -> bool:
    """All of the (grown) rectangle inside the rectilinear room polygon."""
    grown = (f[0], f[1], f[2] + margin_m, f[3] + margin_m, f[4])
    if not all(point_in_polygon(float(x), float(y), polygon) for x, y in footprint_corners(grown)):
        return False
    c, s = math.cos(f[4]), math.sin(f[4])
    for px, py in polygon:  # a reflex room corner must not poke into the rectangle
        dx, dy = px - f[0], py - f[1]
        if abs(c * dx + s * dy) < grown[2] and abs(-s * dx + c * dy) < grown[3]:
            return False
    return True


def boxes_intersect(a: PlacedObject, b: PlacedObject, margin_m: float = 0.0) -> bool:
    """3D overlap of two placed objects' boxes (footprints and height ranges)."""
    ha, hb = a.model.size_m[2], b.model.size_m[2]
    if a.z + ha <= b.z + margin_m or b.z + hb <= a.z + margin_m:
        return False
    return footprints_overlap(a.footprint(), b.footprint(), margin_m)


class _Planner:
    def __init__(self, room: Room, rng: np.random.Generator) -> None:
        self.room, self.rng = room, rng
        self.objects: list[PlacedObject] = []
        self.keepouts: list[Footprint] = []
        self.fronted: set[int | None] = set()  # anchors that already have a front companion

    # --- floor objects --------------------------------------------------------------------

    def floor_free(self, f: Footprint, wall_margin_m: float = FLOOR_MARGIN_M) -> bool:
        if not footprint_in_room(f, self.room.polygon, wall_margin_m):
            return False
        others = [o.footprint() for o in self.objects if o.supporter is None] + self.keepouts
        return not any(footprints_overlap(f, g, FLOOR_MARGIN_M) for g in others)

    def add_floor(self, model: FurnitureModel, x: float, y: float, yaw: float, mode: str) -> bool:
        d, w, _ = model.size_m
        # a door's back is flush with its wall
        wall_margin = -0.002 if model.category == 'door' else FLOOR_MARGIN_M
        if not self.floor_free((x, y, d / 2, w / 2, yaw), wall_margin):
            return False
        self.objects.append(PlacedObject(model, x, y, 0.0, yaw, mode=mode))
        if model.category == 'door':  # keep the floor in front of the door free
            fx, fy = math.cos(yaw), math.sin(yaw)
            self.keepouts.append(
                (x + fx * (d / 2 + 0.45), y + fy * (d / 2 + 0.45), 0.45, w / 2, yaw)
            )
        return True

    def wall_pose(self, model: FurnitureModel, corner: bool) -> tuple[float, float, float] | None:
        edges = self.room.edges()
        lengths = np.array([np.hypot(*(q - p)) for p, q in edges])
        i = int(self.rng.choice(len(edges), p=lengths / lengths.sum()))
        p, q = edges[i]
        length = float(lengths[i])
        d, w, _ = model.size_m
        gap = 0.0 if model.category == 'door' else self.rng.uniform(*WALL_GAP_M)
        if length < w + 0.1:
            return None
        if corner:
            t = w / 2 + 0.02 if self.rng.random() < 0.5 else length - w / 2 - 0.02
        else:
            t = self.rng.uniform(w / 2 + 0.05, length - w / 2 - 0.05)
        direction = (q - p) / length
        inward = np.array([-direction[1], direction[0]])
        centre = p + direction * t + inward * (gap + d / 2)
        return float(centre[0]), float(centre[1]), math.atan2(inward[1], inward[0])

    def free_pose(self, model: FurnitureModel, centred: bool) -> tuple[float, float, float]:
        lo, hi = self.room.polygon.min(axis=0), self.room.polygon.max(axis=0)
        if centred:
            x, y = (lo + hi) / 2 + self.rng.normal(0, 0.3, 2)
        else:
            x, y = self.rng.uniform(lo, hi)
        if self.rng.random() < 0.75:
            yaw = int(self.rng.integers(4)) * math.pi / 2 + self.rng.normal(0, 0.05)
        else:
            yaw = self.rng.uniform(-math.pi, math.pi)
        return float(x), float(y), float(yaw)

    def relative_pose(
        self, model: FurnitureModel, mode: str, anchor: PlacedObject, slot: int
    ) -> tuple[float, float, float]:
        d, w, _ = model.size_m
        ad, aw, _ = anchor.model.size_m
        rng = self.rng
        if mode == 'beside':  # same heading, backs aligned, to the left/right
            side = 1.0 if slot % 2 == 0 else -1.0
            u = -ad / 2 + d / 2 + rng.uniform(0.0, 0.05)
            v = side * (aw / 2 + rng.uniform(0.03, 0.15) + w / 2)
            return (*anchor.to_room(u, v), anchor.yaw)
        if mode == 'front':  # facing the anchor's front
            u = ad / 2 + rng.uniform(0.03, 0.35) + d / 2
            v = rng.uniform(-1, 1) * max(aw / 2 - w / 2, 0.0)
            return (*anchor.to_room(u, v), anchor.yaw + math.pi + rng.normal(0, 0.2))
        if mode == 'facing':  # in front of a sofa, same heading
            u = ad / 2 + rng.uniform(0.3, 0.55) + d / 2
            return (*anchor.to_room(u, rng.normal(0, 0.1)), anchor.yaw + rng.normal(0, 0.03))
        # around: a slot on one of the four sides, facing the anchor centre
        side = int(rng.integers(4))
        half_along, half_across = (aw / 2, ad / 2) if side < 2 else (ad / 2, aw / 2)
        t = rng.uniform(-1, 1) * max(half_along - w / 2, 0.0)
        gap = half_across + rng.uniform(0.02, 0.3) + d / 2
        normal_angle = anchor.yaw + (0.0, math.pi, math.pi / 2, -math.pi / 2)[side]
        if side < 2:
            u, v = (gap if side == 0 else -gap), t
        else:
            u, v = t, (gap if side == 2 else -gap)
        return (*anchor.to_room(u, v), normal_angle + math.pi + rng.normal(0, 0.15))

    def place_grid(self, item: Item, count: int) -> None:
        """Classroom rows: desks facing away from one wall, chairs added later by front:desk."""
        edges = self.room.edges()
        p, q = max(edges, key=lambda e: float(np.hypot(*(e[1] - e[0]))))
        direction = (q - p) / np.hypot(*(q - p))
        inward = np.array([-direction[1], direction[0]])
        yaw = math.atan2(inward[1], inward[0])
        size = sample_size('desk', self.rng, variant_name=(item.variants or ('student',))[0])
        _d, w, _ = size.size_m
        row_step, col_step = self.rng.uniform(1.2, 1.6), w + self.rng.uniform(0.3, 0.7)
        start = self.rng.uniform(1.5, 2.5)
        length = float(np.hypot(*(q - p)))
        cols = max(1, int((length - 1.0) // col_step))
        placed = 0
        for r in range(12):
            for c in range(cols):
                if placed >= count:
                    return
                t = (length - (cols - 1) * col_step) / 2 + c * col_step
                centre = p + direction * t + inward * (start + r * row_step)
                model = build_furniture(
                    sample_size('desk', self.rng, variant_name=size.variant), self.rng
                )
                placed += self.add_floor(
                    model,
                    float(centre[0]),
                    float(centre[1]),
                    yaw + self.rng.normal(0, 0.03),
                    'grid',
                )

    def place_large(self, item: Item, count: int) -> None:
        mode, _, anchor_cat = item.mode.partition(':')
        anchors = [i for i, o in enumerate(self.objects) if o.category == anchor_cat]
        if anchor_cat and not anchors:
            return
        if mode == 'front':  # one companion per anchor
            anchors = [i for i in anchors if i not in self.fronted]
        elif mode == 'around':
            anchors = [
                max(
                    anchors,
                    key=lambda i: (
                        self.objects[i].model.size_m[0] * self.objects[i].model.size_m[1]
                    ),
                )
            ]
        first_side = int(self.rng.integers(2))
        for k in range(count):
            if mode == 'front' and k >= len(anchors):
                return
            variant = None
            if item.variants:
                variant = item.variants[int(self.rng.integers(len(item.variants)))]
            model = build_furniture(
                sample_size(item.category, self.rng, variant_name=variant), self.rng
            )
            anchor = anchors[k % len(anchors)] if anchors else None
            for _ in range(_TRIES):
                if mode in ('wall', 'corner'):
                    pose = self.wall_pose(model, corner=mode == 'corner')
                elif mode in ('free', 'center'):
                    pose = self.free_pose(model, centred=mode == 'center')
                else:
                    assert anchor is not None
                    pose = self.relative_pose(model, mode, self.objects[anchor], k + first_side)
                if pose is not None and self.add_floor(model, *pose, item.mode):
                    if mode == 'front':
                        self.fronted.add(anchor)
                    break

    # --- small objects ----------------------------------------------------------------------

    def place_small(self, item: Item, count: int) -> None:
        for _ in range(count):
            variant = None
            if item.variants:
                variant = item.variants[int(self.rng.integers(len(item.variants)))]
            sampled = sample_size(item.category, self.rng, variant_name=variant)
            allowed = SUPPORTERS[item.category]
            if item.category == 'pillow':
                allowed = ('bed',) if sampled.variant == 'bed' else ('sofa', 'bed')
            if item.category == 'lamp' and sampled.variant == 'desk':
                allowed = ('desk', 'table')
            supporters = [
                i
                for i, o in enumerate(self.objects)
                if o.supporter is None and o.category in allowed
            ]
            if 'floor' in allowed:
                supporters.append(-1)
            if not supporters:
                continue
            model = build_furniture(sampled, self.rng)
            for _ in range(_TRIES):
                s = supporters[int(self.rng.integers(len(supporters)))]
                if self.try_small(model, s):
                    break

    def try_small(self, model: FurnitureModel, s: int) -> bool:
        d, w, h = model.size_m
        if s < 0:  # a box on the floor, near a wall or anywhere
            pose = (
                self.wall_pose(model, False)
                if self.rng.random() < 0.6
                else self.free_pose(model, False)
            )
            return pose is not None and self.add_floor(model, *pose, 'on:floor')
        sup = self.objects[s]
        surface = self.choose_surface(model, sup.model.surfaces)
        if surface is None or h > surface.clearance_m - 0.01:
            return False
        if sup.z + surface.z_m + h > self.room.height_m - 0.05:
            return False
        x0, x1, y0, y1 = surface.rect
        rng, cat = self.rng, model.category
        if cat == 'pillow':
            u, phi = x0 + d / 2 + rng.uniform(0.0, 0.04), rng.normal(0, 0.06)
        elif cat in ('monitor', 'tv', 'sink'):
            u = rng.uniform(x0 + d / 2, max((x0 + x1) / 2, x0 + d / 2))
            phi = rng.normal(0, 0.25 if cat == 'monitor' else 0.1)
        else:
            u, phi = rng.uniform(x0, x1), rng.uniform(-math.pi, math.pi)
            if cat == 'box':
                phi = int(rng.integers(4)) * math.pi / 2 + rng.normal(0, 0.2)
        v = rng.uniform(y0, y1)
        if not footprint_within(footprint_corners((u, v, d / 2, w / 2, phi)), x0, x1, y0, y1):
            return False
        x, y = sup.to_room(u, v)
        cand = PlacedObject(
            model, x, y, sup.z + surface.z_m, sup.yaw + phi, s, surface.name, f'on:{sup.category}'
        )
        if any(boxes_intersect(cand, o, 0.005) for i, o in enumerate(self.objects) if i != s):
            return False
        self.objects.append(cand)
        return True

    def choose_surface(
        self, model: FurnitureModel, surfaces: tuple[SupportSurface, ...]
    ) -> SupportSurface | None:
        cat = model.category
        if cat == 'pillow':
            names = ('mattress', 'seat')
        elif cat == 'box':
            names = tuple(s.name for s in surfaces if s.name not in ('seat',))
        else:
            names = ('top',)
        options = [s for s in surfaces if s.name in names]
        return options[int(self.rng.integers(len(options)))] if options else None


def place_objects(room: Room, rng: np.random.Generator) -> list[PlacedObject]:
    """Furnish ``room`` following its type's recipe; returns the placed objects (room frame).

    Floor objects are placed first in recipe order, then the small objects, so every
    supporter exists when its load is placed.
    """
    planner = _Planner(room, rng)
    items = room.room_type.items
    counts = [int(rng.integers(it.count[0], it.count[1] + 1)) for it in items]
    for item, n in zip(items, counts):
        if item.mode == 'on' or n == 0:
            continue
        if item.mode == 'grid':
            planner.place_grid(item, n)
        else:
            planner.place_large(item, n)
    for item, n in zip(items, counts):
        if item.mode == 'on' and n > 0:
            planner.place_small(item, n)
    return planner.objects
