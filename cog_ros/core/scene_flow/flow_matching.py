"""Matching costs and visibility for the flow CRF and fusion (thesis §4.2.4): the census
transform, a CSAD-like cost (census Hamming distance + a weighted, truncated absolute grey
difference, bilinear in the second image, census of its nearest pixel) and a z-buffer occlusion
check. Numba-compiled (cached), plain arrays in and out."""

from __future__ import annotations

import numba as nb
import numpy as np

NEIGHBOURS = np.array([(-1, 0), (1, 0), (0, -1), (0, 1)], np.int64)  # above, below, left, right
OPPOSITE = np.array([1, 0, 3, 2], np.int64)  # the direction back


@nb.njit(cache=True)
def occluded_pixels(flow, disparity, margin_px):
    """(H, W) bool: pixels whose match p + flow(p) in the second image is also the match of a
    point nearer by more than ``margin_px`` of disparity (z-buffer of the forward-splatted
    disparities, each splatted to the (up to 2x2) pixels around its match)."""
    h, w = disparity.shape
    nearest = np.full((h, w), -np.inf, np.float32)
    for y in range(h):
        for x in range(w):
            d = disparity[y, x]
            tx, ty = x + flow[y, x, 0], y + flow[y, x, 1]
            if not (np.isfinite(d) and tx > -1.0 and tx < w and ty > -1.0 and ty < h):
                continue
            x0, y0 = int(np.floor(tx)), int(np.floor(ty))
            x1, y1 = int(np.ceil(tx)), int(np.ceil(ty))
            for yy in range(max(y0, 0), min(y1 + 1, h)):
                for xx in range(max(x0, 0), min(x1 + 1, w)):
                    nearest[yy, xx] = max(nearest[yy, xx], d)
    out = np.zeros((h, w), np.bool_)
    for y in range(h):
        for x in range(w):
            d = disparity[y, x]
            tx, ty = x + flow[y, x, 0], y + flow[y, x, 1]
            if not (np.isfinite(d) and tx >= 0.0 and tx <= w - 1 and ty >= 0.0 and ty <= h - 1):
                continue
            out[y, x] = nearest[int(ty + 0.5), int(tx + 0.5)] > d + margin_px
    return out


@nb.njit(cache=True)
def census_code(grey, y, x, radius):
    """The census code of pixel (y, x): one bit per window neighbour darker than the centre
    (borders replicated); ``radius`` <= 3 (48 bits)."""
    h, w = grey.shape
    centre = grey[y, x]
    code = np.uint64(0)
    for dy in range(-radius, radius + 1):
        yy = min(max(y + dy, 0), h - 1)
        for dx in range(-radius, radius + 1):
            if dy != 0 or dx != 0:
                xx = min(max(x + dx, 0), w - 1)
                code = (code << np.uint64(1)) | np.uint64(grey[yy, xx] < centre)
    return code


@nb.njit(cache=True)
def census_transform(grey, radius):
    """(H, W) uint64 :func:`census_code` of every pixel."""
    h, w = grey.shape
    out = np.zeros((h, w), np.uint64)
    for y in range(h):
        for x in range(w):
            out[y, x] = census_code(grey, y, x, radius)
    return out


@nb.njit(cache=True)
def popcount(v):
    """Number of set bits of a uint64."""
    v = v - ((v >> np.uint64(1)) & np.uint64(0x5555555555555555))
    v = (v & np.uint64(0x3333333333333333)) + ((v >> np.uint64(2)) & np.uint64(0x3333333333333333))
    v = (v + (v >> np.uint64(4))) & np.uint64(0x0F0F0F0F0F0F0F0F)
    return (v * np.uint64(0x0101010101010101)) >> np.uint64(56)


@nb.njit(cache=True)
def match_cost(code_0, grey_0, census_1, grey_1, tx, ty, weight, truncation):
    """Matching cost of a first-image pixel (census ``code_0``, grey ``grey_0``) with the point
    (tx, ty) of the second image; -1 when that point is outside it."""
    h, w = grey_1.shape
    if not (tx >= 0.0 and tx <= w - 1 and ty >= 0.0 and ty <= h - 1):
        return np.float32(-1.0)
    x0, y0 = min(int(tx), w - 2), min(int(ty), h - 2)
    ax, ay = tx - x0, ty - y0
    seen = (1 - ay) * ((1 - ax) * grey_1[y0, x0] + ax * grey_1[y0, x0 + 1]) + ay * (
        (1 - ax) * grey_1[y0 + 1, x0] + ax * grey_1[y0 + 1, x0 + 1]
    )
    code = census_1[int(ty + 0.5), int(tx + 0.5)]
    hamming = np.float32(popcount(code_0 ^ code))
    return hamming + weight * min(abs(grey_0 - seen), truncation)


@nb.njit(cache=True)
def pixel_costs(census_0, census_1, grey_0, grey_1, flow, weight, truncation):
    """(H, W) matching cost of every pixel's match along ``flow`` and (H, W) float32 1 where
    that match is inside the second image (0 outside or NaN flow)."""
    h, w = grey_0.shape
    cost = np.zeros((h, w), np.float32)
    inside = np.zeros((h, w), np.float32)
    for y in range(h):
        for x in range(w):
            c = match_cost(census_0[y, x], grey_0[y, x], census_1, grey_1, x + flow[y, x, 0],
                           y + flow[y, x, 1], weight, truncation)  # fmt: skip
            if c >= 0.0:
                cost[y, x] = c
                inside[y, x] = 1.0
    return cost, inside
