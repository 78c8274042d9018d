"""Per-category size priors of the synthetic indoor scenes, with where each number comes from.

Object frame (all furniture models): origin at the centre of the footprint on the floor (or on
the supporting surface), +x = the object's *front* (the side a person uses: where one sits on a
chair or sofa, the drawer fronts of a dresser, the screen of a monitor, the foot end of a bed),
+y = the side axis (to the left when looking along +x), z up. ``Cuboid.size_m`` of every object
is therefore ``(depth front-to-back, width side-to-side, height)`` and its ``yaw_rad`` is the
direction the front faces.

Every dimension is a normal ``Dim(mean, sd)`` truncated symmetrically at ``mean ± 2 sd`` (so the
sample mean equals ``mean``). A category has one or more *variants* (bed sizes by mattress
standard, dining vs coffee table, ...), each with its own dimensions, an optional support-surface
height (the latent surface of the thesis, Ch. 3.3: mattress top, table top, seat) and a weight.

Sources (facts and figures only):

* [MAT] mattress standards: US twin 39x75 in, full 54x75 in, queen 60x80 in, king 76x80 in;
  EU 90/140/160/180 x 200 cm (retail / ISPA size charts). Bed frame adds ~5-10 cm.
  Mattress-top height 18-25 in (0.45-0.65 m) for typical bed frames.
* [BIFMA] ANSI/BIFMA X5.1 and EN 1335 office chairs: seat height 0.40-0.52 m, seat depth
  0.38-0.47 m; dining chairs seat 0.45-0.47 m, back top ~0.85-0.95 m (Neufert, *Architects' Data*).
* [EN527] EN 527-1 / BIFMA G1 work desks: top height 0.72-0.76 m, depth 0.6-0.8 m.
* [NEU] Neufert, *Architects' Data*: dining tables 0.72-0.76 m high, 0.8-1.0 m wide, 0.6 m
  per place; coffee tables 0.40-0.46 m; sofas seat 0.40-0.45 m, depth 0.85-1.0 m;
  wardrobes/dressers 0.45-0.60 m deep; night stands level with the mattress top.
* [NKBA] NKBA kitchen/bath planning guidelines: counters 36 in (0.91 m) high, 24 in (0.61 m)
  deep; bathroom vanities 0.80-0.86 m; lavatory rim ~0.85 m (box height adds the faucet).
* [ADA] ADA 2010 Standards §604 / typical residential toilets: seat 15-17 in (0.38-0.43 m)
  residential, 17-19 in accessible; bowl+tank 27-30 in (0.69-0.76 m) deep, ~0.75 m tall.
* [TUB] standard alcove bathtub 60 x 30-32 in (1.52 x 0.76-0.81 m), 14-20 in (0.36-0.51 m) high.
* [DOOR] interior doors: US 80 in (2.03 m) high, 28-36 in (0.71-0.91 m) wide; EN 2.0-2.1 m.
* [SHELF] retail bookcases (e.g. IKEA Billy 0.80 x 0.28 x 2.02 m; low bookcases 0.8-1.1 m).
* [SCREEN] flat screens by diagonal, 16:9: monitors 21.5-27 in (0.48-0.60 m wide),
  TVs 32-55 in (0.71-1.22 m wide); stand depths 0.15-0.25 m.
* [PILLOW] standard bed pillow 20 x 26 in (0.51 x 0.66 m); throw pillows 16-20 in square.
* [SUNRGBD] mean full box sizes (depth x width x height, m) of the SUN RGB-D training
  annotations as tabulated by VoteNet (Qi et al., ICCV 2019, ``type_mean_size``): bed 2.11 x
  1.62 x 0.93, night_stand 0.50 x 0.63 x 0.68, dresser 0.53 x 1.00 x 1.17, bookshelf 0.40 x
  1.07 x 1.69, table 0.79 x 1.28 x 0.72, desk 0.70 x 1.35 x 0.74; and the annotated frames
  under ``../shared/data/sunrgbd`` (``cog-ros synth stats``): beds with headboards 1.40-1.97 m
  high, night stands 0.52 x 0.72 x 0.77, dressers 0.86-2.10 m high. Variants marked with it
  move the synthetic means towards these.
* [EST] author's estimate of typical retail dimensions (no standard exists: bins, lamps,
  cardboard boxes, vessel sinks).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cog_ros.core.errors import InputError

CATEGORIES = (
    'bathtub',
    'bed',
    'bookshelf',
    'box',
    'chair',
    'counter',
    'desk',
    'door',
    'dresser',
    'garbage_bin',
    'lamp',
    'monitor',
    'night_stand',
    'pillow',
    'sink',
    'sofa',
    'table',
    'tv',
    'toilet',
)
# Categories that stand on the floor; the others rest on a support surface (box: either).
SMALL_CATEGORIES = ('box', 'lamp', 'monitor', 'pillow', 'tv')
# Which large objects may carry each small category ('floor' = the room floor).
SUPPORTERS: dict[str, tuple[str, ...]] = {
    'pillow': ('bed', 'sofa'),
    'lamp': ('night_stand', 'desk', 'table', 'dresser'),
    'monitor': ('desk', 'table'),
    'tv': ('dresser', 'table', 'counter'),
    'box': ('floor', 'table', 'desk', 'dresser', 'bookshelf', 'counter', 'night_stand', 'bed'),
    'sink': ('counter',),
}


@dataclass(frozen=True, slots=True)
class Dim:
    """A length in metres: normal(mean, sd) truncated at mean ± 2 sd."""

    mean: float
    sd: float

    def sample(self, rng: np.random.Generator) -> float:
        return float(self.mean + self.sd * np.clip(rng.standard_normal(), -2.0, 2.0))


@dataclass(frozen=True, slots=True)
class Variant:
    """One style of a category: its full box extents, support height and relative frequency.

    ``support`` is the height of the main support surface above the object bottom (None when
    the variant has none, or when the surface is the top, ``support_is_top``).
    """

    name: str
    depth: Dim
    width: Dim
    height: Dim
    weight: float = 1.0
    support: Dim | None = None
    support_is_top: bool = False
    source: str = ''


@dataclass(frozen=True, slots=True)
class SampledSize:
    """A drawn variant: ``size_m`` = (depth, width, height); ``support_m`` above the bottom."""

    category: str
    variant: str
    size_m: tuple[float, float, float]
    support_m: float | None


def _v(name, d, w, h, weight=1.0, support=None, top=False, source='') -> Variant:
    return Variant(
        name,
        Dim(*d),
        Dim(*w),
        Dim(*h),
        weight,
        None if support is None else Dim(*support),
        top,
        source,
    )


# fmt: off
PRIORS: dict[str, tuple[Variant, ...]] = {
    'bed': (
        _v('single', (2.02, 0.03), (1.03, 0.04), (0.95, 0.10), 1.0, (0.52, 0.04), source='MAT'),
        _v('double', (2.04, 0.03), (1.45, 0.04), (1.00, 0.10), 1.0, (0.55, 0.04), source='MAT'),
        _v('queen', (2.12, 0.03), (1.60, 0.04), (1.05, 0.12), 1.2, (0.57, 0.04), source='MAT'),
        _v('king', (2.12, 0.03), (1.92, 0.05), (1.10, 0.12), 0.6, (0.58, 0.04), source='MAT'),
        _v('queen_tall_headboard', (2.18, 0.04), (1.68, 0.05), (1.45, 0.12), 0.8, (0.60, 0.04),
           source='MAT/SUNRGBD'),
        _v('king_tall_headboard', (2.22, 0.04), (1.98, 0.06), (1.55, 0.14), 0.5, (0.62, 0.04),
           source='MAT/SUNRGBD'),
    ),
    'chair': (
        _v('dining', (0.52, 0.03), (0.46, 0.03), (0.88, 0.04), 1.0, (0.46, 0.012),
           source='BIFMA/NEU'),
        _v('office', (0.62, 0.04), (0.62, 0.04), (1.00, 0.06), 1.0, (0.48, 0.025),
           source='BIFMA'),
        _v('armchair', (0.80, 0.05), (0.78, 0.05), (0.85, 0.05), 0.4, (0.43, 0.02),
           source='NEU'),
    ),
    'table': (
        _v('dining', (0.90, 0.06), (1.55, 0.15), (0.74, 0.012), 1.0, top=True, source='NEU'),
        _v('coffee', (0.60, 0.05), (1.10, 0.10), (0.44, 0.025), 0.6, top=True, source='NEU'),
        _v('side', (0.50, 0.04), (0.52, 0.05), (0.56, 0.04), 0.5, top=True, source='NEU'),
        _v('conference', (1.20, 0.08), (2.60, 0.25), (0.74, 0.012), 0.5, top=True,
           source='NEU'),
    ),
    'desk': (
        _v('office', (0.72, 0.05), (1.45, 0.12), (0.74, 0.012), 1.0, top=True, source='EN527'),
        _v('student', (0.60, 0.04), (1.00, 0.08), (0.74, 0.02), 0.8, top=True, source='EN527'),
    ),
    'dresser': (
        _v('chest', (0.52, 0.03), (1.05, 0.12), (0.95, 0.08), 1.0, top=True, source='NEU/SUNRGBD'),
        _v('tall', (0.54, 0.03), (0.90, 0.08), (1.35, 0.10), 0.9, top=True, source='NEU/SUNRGBD'),
        _v('wardrobe', (0.58, 0.03), (1.10, 0.12), (1.85, 0.12), 0.3, top=True,
           source='NEU/SUNRGBD'),
        _v('low', (0.48, 0.03), (1.40, 0.15), (0.75, 0.05), 0.5, top=True, source='NEU'),
    ),
    'night_stand': (
        _v('standard', (0.42, 0.03), (0.50, 0.04), (0.60, 0.04), 0.8, top=True, source='NEU'),
        _v('large', (0.50, 0.04), (0.66, 0.06), (0.72, 0.05), 1.2, top=True,
           source='NEU/SUNRGBD'),
    ),
    'bookshelf': (
        _v('low', (0.36, 0.03), (0.95, 0.10), (0.95, 0.08), 0.6, source='SHELF/SUNRGBD'),
        _v('tall', (0.38, 0.03), (1.00, 0.10), (1.85, 0.10), 1.4, source='SHELF/SUNRGBD'),
    ),
    'sofa': (
        _v('two_seat', (0.90, 0.04), (1.60, 0.10), (0.84, 0.04), 1.0, (0.43, 0.015),
           source='NEU'),
        _v('three_seat', (0.92, 0.04), (2.10, 0.12), (0.85, 0.04), 1.0, (0.43, 0.015),
           source='NEU'),
    ),
    'counter': (
        _v('kitchen', (0.63, 0.015), (2.00, 0.40), (0.91, 0.012), 1.0, top=True, source='NKBA'),
        _v('vanity', (0.55, 0.02), (1.00, 0.15), (0.84, 0.015), 0.6, top=True, source='NKBA'),
    ),
    'sink': (
        _v('pedestal', (0.46, 0.03), (0.56, 0.04), (0.92, 0.02), 1.0, source='NKBA'),
        _v('vessel', (0.38, 0.03), (0.44, 0.04), (0.17, 0.02), 0.8, source='EST'),
    ),
    'toilet': (
        _v('standard', (0.70, 0.025), (0.45, 0.02), (0.76, 0.03), 1.0, (0.40, 0.012),
           source='ADA'),
    ),
    'bathtub': (
        _v('alcove', (0.78, 0.025), (1.60, 0.06), (0.50, 0.03), 1.0, source='TUB'),
    ),
    'door': (
        _v('interior', (0.05, 0.008), (0.86, 0.05), (2.05, 0.025), 1.0, source='DOOR'),
    ),
    'garbage_bin': (
        _v('office', (0.28, 0.03), (0.28, 0.03), (0.34, 0.04), 1.0, source='EST'),
        _v('kitchen', (0.32, 0.03), (0.38, 0.03), (0.62, 0.05), 0.7, source='EST'),
    ),
    'lamp': (
        _v('table', (0.32, 0.04), (0.32, 0.04), (0.52, 0.07), 1.0, source='EST'),
        _v('desk', (0.20, 0.03), (0.16, 0.02), (0.40, 0.05), 0.6, source='EST'),
    ),
    'monitor': (
        _v('flat', (0.20, 0.025), (0.55, 0.04), (0.43, 0.04), 1.0, source='SCREEN'),
    ),
    'tv': (
        _v('flat', (0.23, 0.025), (0.98, 0.14), (0.63, 0.08), 1.0, source='SCREEN'),
    ),
    'box': (
        _v('cardboard', (0.34, 0.07), (0.44, 0.09), (0.30, 0.07), 1.0, source='EST'),
    ),
    'pillow': (
        _v('bed', (0.48, 0.03), (0.66, 0.04), (0.13, 0.02), 1.0, source='PILLOW'),
        _v('throw', (0.14, 0.02), (0.44, 0.03), (0.42, 0.03), 1.0, source='PILLOW'),
    ),
}
# fmt: on


def variants(category: str) -> tuple[Variant, ...]:
    """The variants of a SUN RGB-D category (raises InputError for an unknown one)."""
    try:
        return PRIORS[category]
    except KeyError:
        raise InputError(f'category: expected one of {sorted(PRIORS)}, got {category!r}') from None


def variant(category: str, name: str) -> Variant:
    """One named variant of a category."""
    for v in variants(category):
        if v.name == name:
            return v
    names = [v.name for v in variants(category)]
    raise InputError(f'{category} variant: expected one of {names}, got {name!r}')


def sample_size(
    category: str, rng: np.random.Generator, *, variant_name: str | None = None
) -> SampledSize:
    """Draw a variant (by weight, unless named) and its dimensions."""
    options = variants(category)
    if variant_name is None:
        weights = np.array([v.weight for v in options])
        chosen = options[int(rng.choice(len(options), p=weights / weights.sum()))]
    else:
        chosen = variant(category, variant_name)
    size = (chosen.depth.sample(rng), chosen.width.sample(rng), chosen.height.sample(rng))
    if chosen.support_is_top:
        support = size[2]
    elif chosen.support is not None:
        support = min(chosen.support.sample(rng), size[2] - 0.05)
    else:
        support = None
    return SampledSize(category, chosen.name, size, support)


def mean_size(category: str, variant_name: str) -> np.ndarray:
    """(3,) prior mean (depth, width, height) of a variant, metres."""
    v = variant(category, variant_name)
    return np.array([v.depth.mean, v.width.mean, v.height.mean])
