"""Builders of the small objects that rest on support surfaces: lamp, monitor, tv, box, pillow."""

from __future__ import annotations

import numpy as np

from cog_ros.core.synthetic.indoor import materials as mat
from cog_ros.core.synthetic.indoor.furniture import FurnitureModel, box, cylinder, register
from cog_ros.core.synthetic.indoor.priors import SampledSize


@register('lamp')
def build_lamp(s: SampledSize, rng: np.random.Generator) -> FurnitureModel:
    d, w, h = s.size_m
    base = mat.ceramic(rng) if rng.random() < 0.4 else mat.metal(rng)
    if s.variant == 'desk':  # base, post, arm reaching forward, head pointing down
        head = mat.plastic(rng)
        post_x = -d / 2 + 0.04
        parts = (
            box(-d / 2, -d / 2 + 0.1, -w / 2, w / 2, 0.0, 0.02, head),
            cylinder(post_x, 0.0, 0.02, h - 0.03, 0.02, 0.02, base),
            box(post_x, d / 2 - 0.05, -0.01, 0.01, h - 0.03, h, base),
            cylinder(d / 2 - 0.05, 0.0, h - 0.12, h - 0.03, 0.1, 0.1, head, taper=0.5),
        )
        return FurnitureModel('lamp', 'desk', s.size_m, parts, (), None, 'desk lamp')
    shade_h = h * rng.uniform(0.35, 0.5)
    top_ratio = rng.uniform(0.6, 0.95)
    shade = mat.fabric(rng, bedding=True)
    if rng.random() < 0.35:
        shade = mat.emissive()
    base_h = h * rng.uniform(0.05, 0.35)
    bw = d * rng.uniform(0.35, 0.55)
    parts = [
        cylinder(0.0, 0.0, 0.0, base_h, bw, bw, base, taper=rng.uniform(0.6, 1.0))
        if rng.random() < 0.7
        else box(-bw / 2, bw / 2, -bw / 2, bw / 2, 0.0, base_h, base),
        cylinder(0.0, 0.0, base_h, h - shade_h + 0.04, 0.02, 0.02, mat.metal(rng)),
        cylinder(0.0, 0.0, h - shade_h, h, d, w, shade, taper=top_ratio),
    ]
    return FurnitureModel(
        'lamp',
        'table',
        s.size_m,
        tuple(parts),
        (),
        None,
        'table lamp, lit' if shade.kind == 'emissive' else 'table lamp',
    )


def _screen(s: SampledSize, rng: np.random.Generator, category: str) -> FurnitureModel:
    d, w, h = s.size_m
    body = mat.solid('plastic', (rng.uniform(15, 60),) * 3, specular=0.3, ir=0.5)
    face = mat.display(rng) if rng.random() < 0.5 else mat.screen(rng)
    panel_t = rng.uniform(0.02, 0.05) if category == 'monitor' else rng.uniform(0.03, 0.07)
    panel_h = min(w * 9 / 16 + 0.04, h - 0.06)
    x_panel = rng.uniform(-0.03, 0.03)
    bezel = rng.uniform(0.01, 0.03)
    parts = [
        box(x_panel - panel_t / 2, x_panel + panel_t / 2, -w / 2, w / 2, h - panel_h, h, body),
        box(
            x_panel + panel_t / 2,
            x_panel + panel_t / 2 + 0.002,
            -w / 2 + bezel,
            w / 2 - bezel,
            h - panel_h + bezel,
            h - bezel,
            face,
        ),
        box(
            max(x_panel - panel_t / 2 - 0.03, -d / 2),
            x_panel - panel_t / 2,
            -0.04,
            0.04,
            0.015,
            h - panel_h + 0.1,
            body,
        ),
    ]
    if category == 'tv' and rng.random() < 0.5:  # two feet
        for y in (-w / 2 + 0.05, w / 2 - 0.11):
            parts.append(box(-d / 2, d / 2, y, y + 0.06, 0.0, 0.015, body))
        style = 'feet'
    else:
        sw = min(w, rng.uniform(0.18, 0.3) if category == 'monitor' else rng.uniform(0.3, 0.5))
        parts.append(box(-d / 2, d / 2, -sw / 2, sw / 2, 0.0, 0.015, body))
        style = 'pedestal stand'
    style += ', on' if face.kind == 'display' else ', off'
    return FurnitureModel(category, s.variant, s.size_m, tuple(parts), (), None, style)


@register('monitor')
def build_monitor(s: SampledSize, rng: np.random.Generator) -> FurnitureModel:
    return _screen(s, rng, 'monitor')


@register('tv')
def build_tv(s: SampledSize, rng: np.random.Generator) -> FurnitureModel:
    return _screen(s, rng, 'tv')


@register('box')
def build_box(s: SampledSize, rng: np.random.Generator) -> FurnitureModel:
    d, w, h = s.size_m
    card = mat.cardboard(rng)
    parts = [box(-d / 2 + 0.001, d / 2 - 0.001, -w / 2, w / 2, 0.0, h - 0.001, card)]
    style = 'cardboard'
    if rng.random() < 0.7:
        tape = mat.solid(
            'plastic', (200, 180, 140) if rng.random() < 0.6 else (210, 210, 205), specular=0.5
        )
        parts.append(box(-d / 2, d / 2, -0.025, 0.025, h - 0.001, h, tape))
        style += ', taped'
    if rng.random() < 0.5:  # printed label on the front
        parts.append(box(d / 2 - 0.001, d / 2, -w / 4, w / 4, h * 0.4, h * 0.8, mat.poster(rng)))
        style += ', label'
    return FurnitureModel('box', s.variant, s.size_m, tuple(parts), (), None, style)


@register('pillow')
def build_pillow(s: SampledSize, rng: np.random.Generator) -> FurnitureModel:
    d, w, h = s.size_m
    cover = mat.fabric(rng, bedding=s.variant == 'bed')
    inset = rng.uniform(0.05, 0.09)
    if s.variant == 'bed':  # lying: a flat slab with a puffed centre
        core = h * rng.uniform(0.45, 0.6)
        parts = (
            box(-d / 2, d / 2, -w / 2, w / 2, 0.0, core, cover),
            box(-d / 2 + inset, d / 2 - inset, -w / 2 + inset, w / 2 - inset, core, h, cover),
        )
    else:  # standing against a sofa back: thin slab plus a puffed front
        core = d * rng.uniform(0.45, 0.6)
        parts = (
            box(-d / 2, -d / 2 + core, -w / 2, w / 2, 0.0, h, cover),
            box(-d / 2 + core, d / 2, -w / 2 + inset, w / 2 - inset, inset, h - inset, cover),
        )
    return FurnitureModel('pillow', s.variant, s.size_m, parts, (), None, s.variant)
