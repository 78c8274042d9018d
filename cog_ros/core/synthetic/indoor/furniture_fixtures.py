"""Builders of fixtures: sink, toilet, bathtub, door, garbage bin (object frame: ``priors.py``)."""

from __future__ import annotations

import numpy as np

from cog_ros.core.synthetic.indoor import materials as mat
from cog_ros.core.synthetic.indoor.furniture import (
    FurnitureModel,
    Part,
    SupportSurface,
    box,
    cylinder,
    register,
)
from cog_ros.core.synthetic.indoor.materials import Material
from cog_ros.core.synthetic.indoor.priors import SampledSize


def _hollow_box(
    x0: float,
    x1: float,
    y0: float,
    y1: float,
    z0: float,
    z1: float,
    wall: float,
    floor_z: float,
    material: Material,
    inner: Material | None = None,
) -> list[Part]:
    """Four walls of thickness ``wall`` and a floor slab up to ``floor_z``: an open-top vessel."""
    inner = inner or material
    return [
        box(x0, x1, y0, y0 + wall, z0, z1, material),
        box(x0, x1, y1 - wall, y1, z0, z1, material),
        box(x0, x0 + wall, y0 + wall, y1 - wall, z0, z1, material),
        box(x1 - wall, x1, y0 + wall, y1 - wall, z0, z1, material),
        box(x0 + wall, x1 - wall, y0 + wall, y1 - wall, z0, floor_z, inner),
    ]


@register('sink')
def build_sink(s: SampledSize, rng: np.random.Generator) -> FurnitureModel:
    d, w, h = s.size_m
    ceramic = mat.ceramic(rng)
    chrome = mat.metal(rng)
    if s.variant == 'vessel':
        wall = rng.uniform(0.015, 0.03)
        parts = _hollow_box(
            -d / 2, d / 2, -w / 2, w / 2, 0.0, h, wall, rng.uniform(0.02, 0.04), ceramic
        )
        return FurnitureModel('sink', 'vessel', s.size_m, tuple(parts), (), None, 'vessel basin')
    faucet = rng.uniform(0.05, 0.09)
    rim = h - faucet
    basin_h = rng.uniform(0.15, 0.22)
    back = rng.uniform(0.07, 0.1)
    parts = _hollow_box(
        -d / 2, d / 2, -w / 2, w / 2, rim - basin_h, rim, 0.025, rim - basin_h + 0.08, ceramic
    )
    parts[2] = box(
        -d / 2, -d / 2 + back, -w / 2 + 0.025, w / 2 - 0.025, rim - basin_h, rim, ceramic
    )
    col = rng.uniform(0.14, 0.22)
    parts.append(
        cylinder(
            -d / 2 + col / 2 + 0.02,
            0.0,
            0.0,
            rim - basin_h,
            col,
            col * 1.2,
            ceramic,
            taper=rng.uniform(0.8, 1.0),
        )
    )
    parts.append(cylinder(-d / 2 + back / 2, 0.0, rim, h, 0.03, 0.03, chrome))
    parts.append(box(-d / 2 + back / 2, -d / 2 + back + 0.06, -0.012, 0.012, h - 0.02, h, chrome))
    return FurnitureModel('sink', 'pedestal', s.size_m, tuple(parts), (), None, 'pedestal')


@register('toilet')
def build_toilet(s: SampledSize, rng: np.random.Generator) -> FurnitureModel:
    d, w, h = s.size_m
    seat = float(s.support_m)
    ceramic = mat.ceramic(rng)
    seat_mat = ceramic if rng.random() < 0.6 else mat.plastic(rng)
    tank_d = rng.uniform(0.17, 0.22)
    bowl_x0 = -d / 2 + tank_d - 0.05
    bowl_len = d / 2 - bowl_x0
    bowl_x = bowl_x0 + bowl_len / 2
    bowl_w = w * rng.uniform(0.78, 0.88)
    parts = [
        box(-d / 2, -d / 2 + tank_d, -w / 2, w / 2, seat - 0.08, h - 0.025, ceramic),
        box(-d / 2, -d / 2 + tank_d, -w / 2, w / 2, h - 0.025, h, ceramic),
        cylinder(
            bowl_x - 0.03, 0.0, 0.0, seat - 0.2, bowl_len * 0.55, bowl_w * 0.6, ceramic, taper=1.2
        ),
        cylinder(bowl_x, 0.0, seat - 0.2, seat - 0.03, bowl_len * 0.92, bowl_w * 0.95, ceramic),
        cylinder(bowl_x, 0.0, seat - 0.03, seat, bowl_len, bowl_w, seat_mat),
        box(
            -d / 2 + tank_d - 0.012,
            -d / 2 + tank_d,
            w / 2 - 0.1,
            w / 2 - 0.05,
            h - 0.08,
            h - 0.06,
            mat.metal(rng),
        ),
    ]
    surfaces = (
        SupportSurface('seat', seat, (bowl_x0 + 0.05, d / 2 - 0.05, -bowl_w / 3, bowl_w / 3)),
    )
    return FurnitureModel(
        'toilet', s.variant, s.size_m, tuple(parts), surfaces, seat, 'close-coupled tank'
    )


@register('bathtub')
def build_bathtub(s: SampledSize, rng: np.random.Generator) -> FurnitureModel:
    d, w, h = s.size_m
    shell = mat.ceramic(rng)
    wall = rng.uniform(0.05, 0.1)
    parts = _hollow_box(-d / 2, d / 2, -w / 2, w / 2, 0.0, h, wall, rng.uniform(0.08, 0.15), shell)
    style = 'alcove'
    if rng.random() < 0.5:  # tiled apron in front of the shell
        parts[3] = box(d / 2 - wall, d / 2, -w / 2 + wall, w / 2 - wall, 0.0, h - 0.02, shell)
        parts.append(
            box(
                d / 2 - wall,
                d / 2,
                -w / 2 + wall,
                w / 2 - wall,
                h - 0.02,
                h,
                mat.tile(rng, size_m=0.1),
            )
        )
        style += ', tiled rim'
    return FurnitureModel('bathtub', s.variant, s.size_m, tuple(parts), (), None, style)


@register('door')
def build_door(s: SampledSize, rng: np.random.Generator) -> FurnitureModel:
    d, w, h = s.size_m
    casing = mat.paint(rng, trim=True)
    leaf = mat.wood(rng) if rng.random() < 0.5 else mat.paint(rng, trim=True)
    cw = rng.uniform(0.05, 0.09)
    parts = [
        box(-d / 2, d / 2, -w / 2, -w / 2 + cw, 0.0, h, casing),
        box(-d / 2, d / 2, w / 2 - cw, w / 2, 0.0, h, casing),
        box(-d / 2, d / 2, -w / 2 + cw, w / 2 - cw, h - cw, h, casing),
    ]
    x_leaf = d / 2 - 0.016
    parts.append(box(-d / 2, x_leaf, -w / 2 + cw, w / 2 - cw, 0.005, h - cw, leaf))
    style = 'flush'
    if rng.random() < 0.5:  # raised panels
        rows = int(rng.integers(1, 4))
        ph = (h - cw - 0.3) / rows
        for r in range(rows):
            z0 = 0.15 + r * ph + 0.05
            parts.append(
                box(
                    x_leaf,
                    x_leaf + 0.006,
                    -w / 2 + cw + 0.09,
                    w / 2 - cw - 0.09,
                    z0,
                    z0 + ph - 0.1,
                    leaf,
                )
            )
        style = f'{rows} panels'
    side = 1.0 if rng.random() < 0.5 else -1.0
    yh = side * (w / 2 - cw - 0.07)
    parts.append(box(x_leaf, d / 2, yh - 0.06, yh + 0.06, 0.98, 1.0, mat.metal(rng)))
    return FurnitureModel('door', s.variant, s.size_m, tuple(parts), (), None, style)


@register('garbage_bin')
def build_garbage_bin(s: SampledSize, rng: np.random.Generator) -> FurnitureModel:
    d, w, h = s.size_m
    shell = mat.plastic(rng) if rng.random() < 0.7 else mat.metal(rng)
    liner = mat.solid('plastic', (25, 25, 28), specular=0.4, ir=0.3)
    if s.variant == 'office' and rng.random() < 0.7:
        taper = rng.uniform(0.75, 0.9)
        parts = [
            cylinder(0.0, 0.0, 0.0, h - 0.004, d * taper, w * taper, shell, taper=1 / taper),
            cylinder(0.0, 0.0, h - 0.004, h, d * 0.9, w * 0.9, liner),
        ]
        return FurnitureModel(
            'garbage_bin', s.variant, s.size_m, tuple(parts), (), None, 'round, open'
        )
    parts = [box(-d / 2 + 0.01, d / 2 - 0.01, -w / 2 + 0.01, w / 2 - 0.01, 0.0, h - 0.03, shell)]
    if rng.random() < 0.6:
        parts.append(box(-d / 2, d / 2, -w / 2, w / 2, h - 0.03, h, mat.plastic(rng)))
        style = 'square, lid'
    else:
        parts.append(box(-d / 2, d / 2, -w / 2, w / 2, h - 0.03, h - 0.01, shell))
        parts.append(
            box(-d / 2 + 0.03, d / 2 - 0.03, -w / 2 + 0.03, w / 2 - 0.03, h - 0.01, h, liner)
        )
        style = 'square, open'
    return FurnitureModel('garbage_bin', s.variant, s.size_m, tuple(parts), (), None, style)
