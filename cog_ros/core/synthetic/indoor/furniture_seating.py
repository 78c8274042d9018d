"""Builders of beds, chairs and sofas (object frame of ``priors.py``; each fills its sampled box
exactly). Their latent support surface is the mattress top or the seat."""

from __future__ import annotations

import math

import numpy as np

from cog_ros.core.synthetic.indoor import materials as mat
from cog_ros.core.synthetic.indoor.furniture import (
    FurnitureModel,
    Part,
    SupportSurface,
    box,
    cylinder,
    four_legs,
    frame_material,
    register,
    rotated_box,
)
from cog_ros.core.synthetic.indoor.priors import SampledSize


@register('bed')
def build_bed(s: SampledSize, rng: np.random.Generator) -> FurnitureModel:
    d, w, h = s.size_m
    top = float(s.support_m)
    frame = frame_material(rng)
    hb = rng.uniform(0.04, 0.09)
    parts = [box(-d / 2, -d / 2 + hb, -w / 2, w / 2, 0.0, h, frame)]
    style = ['headboard']
    if rng.random() < 0.4:  # upholstered panel on the headboard
        parts.append(
            box(
                -d / 2 + hb - 0.001,
                -d / 2 + hb,
                -w / 2 + 0.08,
                w / 2 - 0.08,
                top + 0.05,
                h - 0.08,
                mat.fabric(rng),
            )
        )
        parts[0] = box(-d / 2, -d / 2 + hb - 0.001, -w / 2, w / 2, 0.0, h, frame)
    fb = 0.0
    if rng.random() < 0.4:
        fb = rng.uniform(0.03, 0.06)
        fb_h = float(np.clip(top + rng.uniform(-0.15, 0.2), 0.3, h - 0.02))
        parts.append(box(d / 2 - fb, d / 2, -w / 2, w / 2, 0.0, fb_h, frame))
        style.append('footboard')
    mt = rng.uniform(0.18, 0.3)
    mx0, mx1 = -d / 2 + hb + 0.01, d / 2 - fb - 0.01
    my = w / 2 - 0.025
    parts.append(box(mx0, mx1, -my, my, top - mt, top, mat.fabric(rng, bedding=True)))
    base_top = top - mt
    leg_h = rng.uniform(0.05, 0.2) if base_top > 0.3 else 0.0
    if leg_h > 0:
        parts += four_legs(
            -d / 2 + hb, d / 2 - fb, -w / 2, w / 2, leg_h, 0.06, bool(rng.random() < 0.5), frame
        )
        style.append('legs')
    parts.append(box(-d / 2 + hb, d / 2 - fb, -w / 2, w / 2, leg_h, base_top, frame))
    pillow_zone = rng.uniform(0.6, 0.8)
    duvet_x0 = mx0 + pillow_zone
    duvet_t = rng.uniform(0.02, 0.05)
    parts.append(
        box(
            duvet_x0,
            min(mx1 + 0.02, d / 2 - fb),
            -w / 2,
            w / 2,
            max(top - rng.uniform(0.12, 0.25), leg_h + 0.01),
            top + duvet_t,
            mat.fabric(rng, bedding=True),
        )
    )
    surfaces = (
        SupportSurface('mattress', top, (mx0 + 0.01, duvet_x0 - 0.01, -my + 0.02, my - 0.02)),
        SupportSurface('duvet', top + duvet_t, (duvet_x0 + 0.02, mx1 - 0.02, -my, my)),
    )
    return FurnitureModel(
        'bed', s.variant, s.size_m, tuple(parts), surfaces, top, ', '.join(style)
    )


@register('chair')
def build_chair(s: SampledSize, rng: np.random.Generator) -> FurnitureModel:
    d, w, h = s.size_m
    seat = float(s.support_m)
    frame = frame_material(rng)
    cushion = mat.leather(rng) if rng.random() < 0.3 else mat.fabric(rng)
    parts: list[Part] = []
    if s.variant == 'office':
        st = rng.uniform(0.06, 0.1)
        radius = min(d, w) / 2
        base = mat.plastic(rng)
        for k in range(5):  # five-star base
            a = k * 2 * math.pi / 5
            r = radius * 0.5 - 0.01
            parts.append(
                rotated_box(r * math.cos(a), r * math.sin(a), 0.0, 0.05, 2 * r, 0.04, a, base)
            )
        parts.append(cylinder(0.0, 0.0, 0.0, seat - st, 0.05, 0.05, mat.metal(rng)))
        arms = bool(rng.random() < 0.6)
        sy = w / 2 - 0.04 if arms else w / 2
        parts.append(box(-d / 2 + 0.08, d / 2, -sy, sy, seat - st, seat, cushion))
        parts.append(box(-d / 2, -d / 2 + 0.06, -sy + 0.02, sy - 0.02, seat + 0.06, h, cushion))
        parts.append(
            box(-d / 2 + 0.02, -d / 2 + 0.08, -0.03, 0.03, seat - st, seat + 0.06, mat.metal(rng))
        )
        style = 'office, five-star base'
        if arms:
            arm = mat.plastic(rng)
            for sign in (-1, 1):
                y0, y1 = sorted((sign * (w / 2 - 0.04), sign * w / 2))
                parts.append(
                    box(-d / 2 + 0.12, d / 2 - 0.1, y0, y1, seat + 0.18, seat + 0.22, arm)
                )
                parts.append(box(-0.05, 0.01, y0, y1, seat, seat + 0.18, arm))
            style += ', arms'
    elif s.variant == 'armchair':
        leg_h = rng.uniform(0.04, 0.12)
        ct = rng.uniform(0.1, 0.15)
        aw = rng.uniform(0.1, 0.18)
        back = rng.uniform(0.15, 0.22)
        arm_h = min(seat + rng.uniform(0.15, 0.22), h - 0.05)
        parts += four_legs(-d / 2, d / 2, -w / 2, w / 2, leg_h, 0.05, True, mat.wood(rng))
        parts.append(box(-d / 2, d / 2, -w / 2 + aw, w / 2 - aw, leg_h, seat - ct, cushion))
        parts.append(box(-d / 2 + back, d / 2, -w / 2 + aw, w / 2 - aw, seat - ct, seat, cushion))
        parts.append(box(-d / 2, -d / 2 + back, -w / 2, w / 2, leg_h, h, cushion))
        for sign in (-1, 1):
            y0, y1 = sorted((sign * (w / 2 - aw), sign * w / 2))
            parts.append(box(-d / 2 + back, d / 2, y0, y1, leg_h, arm_h, cushion))
        style = 'armchair, upholstered'
    else:
        st = rng.uniform(0.03, 0.06)
        lt = rng.uniform(0.03, 0.045)
        roundfour_legs = bool(rng.random() < 0.4)
        parts += four_legs(-d / 2, d / 2, -w / 2, w / 2, seat - st, lt, roundfour_legs, frame)
        parts.append(
            box(
                -d / 2,
                d / 2,
                -w / 2,
                w / 2,
                seat - st,
                seat,
                cushion if rng.random() < 0.5 else frame,
            )
        )
        bt = rng.uniform(0.02, 0.04)
        if rng.random() < 0.5:
            parts.append(box(-d / 2, -d / 2 + bt, -w / 2, w / 2, seat, h, frame))
            style = 'dining, solid back'
        else:  # two posts, a top rail and vertical slats
            for y0 in (-w / 2, w / 2 - lt):
                parts.append(box(-d / 2, -d / 2 + bt, y0, y0 + lt, seat, h, frame))
            parts.append(box(-d / 2, -d / 2 + bt, -w / 2 + lt, w / 2 - lt, h - 0.08, h, frame))
            n = int(rng.integers(2, 5))
            for k in range(n):
                yc = -w / 2 + lt + (k + 1) * (w - 2 * lt) / (n + 1)
                parts.append(
                    box(-d / 2, -d / 2 + bt / 2, yc - 0.015, yc + 0.015, seat, h - 0.08, frame)
                )
            style = f'dining, {n} slats'
        style += ', round legs' if roundfour_legs else ', square legs'
    surfaces = (
        SupportSurface('seat', seat, (-d / 2 + 0.1, d / 2 - 0.02, -w / 2 + 0.04, w / 2 - 0.04)),
    )
    return FurnitureModel('chair', s.variant, s.size_m, tuple(parts), surfaces, seat, style)


@register('sofa')
def build_sofa(s: SampledSize, rng: np.random.Generator) -> FurnitureModel:
    d, w, h = s.size_m
    seat = float(s.support_m)
    cover = mat.leather(rng) if rng.random() < 0.3 else mat.fabric(rng)
    cushion = cover if rng.random() < 0.7 else mat.fabric(rng)
    leg_h = rng.uniform(0.03, 0.12)
    ct = rng.uniform(0.1, 0.16)
    aw = rng.uniform(0.1, 0.22)
    back = rng.uniform(0.15, 0.25)
    arm_h = min(seat + rng.uniform(0.12, 0.24), h - 0.05)
    parts = four_legs(
        -d / 2 + 0.03,
        d / 2 - 0.03,
        -w / 2 + 0.03,
        w / 2 - 0.03,
        leg_h,
        0.05,
        bool(rng.random() < 0.5),
        mat.wood(rng),
    )
    parts.append(box(-d / 2, d / 2, -w / 2 + aw, w / 2 - aw, leg_h, seat - ct, cover))
    parts.append(box(-d / 2, -d / 2 + back, -w / 2 + aw, w / 2 - aw, seat - ct, h, cover))
    for sign in (-1, 1):
        y0, y1 = sorted((sign * (w / 2 - aw), sign * w / 2))
        parts.append(box(-d / 2, d / 2, y0, y1, leg_h, arm_h, cover))
    n = 2 if w < 1.8 else 3
    inner = w - 2 * aw
    x_back = -d / 2 + back
    style = f'{n} seat cushions'
    if rng.random() < 0.5:
        bc = rng.uniform(0.1, 0.15)
        for k in range(n):
            y0 = -inner / 2 + k * inner / n + 0.005
            parts.append(
                box(
                    x_back,
                    x_back + bc,
                    y0,
                    y0 + inner / n - 0.01,
                    seat,
                    min(h - 0.04, seat + 0.4),
                    cushion,
                )
            )
        x_back += bc
        style += ', back cushions'
    for k in range(n):
        y0 = -inner / 2 + k * inner / n + 0.005
        parts.append(box(x_back, d / 2, y0, y0 + inner / n - 0.01, seat - ct, seat, cushion))
    surfaces = (
        SupportSurface(
            'seat', seat, (x_back + 0.005, d / 2 - 0.05, -inner / 2 + 0.01, inner / 2 - 0.01)
        ),
    )
    return FurnitureModel('sofa', s.variant, s.size_m, tuple(parts), surfaces, seat, style)
