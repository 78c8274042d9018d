"""Furniture models assembled from box and (elliptic, tapered) cylinder parts.

A :class:`FurnitureModel` lives in its object frame (see ``priors.py``: origin at the footprint
centre on the bottom, +x = front, z up) and fills exactly the box
``[-d/2, d/2] x [-w/2, w/2] x [0, h]`` of its size ``(d, w, h)``. It lists its
:class:`SupportSurface` s (mattress top, table top, shelves, seats) on which small objects may
rest. Builders for each category live in ``furniture_seating.py`` (bed, chair, sofa),
``furniture_large.py`` (tables, desks, cabinets, shelves, counters), ``furniture_fixtures.py``
and ``furniture_small.py``; :func:`build_furniture` dispatches on the category.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from cog_ros.core.errors import InputError
from cog_ros.core.synthetic.indoor import materials as mat
from cog_ros.core.synthetic.indoor.materials import Material
from cog_ros.core.synthetic.indoor.priors import SampledSize

_BOUNDS_TOL_M = 1e-6


@dataclass(frozen=True, slots=True)
class Part:
    """One solid: a box, or a vertical cylinder with elliptic cross-section.

    For a cylinder ``size`` x/y are the diameters of the bottom section and ``taper`` scales the
    top section relative to it (1 = straight, < 1 narrower at the top: lamp shades).
    ``center`` and ``yaw`` are in the frame of the owner (object frame, or the room frame for
    walls and clutter).
    """

    shape: str
    center: tuple[float, float, float]
    size: tuple[float, float, float]
    material: Material
    yaw: float = 0.0
    taper: float = 1.0

    def half_extent_xy(self) -> tuple[float, float]:
        """Half extents of the part's footprint along the owner's x and y axes."""
        grow = max(1.0, self.taper) if self.shape == 'cylinder' else 1.0
        hx, hy = self.size[0] / 2 * grow, self.size[1] / 2 * grow
        c, s = abs(math.cos(self.yaw)), abs(math.sin(self.yaw))
        return hx * c + hy * s, hx * s + hy * c


@dataclass(frozen=True, slots=True)
class SupportSurface:
    """A horizontal surface at ``z_m`` above the object bottom, free over ``rect``.

    ``rect`` = (x0, x1, y0, y1) in the object frame; ``clearance_m`` = free height above it
    (the next shelf board; inf for tops).
    """

    name: str
    z_m: float
    rect: tuple[float, float, float, float]
    clearance_m: float = math.inf

    @property
    def area_m2(self) -> float:
        return max(self.rect[1] - self.rect[0], 0.0) * max(self.rect[3] - self.rect[2], 0.0)


@dataclass(frozen=True, slots=True)
class FurnitureModel:
    """An object made of parts. ``size_m`` = (depth, width, height); ``support_m`` = the main
    (latent) support height above the bottom, or None; ``style`` = human-readable options."""

    category: str
    variant: str
    size_m: tuple[float, float, float]
    parts: tuple[Part, ...]
    surfaces: tuple[SupportSurface, ...] = ()
    support_m: float | None = None
    style: str = ''


def box(
    x0: float, x1: float, y0: float, y1: float, z0: float, z1: float, material: Material
) -> Part:
    """An axis-aligned box part from its bounds (object frame)."""
    assert x1 > x0 and y1 > y0 and z1 > z0, (x0, x1, y0, y1, z0, z1)
    return Part(
        'box', ((x0 + x1) / 2, (y0 + y1) / 2, (z0 + z1) / 2), (x1 - x0, y1 - y0, z1 - z0), material
    )


def cylinder(
    x: float,
    y: float,
    z0: float,
    z1: float,
    dx: float,
    dy: float,
    material: Material,
    *,
    taper: float = 1.0,
) -> Part:
    """A vertical (elliptic) cylinder with bottom diameters dx, dy and top scale ``taper``."""
    assert z1 > z0 and dx > 0 and dy > 0, (z0, z1, dx, dy)
    return Part('cylinder', (x, y, (z0 + z1) / 2), (dx, dy, z1 - z0), material, taper=taper)


def rotated_box(
    x: float,
    y: float,
    z0: float,
    z1: float,
    length: float,
    width: float,
    yaw: float,
    material: Material,
    shape: str = 'box',
) -> Part:
    """A box (or ``shape``) of footprint length x width centred at (x, y), turned by ``yaw``."""
    return Part(shape, (x, y, (z0 + z1) / 2), (length, width, z1 - z0), material, yaw=yaw)


def frame_material(rng: np.random.Generator) -> Material:
    """A material for frames and carcasses: wood (60 %), trim paint or metal."""
    r = rng.random()
    if r < 0.6:
        return mat.wood(rng)
    if r < 0.8:
        return mat.paint(rng, trim=True)
    return mat.metal(rng)


def four_legs(
    x0: float,
    x1: float,
    y0: float,
    y1: float,
    z1: float,
    t: float,
    round_: bool,
    material: Material,
) -> list[Part]:
    """Four legs of thickness t in the corners of [x0, x1] x [y0, y1], from 0 to z1."""
    parts = []
    for x in (x0 + t / 2, x1 - t / 2):
        for y in (y0 + t / 2, y1 - t / 2):
            if round_:
                parts.append(cylinder(x, y, 0.0, z1, t, t, material))
            else:
                parts.append(box(x - t / 2, x + t / 2, y - t / 2, y + t / 2, 0.0, z1, material))
    return parts


def drawer_fronts(
    x_front: float,
    y0: float,
    y1: float,
    z0: float,
    z1: float,
    cols: int,
    rows: int,
    front: Material,
    handle: Material,
) -> list[Part]:
    """A grid of drawer fronts (proud by 15 mm, 6 mm gaps) with handles, on the face x_front."""
    parts = []
    gap = 0.006
    cw, rh = (y1 - y0) / cols, (z1 - z0) / rows
    for c in range(cols):
        for r in range(rows):
            ya, yb = y0 + c * cw + gap / 2, y0 + (c + 1) * cw - gap / 2
            za, zb = z0 + r * rh + gap / 2, z0 + (r + 1) * rh - gap / 2
            parts.append(box(x_front - 0.02, x_front - 0.005, ya, yb, za, zb, front))
            ym, zm = (ya + yb) / 2, za + 0.65 * (zb - za)
            hw = min(0.06, (yb - ya) / 4)
            parts.append(
                box(x_front - 0.005, x_front, ym - hw, ym + hw, zm - 0.008, zm + 0.008, handle)
            )
    return parts


def model_bounds(parts: tuple[Part, ...]) -> np.ndarray:
    """(2, 3) min and max corners of the parts' union (object frame)."""
    lo = np.full(3, np.inf)
    hi = np.full(3, -np.inf)
    for part in parts:
        hx, hy = part.half_extent_xy()
        half = np.array([hx, hy, part.size[2] / 2])
        lo = np.minimum(lo, np.asarray(part.center) - half)
        hi = np.maximum(hi, np.asarray(part.center) + half)
    return np.vstack([lo, hi])


Builder = Callable[[SampledSize, np.random.Generator], FurnitureModel]
_BUILDERS: dict[str, Builder] = {}


def register(*categories: str) -> Callable[[Builder], Builder]:
    """Decorator: make ``fn`` the builder of the given categories."""

    def wrap(fn: Builder) -> Builder:
        for category in categories:
            _BUILDERS[category] = fn
        return fn

    return wrap


def build_furniture(sampled: SampledSize, rng: np.random.Generator) -> FurnitureModel:
    """Assemble a model of ``sampled`` (category, variant, size) with random style options.

    The parts stay inside the sampled box (checked), so the annotation box is tight.
    """
    # Importing the builder modules registers them (kept here to avoid an import cycle).
    from cog_ros.core.synthetic.indoor import (  # noqa: F401
        furniture_fixtures,
        furniture_large,
        furniture_seating,
        furniture_small,
    )

    try:
        builder = _BUILDERS[sampled.category]
    except KeyError:
        raise InputError(
            f'category: expected one of {sorted(_BUILDERS)}, got {sampled.category!r}'
        ) from None
    model = builder(sampled, rng)
    d, w, h = model.size_m
    lo, hi = model_bounds(model.parts)
    limit = np.array([d / 2, w / 2, h])
    assert np.all(hi <= limit + _BOUNDS_TOL_M) and np.all(
        lo >= np.array([-d / 2, -w / 2, 0.0]) - _BOUNDS_TOL_M
    ), (model.category, lo, hi, limit)
    return model
