"""Surface materials of the synthetic indoor scenes: how a part looks to the RGB and IR cameras.

A :class:`Material` names a procedural texture (``kind``, evaluated by ``textures.py``) with its
colours (linear reflectance in [0, 1]), pattern scale and seed, plus the two numbers the sensor
model needs: ``specular`` (Blinn-Phong strength) and ``ir`` (near-infrared reflectance factor:
small for black or glossy surfaces, 0 for glass, where active depth sensors return nothing).
The factories below draw materials from small palettes of plausible indoor colours.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

KINDS = (
    'paint',
    'wood',
    'plank',
    'tile',
    'carpet',
    'fabric',
    'leather',
    'metal',
    'plastic',
    'ceramic',
    'screen',
    'display',
    'paper',
    'poster',
    'glass',
    'emissive',
)
# Kinds that emit light (shaded as their own colour, not lit).
EMISSIVE_KINDS = ('display', 'emissive', 'glass')

Colour = tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class Material:
    """A procedural surface (see module docstring); colours are linear RGB reflectances."""

    kind: str
    colour: Colour
    colour2: Colour = (0.0, 0.0, 0.0)
    scale_m: float = 0.1
    seed: int = 0
    specular: float = 0.0
    ir: float = 1.0

    def __post_init__(self) -> None:
        assert self.kind in KINDS, self.kind


def srgb_to_linear(rgb: tuple[float, float, float]) -> Colour:
    """sRGB 0-255 triple -> linear reflectance."""
    c = np.asarray(rgb, dtype=np.float64) / 255.0
    lin = np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
    return (float(lin[0]), float(lin[1]), float(lin[2]))


# sRGB palettes (approximate colours of common finishes).
_WALL_PAINT = (
    (238, 234, 224),
    (226, 220, 205),
    (214, 222, 228),
    (235, 228, 212),
    (200, 210, 196),
    (232, 214, 200),
    (190, 200, 214),
    (245, 245, 240),
    (222, 205, 170),
    (176, 190, 180),
)
_TRIM_PAINT = ((250, 250, 246), (236, 232, 224), (120, 96, 72), (60, 58, 56))
_WOOD = (
    (160, 110, 70),
    (120, 78, 48),
    (196, 152, 104),
    (90, 60, 40),
    (210, 180, 140),
    (140, 100, 64),
    (70, 46, 32),
    (182, 132, 86),
)
_FABRIC = (
    (120, 40, 40),
    (40, 60, 110),
    (90, 110, 80),
    (180, 170, 150),
    (70, 70, 75),
    (200, 190, 175),
    (150, 120, 90),
    (60, 90, 110),
    (210, 210, 215),
    (130, 80, 110),
    (30, 30, 34),
    (225, 210, 180),
)
_BEDDING = (
    (245, 245, 248),
    (230, 225, 215),
    (190, 205, 225),
    (220, 200, 200),
    (170, 185, 160),
    (250, 240, 220),
    (120, 130, 150),
)
_PLASTIC = (
    (240, 240, 240),
    (30, 30, 32),
    (70, 72, 78),
    (180, 180, 184),
    (200, 60, 50),
    (50, 90, 160),
    (220, 200, 60),
)
_METAL = ((170, 172, 176), (120, 122, 126), (200, 200, 204), (60, 60, 64))
_TILE = (
    (235, 235, 230),
    (200, 200, 196),
    (180, 190, 200),
    (150, 140, 130),
    (90, 90, 95),
    (220, 210, 190),
)
_CARPET = (
    (120, 110, 100),
    (80, 90, 110),
    (150, 140, 120),
    (100, 60, 60),
    (70, 80, 70),
    (180, 170, 160),
)
_POSTER = (
    (200, 40, 40),
    (240, 200, 40),
    (40, 80, 180),
    (30, 30, 30),
    (240, 240, 240),
    (60, 150, 80),
    (230, 120, 40),
    (130, 60, 160),
)


def _pick(rng: np.random.Generator, palette, jitter: float = 0.06) -> Colour:
    base = np.asarray(palette[int(rng.integers(len(palette)))], dtype=np.float64)
    rgb = np.clip(base * (1.0 + jitter * rng.standard_normal(3)), 0.0, 255.0)
    return srgb_to_linear(tuple(rgb))


def _darker(colour: Colour, factor: float) -> Colour:
    return (colour[0] * factor, colour[1] * factor, colour[2] * factor)


def _seed(rng: np.random.Generator) -> int:
    return int(rng.integers(1, 2**31 - 1))


def paint(rng: np.random.Generator, *, trim: bool = False) -> Material:
    colour = _pick(rng, _TRIM_PAINT if trim else _WALL_PAINT, 0.03)
    return Material('paint', colour, _darker(colour, 0.9), 0.6, _seed(rng), 0.05)


def wood(rng: np.random.Generator) -> Material:
    colour = _pick(rng, _WOOD)
    return Material(
        'wood',
        colour,
        _darker(colour, rng.uniform(0.55, 0.8)),
        rng.uniform(0.004, 0.012),
        _seed(rng),
        rng.uniform(0.05, 0.3),
    )


def plank_floor(rng: np.random.Generator) -> Material:
    colour = _pick(rng, _WOOD)
    return Material(
        'plank', colour, _darker(colour, 0.45), rng.uniform(0.09, 0.2), _seed(rng), 0.15
    )


def tile(rng: np.random.Generator, *, size_m: float | None = None) -> Material:
    colour = _pick(rng, _TILE, 0.03)
    grout = _darker(colour, rng.uniform(0.45, 0.7))
    size = size_m if size_m is not None else float(rng.choice([0.1, 0.15, 0.2, 0.3, 0.45, 0.6]))
    return Material('tile', colour, grout, size, _seed(rng), 0.25)


def carpet(rng: np.random.Generator) -> Material:
    colour = _pick(rng, _CARPET)
    return Material('carpet', colour, _darker(colour, 0.8), 0.004, _seed(rng), 0.0)


def fabric(rng: np.random.Generator, *, bedding: bool = False) -> Material:
    colour = _pick(rng, _BEDDING if bedding else _FABRIC)
    second = _pick(rng, _BEDDING if bedding else _FABRIC)
    # scale_m > 0.02: striped/checked pattern of that period; small: plain weave.
    scale = float(rng.choice([0.004, 0.004, 0.03, 0.06, 0.12]))
    ir = 0.35 if max(colour) < 0.03 else 1.0
    return Material('fabric', colour, second, scale, _seed(rng), 0.0, ir)


def leather(rng: np.random.Generator) -> Material:
    colour = _pick(rng, ((40, 30, 26), (90, 56, 36), (20, 20, 22), (150, 110, 80)))
    ir = 0.3 if max(colour) < 0.03 else 0.8
    return Material('leather', colour, _darker(colour, 0.8), 0.05, _seed(rng), 0.35, ir)


def metal(rng: np.random.Generator) -> Material:
    colour = _pick(rng, _METAL, 0.03)
    return Material('metal', colour, _darker(colour, 0.85), 0.002, _seed(rng), 0.7, 0.6)


def plastic(rng: np.random.Generator) -> Material:
    colour = _pick(rng, _PLASTIC, 0.03)
    ir = 0.4 if max(colour) < 0.03 else 1.0
    return Material('plastic', colour, _darker(colour, 0.9), 0.05, _seed(rng), 0.3, ir)


def ceramic(rng: np.random.Generator) -> Material:
    colour = _pick(rng, ((246, 246, 244), (238, 236, 230), (230, 232, 236)), 0.01)
    return Material('ceramic', colour, _darker(colour, 0.9), 0.05, _seed(rng), 0.8, 0.9)


def screen(rng: np.random.Generator) -> Material:
    colour = srgb_to_linear((rng.uniform(8, 22),) * 3)
    return Material('screen', colour, colour, 0.05, _seed(rng), 0.9, 0.15)


def display(rng: np.random.Generator) -> Material:
    """A switched-on screen showing a picture (emissive, glossy, weak IR return)."""
    return Material(
        'display', _pick(rng, _POSTER), _pick(rng, _WALL_PAINT), 0.0, _seed(rng), 0.9, 0.5
    )


def cardboard(rng: np.random.Generator) -> Material:
    colour = _pick(rng, ((190, 150, 100), (170, 130, 86), (205, 170, 120), (230, 230, 225)))
    return Material('paper', colour, _darker(colour, 0.75), 0.05, _seed(rng), 0.0)


def poster(rng: np.random.Generator) -> Material:
    return Material('poster', _pick(rng, _POSTER), _pick(rng, _POSTER), 0.0, _seed(rng), 0.1)


def glass(rng: np.random.Generator) -> Material:
    sky = _pick(rng, ((170, 200, 230), (200, 215, 230), (230, 235, 240), (140, 170, 120)))
    return Material('glass', sky, _darker(sky, 0.7), 0.0, _seed(rng), 0.0, 0.0)


def emissive() -> Material:
    return Material('emissive', (1.0, 0.98, 0.92), (1.0, 1.0, 1.0), 0.0, 0, 0.0)


def solid(
    kind: str, colour_srgb: tuple[float, float, float], *, specular: float = 0.0, ir: float = 1.0
) -> Material:
    """A plain material of a fixed sRGB colour (handles, feet, tape)."""
    return Material(
        kind, srgb_to_linear(colour_srgb), srgb_to_linear(colour_srgb), 0.05, 1, specular, ir
    )
