"""Builders of tables, desks, dressers, night stands, bookshelves and counters (object frame of
``priors.py``; each fills its sampled box exactly)."""

from __future__ import annotations

import numpy as np

from cog_ros.core.synthetic.indoor import materials as mat
from cog_ros.core.synthetic.indoor.furniture import (
    FurnitureModel,
    SupportSurface,
    box,
    cylinder,
    drawer_fronts,
    four_legs,
    frame_material,
    register,
)
from cog_ros.core.synthetic.indoor.priors import SampledSize


def _table_like(s: SampledSize, rng: np.random.Generator, category: str) -> FurnitureModel:
    d, w, h = s.size_m
    frame = frame_material(rng)
    top_mat = frame if rng.random() < 0.6 else frame_material(rng)
    tt = rng.uniform(0.022, 0.05)
    parts = [box(-d / 2, d / 2, -w / 2, w / 2, h - tt, h, top_mat)]
    surfaces = [
        SupportSurface('top', h, (-d / 2 + 0.01, d / 2 - 0.01, -w / 2 + 0.01, w / 2 - 0.01))
    ]
    styles = (
        ['four legs', 'panels', 'pedestal']
        if category == 'desk'
        else ['four legs', 'four legs', 'pedestal' if min(d, w) < 1.0 else 'trestle', 'frame']
    )
    style = styles[int(rng.integers(len(styles)))]
    inset = rng.uniform(0.0, 0.06)
    lt = rng.uniform(0.035, 0.07)
    if style == 'four legs':
        parts += four_legs(
            -d / 2 + inset,
            d / 2 - inset,
            -w / 2 + inset,
            w / 2 - inset,
            h - tt,
            lt,
            bool(rng.random() < 0.4),
            frame,
        )
        if rng.random() < 0.6:  # apron under the top
            ah = rng.uniform(0.06, 0.12)
            a0 = inset + lt
            parts.append(
                box(
                    -d / 2 + inset,
                    d / 2 - inset,
                    -w / 2 + a0,
                    -w / 2 + a0 + 0.02,
                    h - tt - ah,
                    h - tt,
                    frame,
                )
            )
            parts.append(
                box(
                    -d / 2 + inset,
                    d / 2 - inset,
                    w / 2 - a0 - 0.02,
                    w / 2 - a0,
                    h - tt - ah,
                    h - tt,
                    frame,
                )
            )
            style += ', apron'
    elif style == 'frame':
        metal = mat.metal(rng)
        parts += four_legs(
            -d / 2, d / 2, -w / 2 + inset, w / 2 - inset, h - tt, 0.035, False, metal
        )
        for x0 in (-d / 2, d / 2 - 0.035):
            parts.append(box(x0, x0 + 0.035, -w / 2 + inset, w / 2 - inset, 0.0, 0.035, metal))
    elif style == 'panels':
        pt = rng.uniform(0.02, 0.04)
        for y0 in (-w / 2, w / 2 - pt):
            parts.append(box(-d / 2, d / 2, y0, y0 + pt, 0.0, h - tt, frame))
        parts.append(
            box(
                -d / 2 + 0.02,
                -d / 2 + 0.04,
                -w / 2 + pt,
                w / 2 - pt,
                h - tt - rng.uniform(0.25, 0.45),
                h - tt - 0.05,
                frame,
            )
        )
    elif style == 'pedestal':
        if category == 'desk':
            pw = min(rng.uniform(0.38, 0.45), w / 2)
            parts.append(box(-d / 2, d / 2 - 0.02, w / 2 - pw, w / 2, 0.0, h - tt, frame))
            parts += drawer_fronts(
                d / 2,
                w / 2 - pw + 0.01,
                w / 2 - 0.01,
                0.05,
                h - tt - 0.01,
                1,
                int(rng.integers(2, 4)),
                top_mat,
                mat.metal(rng),
            )
            parts += four_legs(-d / 2, d / 2, -w / 2, -w / 2 + 0.05, h - tt, 0.05, False, frame)
        else:
            col = rng.uniform(0.08, 0.14)
            parts.append(cylinder(0.0, 0.0, 0.03, h - tt, col, col, frame))
            parts.append(cylinder(0.0, 0.0, 0.0, 0.03, min(d, w) * 0.6, min(d, w) * 0.6, frame))
    else:  # trestle: two end panels and a stretcher
        pw = rng.uniform(0.05, 0.09)
        for y0 in (-w / 2 + 0.15, w / 2 - 0.15 - pw):
            parts.append(box(-d / 2 + 0.08, d / 2 - 0.08, y0, y0 + pw, 0.0, h - tt, frame))
        parts.append(box(-0.04, 0.04, -w / 2 + 0.15, w / 2 - 0.15, 0.15, 0.25, frame))
    if s.variant == 'coffee' and rng.random() < 0.5 and style != 'pedestal':
        zs = rng.uniform(0.08, 0.16)
        parts.append(
            box(
                -d / 2 + inset + lt,
                d / 2 - inset - lt,
                -w / 2 + inset + lt,
                w / 2 - inset - lt,
                zs,
                zs + 0.02,
                top_mat,
            )
        )
        surfaces.append(
            SupportSurface(
                'shelf',
                zs + 0.02,
                (
                    -d / 2 + inset + lt + 0.01,
                    d / 2 - inset - lt - 0.01,
                    -w / 2 + inset + lt + 0.01,
                    w / 2 - inset - lt - 0.01,
                ),
                h - tt - zs - 0.02,
            )
        )
        style += ', lower shelf'
    return FurnitureModel(category, s.variant, s.size_m, tuple(parts), tuple(surfaces), h, style)


@register('table')
def build_table(s: SampledSize, rng: np.random.Generator) -> FurnitureModel:
    return _table_like(s, rng, 'table')


@register('desk')
def build_desk(s: SampledSize, rng: np.random.Generator) -> FurnitureModel:
    return _table_like(s, rng, 'desk')


@register('dresser', 'night_stand')
def build_cabinet(s: SampledSize, rng: np.random.Generator) -> FurnitureModel:
    d, w, h = s.size_m
    body = frame_material(rng) if rng.random() < 0.8 else mat.paint(rng)
    fronts = body if rng.random() < 0.6 else frame_material(rng)
    handle = mat.metal(rng)
    tt = rng.uniform(0.02, 0.04)
    plinth = rng.uniform(0.0, 0.12)
    parts = [box(-d / 2, d / 2, -w / 2, w / 2, h - tt, h, body)]
    x_face = d / 2 - 0.01
    if plinth > 0.03:
        if rng.random() < 0.5:
            parts += four_legs(
                -d / 2 + 0.02,
                x_face - 0.02,
                -w / 2 + 0.02,
                w / 2 - 0.02,
                plinth,
                0.04,
                False,
                body,
            )
            style = 'legs'
        else:
            parts.append(
                box(-d / 2 + 0.02, x_face - 0.04, -w / 2 + 0.02, w / 2 - 0.02, 0.0, plinth, body)
            )
            style = 'plinth'
    else:
        plinth, style = 0.0, 'on floor'
    z0 = plinth
    if s.category == 'night_stand' and rng.random() < 0.5:  # drawer above an open niche
        niche_top = z0 + 0.55 * (h - tt - z0)
        side = 0.018
        for y0 in (-w / 2, w / 2 - side):
            parts.append(box(-d / 2, x_face, y0, y0 + side, z0, h - tt, body))
        parts.append(box(-d / 2, -d / 2 + 0.012, -w / 2 + side, w / 2 - side, z0, h - tt, body))
        parts.append(
            box(-d / 2 + 0.012, x_face, -w / 2 + side, w / 2 - side, z0, z0 + 0.018, body)
        )
        parts.append(
            box(
                -d / 2 + 0.012, x_face - 0.02, -w / 2 + side, w / 2 - side, niche_top, h - tt, body
            )
        )
        parts += drawer_fronts(
            d / 2, -w / 2 + side, w / 2 - side, niche_top, h - tt, 1, 1, fronts, handle
        )
        style += ', open niche'
    else:
        parts.append(box(-d / 2, x_face - 0.01, -w / 2, w / 2, z0, h - tt, body))
        cols = 1 if w < 0.7 else int(rng.integers(1, 3 if w < 1.2 else 4))
        rows = max(1, min(6, round((h - tt - z0) / rng.uniform(0.15, 0.25))))
        parts += drawer_fronts(
            d / 2,
            -w / 2 + 0.005,
            w / 2 - 0.005,
            z0 + 0.005,
            h - tt - 0.005,
            cols,
            rows,
            fronts,
            handle,
        )
        style += f', {cols}x{rows} drawers'
    surfaces = (
        SupportSurface('top', h, (-d / 2 + 0.01, d / 2 - 0.01, -w / 2 + 0.01, w / 2 - 0.01)),
    )
    return FurnitureModel(s.category, s.variant, s.size_m, tuple(parts), surfaces, h, style)


@register('bookshelf')
def build_bookshelf(s: SampledSize, rng: np.random.Generator) -> FurnitureModel:
    d, w, h = s.size_m
    body = frame_material(rng) if rng.random() < 0.7 else mat.paint(rng, trim=True)
    st = rng.uniform(0.016, 0.03)
    plinth = rng.uniform(0.04, 0.09)
    parts = [box(-d / 2, d / 2, y0, y0 + st, 0.0, h, body) for y0 in (-w / 2, w / 2 - st)]
    parts.append(box(-d / 2, d / 2, -w / 2 + st, w / 2 - st, h - st, h, body))
    parts.append(box(-d / 2, d / 2 - 0.01, -w / 2 + st, w / 2 - st, 0.0, plinth, body))
    parts.append(
        box(
            -d / 2,
            -d / 2 + 0.008,
            -w / 2 + st,
            w / 2 - st,
            plinth,
            h - st,
            body if rng.random() < 0.7 else mat.paint(rng),
        )
    )
    n = max(1, round((h - plinth - st) / rng.uniform(0.3, 0.4)))
    spacing = (h - plinth - st) / n
    surfaces = []
    inner = (-d / 2 + 0.01, d / 2 - 0.02, -w / 2 + st + 0.005, w / 2 - st - 0.005)
    board = 0.02
    for k in range(n):
        z = plinth + k * spacing
        if k > 0:
            parts.append(
                box(-d / 2 + 0.008, d / 2 - 0.01, -w / 2 + st, w / 2 - st, z - board, z, body)
            )
        surfaces.append(SupportSurface(f'shelf{k}', z, inner, spacing - board - 0.005))
    surfaces.append(
        SupportSurface('top', h, (-d / 2 + 0.01, d / 2 - 0.01, -w / 2 + 0.01, w / 2 - 0.01))
    )
    return FurnitureModel(
        'bookshelf', s.variant, s.size_m, tuple(parts), tuple(surfaces), None, f'{n} shelves'
    )


@register('counter')
def build_counter(s: SampledSize, rng: np.random.Generator) -> FurnitureModel:
    d, w, h = s.size_m
    top = (
        mat.tile(rng, size_m=0.1)
        if rng.random() < 0.2
        else (mat.wood(rng) if rng.random() < 0.4 else mat.plastic(rng))
    )
    body = mat.paint(rng, trim=True) if rng.random() < 0.5 else mat.wood(rng)
    tt = rng.uniform(0.03, 0.045)
    plinth = rng.uniform(0.08, 0.12)
    x_face = d / 2 - rng.uniform(0.02, 0.04)
    parts = [box(-d / 2, d / 2, -w / 2, w / 2, h - tt, h, top)]
    parts.append(box(-d / 2, x_face - 0.07, -w / 2, w / 2, 0.0, plinth, mat.paint(rng, trim=True)))
    parts.append(box(-d / 2, x_face - 0.02, -w / 2, w / 2, plinth, h - tt, body))
    n = max(1, round(w / rng.uniform(0.4, 0.6)))
    fronts = body if rng.random() < 0.7 else mat.wood(rng)
    handle = mat.metal(rng)
    drawer_h = rng.uniform(0.12, 0.18)
    for k in range(n):
        y0, y1 = -w / 2 + k * w / n, -w / 2 + (k + 1) * w / n
        parts += drawer_fronts(
            x_face, y0 + 0.002, y1 - 0.002, h - tt - drawer_h, h - tt - 0.004, 1, 1, fronts, handle
        )
        parts += drawer_fronts(
            x_face,
            y0 + 0.002,
            y1 - 0.002,
            plinth + 0.004,
            h - tt - drawer_h - 0.004,
            1,
            1,
            fronts,
            handle,
        )
    surfaces = (
        SupportSurface('top', h, (-d / 2 + 0.01, d / 2 - 0.01, -w / 2 + 0.01, w / 2 - 0.01)),
    )
    return FurnitureModel(
        'counter', s.variant, s.size_m, tuple(parts), surfaces, h, f'{n} cabinets'
    )
