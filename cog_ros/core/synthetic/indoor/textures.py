"""Procedural textures: per-pixel albedo of a :class:`Material` at ray hit points.

Inputs per hit point: ``local`` (N, 3) coordinates in the part's frame (metres, part centre at
the origin), ``uv`` (N, 2) metric coordinates on the hit face and ``uv01`` (N, 2) the same
normalised to [0, 1] over the face. All patterns are deterministic functions of these and of
``material.seed`` (integer hashing, no global state). Patterns are chosen to have real edges
(planks, grout, grain, stripes, drawer seams come from geometry) so image gradients carry
information, as the COG descriptor needs.
"""

from __future__ import annotations

import numpy as np

from cog_ros.core.synthetic.indoor.materials import Material

_PRIMES = (np.uint32(73856093), np.uint32(19349663), np.uint32(83492791))


def hash01(ix: np.ndarray, iy: np.ndarray, seed: int) -> np.ndarray:
    """Deterministic pseudo-random floats in [0, 1) for integer lattice points."""
    h = (
        (ix.astype(np.int64).astype(np.uint32) * _PRIMES[0])
        ^ (iy.astype(np.int64).astype(np.uint32) * _PRIMES[1])
        ^ np.uint32(seed & 0xFFFFFFFF)
    )
    h ^= h >> np.uint32(13)
    h *= np.uint32(0x5BD1E995)
    h ^= h >> np.uint32(15)
    h *= np.uint32(0x27D4EB2D)
    h ^= h >> np.uint32(16)
    return h.astype(np.float64) / 4294967296.0


def value_noise(u: np.ndarray, v: np.ndarray, seed: int) -> np.ndarray:
    """Smooth noise in [0, 1) with unit lattice spacing (bilinear, smoothstep weights)."""
    iu, iv = np.floor(u), np.floor(v)
    fu, fv = u - iu, v - iv
    fu, fv = fu * fu * (3 - 2 * fu), fv * fv * (3 - 2 * fv)
    a, b = hash01(iu, iv, seed), hash01(iu + 1, iv, seed)
    c, d = hash01(iu, iv + 1, seed), hash01(iu + 1, iv + 1, seed)
    return (a * (1 - fu) + b * fu) * (1 - fv) + (c * (1 - fu) + d * fu) * fv


def fbm(u: np.ndarray, v: np.ndarray, seed: int, octaves: int = 3) -> np.ndarray:
    """Fractal sum of value noise, roughly in [0, 1)."""
    total = np.zeros_like(u, dtype=np.float64)
    amp, norm = 1.0, 0.0
    for k in range(octaves):
        total += amp * value_noise(u * 2**k, v * 2**k, seed + 7919 * k)
        norm += amp
        amp *= 0.5
    return total / norm


def _mix(c1, c2, t: np.ndarray) -> np.ndarray:
    c1, c2 = np.asarray(c1, dtype=np.float64), np.asarray(c2, dtype=np.float64)
    return c1 + (c2 - c1) * t[:, None]


def _lines(coord: np.ndarray, period: float, width: float) -> np.ndarray:
    """1 on lines of ``width`` every ``period`` (grout, seams), else 0."""
    f = np.mod(coord, period)
    return ((f < width) | (f > period - 1e-9)).astype(np.float64)


def _wood(m: Material, local: np.ndarray, size: np.ndarray) -> np.ndarray:
    axis = np.argmax(size[:, :2], axis=1)  # grain runs along the longer horizontal axis
    rows = np.arange(len(local))
    along = local[rows, axis]
    across = local[rows, 1 - axis] + local[:, 2] * 0.7
    warp = fbm(along / 0.25, across / 0.05, m.seed) * 3.0
    rings = 0.5 + 0.5 * np.sin(2 * np.pi * (across / m.scale_m + warp))
    t = np.clip(rings**3 * 0.8 + 0.2 * fbm(along / 0.02, across / 0.003, m.seed + 1), 0, 1)
    return _mix(m.colour, m.colour2, t)


def _plank(m: Material, uv: np.ndarray) -> np.ndarray:
    width = m.scale_m
    length = width * 8
    row = np.floor(uv[:, 0] / width)
    offset = hash01(row, row * 0 + 3, m.seed) * length
    col = np.floor((uv[:, 1] + offset) / length)
    tint = 0.8 + 0.4 * hash01(row, col, m.seed + 11)
    grain = 0.5 + 0.5 * np.sin(
        2 * np.pi * (uv[:, 0] / 0.006 + 2.5 * fbm(uv[:, 1] / 0.3, uv[:, 0] / 0.02, m.seed + 5))
    )
    base = _mix(m.colour, np.asarray(m.colour) * 0.75, grain**2) * tint[:, None]
    seam = np.maximum(_lines(uv[:, 0], width, 0.003), _lines(uv[:, 1] + offset, length, 0.003))
    return base * (1 - seam[:, None]) + seam[:, None] * np.asarray(m.colour2)


def _tile(m: Material, uv: np.ndarray) -> np.ndarray:
    s = m.scale_m
    grout = np.maximum(_lines(uv[:, 0], s, 0.004), _lines(uv[:, 1], s, 0.004))
    tint = 0.93 + 0.14 * hash01(np.floor(uv[:, 0] / s), np.floor(uv[:, 1] / s), m.seed)
    tiles = np.asarray(m.colour)[None, :] * tint[:, None]
    return tiles * (1 - grout[:, None]) + grout[:, None] * np.asarray(m.colour2)


def _fabric(m: Material, uv: np.ndarray) -> np.ndarray:
    weave = 0.9 + 0.1 * hash01(np.floor(uv[:, 0] / 0.003), np.floor(uv[:, 1] / 0.003), m.seed)
    if m.scale_m > 0.02:  # stripes or checks
        sx = np.mod(np.floor(uv[:, 0] / m.scale_m), 2)
        sy = np.mod(np.floor(uv[:, 1] / m.scale_m), 2) if m.seed % 2 else np.zeros(len(uv))
        t = np.clip(sx * 0.7 + sy * 0.5, 0, 1)
    else:
        t = 0.15 * fbm(uv[:, 0] / 0.1, uv[:, 1] / 0.1, m.seed)
    return _mix(m.colour, m.colour2, t) * weave[:, None]


def _poster(m: Material, uv01: np.ndarray) -> np.ndarray:
    """A picture: a frame-coloured margin, then random coloured rectangles."""
    rng = np.random.default_rng(m.seed)
    out = np.tile(np.asarray(m.colour2, dtype=np.float64), (len(uv01), 1))
    palette = rng.uniform(0.02, 0.85, size=(6, 3))
    for k in range(int(rng.integers(3, 9))):
        x0, y0 = rng.uniform(0.05, 0.8, size=2)
        x1, y1 = x0 + rng.uniform(0.1, 0.5), y0 + rng.uniform(0.1, 0.5)
        inside = (uv01[:, 0] > x0) & (uv01[:, 0] < x1) & (uv01[:, 1] > y0) & (uv01[:, 1] < y1)
        out[inside] = palette[k % len(palette)]
    border = np.minimum.reduce([uv01[:, 0], 1 - uv01[:, 0], uv01[:, 1], 1 - uv01[:, 1]])
    out[border < 0.04] = np.asarray(m.colour)
    return out


def albedo(
    m: Material, local: np.ndarray, uv: np.ndarray, uv01: np.ndarray, part_size: np.ndarray
) -> np.ndarray:
    """(N, 3) linear albedo (or emitted colour for emissive kinds) at N hit points.

    ``part_size`` (N, 3) is the size of the part each point lies on.
    """
    n = len(local)
    flat = np.tile(np.asarray(m.colour, dtype=np.float64), (n, 1))
    kind = m.kind
    if kind == 'wood':
        return _wood(m, local, part_size)
    if kind == 'plank':
        return _plank(m, uv)
    if kind == 'tile':
        return _tile(m, uv)
    if kind == 'fabric':
        return _fabric(m, uv)
    if kind in ('poster', 'display'):
        return _poster(m, uv01)
    if kind == 'carpet':
        speckle = hash01(np.floor(uv[:, 0] / 0.004), np.floor(uv[:, 1] / 0.004), m.seed)
        return flat * (0.8 + 0.3 * speckle + 0.2 * fbm(uv[:, 0], uv[:, 1], m.seed + 1))[:, None]
    if kind == 'metal':
        streak = fbm(uv[:, 0] / 0.002, uv[:, 1] / 0.2, m.seed, 2)
        return flat * (0.9 + 0.2 * streak)[:, None]
    if kind in ('paint', 'leather', 'paper'):
        scale = {'paint': 0.5, 'leather': 0.03, 'paper': 0.08}[kind]
        amount = {'paint': 0.06, 'leather': 0.25, 'paper': 0.2}[kind]
        t = fbm(uv[:, 0] / scale, uv[:, 1] / scale, m.seed)
        return flat * (1 - amount / 2 + amount * t)[:, None]
    if kind == 'glass':  # a bright sky/garden gradient seen through a window
        return _mix(m.colour, m.colour2, np.clip(1.0 - uv01[:, 1], 0, 1) * 0.6)
    return flat
