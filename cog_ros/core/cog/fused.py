"""Compiled per-point loops of the sliding-window features (numba; one pass, no temporaries).

The numpy formulation (``bincount`` per channel, boolean masks, dtype casts) visits every point
about fifteen times per (yaw, size) grid; these kernels visit it once and write straight into
the per-cell sums. They compute exactly the quantities documented in
:mod:`cog_ros.core.cog.binning` and :mod:`cog_ros.core.cog.cell_volume`, in float64, with the
same formulas (so cell assignment matches the numpy reference path bit for bit; sums may differ
in the last ulp because they are added in another order). Compiled once per machine and cached
on disk (``cache=True``).
"""

from __future__ import annotations

import math

import numba
import numpy as np

_SECTOR_RAD = math.pi / 4
_COG_BINS = 9
_COG_BIN_RAD = math.pi / _COG_BINS
_NORMAL_BINS = 25
_T_MAX = float(np.nextafter(_COG_BINS, 0))


@numba.njit(cache=True, nogil=True)
def yaw_frame_bins(points_m, cog_terms, magnitude, band, azimuth_rad, yaw_rad):  # pragma: no cover
    """Yaw-frame coordinates (3, N), normal bins, lower COG bins and the two COG weights."""
    n = points_m.shape[0]
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    q = np.empty((3, n))
    normal_bin = np.empty(n, np.int64)
    cog_low = np.empty(n, np.int64)
    w_low = np.empty(n)
    w_high = np.empty(n)
    for p in range(n):
        x, y = points_m[p, 0], points_m[p, 1]
        q[0, p] = c * x + s * y
        q[1, p] = c * y - s * x
        q[2, p] = points_m[p, 2]
        if band[p] == 0:
            normal_bin[p] = 0
        else:
            local = np.float64(azimuth_rad[p]) - yaw_rad
            sector = np.int64(math.floor(local / _SECTOR_RAD + 0.5)) % 8
            normal_bin[p] = 1 + 8 * (np.int64(band[p]) - 1) + sector
        t0, t1, t2 = (
            np.float64(cog_terms[p, 0]),
            np.float64(cog_terms[p, 1]),
            np.float64(cog_terms[p, 2]),
        )
        cross_side = -s * t0 + c * t1
        alpha = math.atan2(-cross_side, t2) % math.pi
        t = min(alpha / _COG_BIN_RAD, _T_MAX)
        low = math.floor(t)
        frac = t - low
        m = np.float64(magnitude[p])
        cog_low[p] = np.int64(low) % _COG_BINS
        w_low[p] = m * (1.0 - frac)
        w_high[p] = m * frac
    return q, normal_bin, cog_low, w_low, w_high


@numba.njit(cache=True, nogil=True)
def slab_extent(q, z_low, z_high):  # pragma: no cover
    """(min x, min y, max x, max y, count) of the points with ``z_low <= z < z_high``."""
    lo_x = lo_y = math.inf
    hi_x = hi_y = -math.inf
    count = 0
    for p in range(q.shape[1]):
        z = q[2, p]
        if z >= z_low and z < z_high:
            x, y = q[0, p], q[1, p]
            lo_x, hi_x = min(lo_x, x), max(hi_x, x)
            lo_y, hi_y = min(lo_y, y), max(hi_y, y)
            count += 1
    return lo_x, lo_y, hi_x, hi_y, count


@numba.njit(cache=True, nogil=True)
def accumulate_cells(
    q, normal_bin, cog_low, w_low, w_high, origin, cell, nx, ny, nz
):  # pragma: no cover
    """Raw per-cell sums: counts (X, Y, Z), normal counts (X, Y, Z, 25), COG (X, Y, Z, 9) of
    the points whose cell ``floor((q - origin) / cell)`` lies in the grid."""
    counts = np.zeros((nx, ny, nz))
    normals = np.zeros((nx, ny, nz, _NORMAL_BINS))
    cog = np.zeros((nx, ny, nz, _COG_BINS))
    for p in range(q.shape[1]):
        k = math.floor((q[2, p] - origin[2]) / cell[2])
        if k < 0 or k >= nz:
            continue
        i = math.floor((q[0, p] - origin[0]) / cell[0])
        if i < 0 or i >= nx:
            continue
        j = math.floor((q[1, p] - origin[1]) / cell[1])
        if j < 0 or j >= ny:
            continue
        counts[i, j, k] += 1.0
        normals[i, j, k, normal_bin[p]] += 1.0
        low = cog_low[p]
        cog[i, j, k, low] += w_low[p]
        cog[i, j, k, (low + 1) % _COG_BINS] += w_high[p]
    return counts, normals, cog


@numba.njit(cache=True, nogil=True)
def finish_cells(
    counts, normals, cog, area_px, point_weight, min_area_px, cog_eps
):  # pragma: no cover
    """(X, Y, Z, 35) float32 cell blocks, as ``assemble_cell_features`` (density and normal
    histogram per silhouette area, COG normalised per cell)."""
    nx, ny, nz = counts.shape
    out = np.empty((nx, ny, nz, 1 + _NORMAL_BINS + _COG_BINS), np.float32)
    for i in range(nx):
        for j in range(ny):
            for k in range(nz):
                scale = point_weight / max(area_px[i, j, k], min_area_px)
                out[i, j, k, 0] = counts[i, j, k] * scale
                for b in range(_NORMAL_BINS):
                    out[i, j, k, 1 + b] = normals[i, j, k, b] * scale
                total = 0.0
                for b in range(_COG_BINS):
                    total += cog[i, j, k, b] * cog[i, j, k, b]
                norm = math.sqrt(total + cog_eps)
                for b in range(_COG_BINS):
                    out[i, j, k, 1 + _NORMAL_BINS + b] = cog[i, j, k, b] / norm
    return out


@numba.njit(cache=True, nogil=True, inline='always')
def _quad(px, a0, a1, a2, b0, b1, b2, c0, c1, c2, d0, d1, d2):  # pragma: no cover
    """Half the |cross product| of the diagonals (node a -> node b) and (node c -> node d)."""
    ux = px[b0, b1, b2, 0] - px[a0, a1, a2, 0]
    uy = px[b0, b1, b2, 1] - px[a0, a1, a2, 1]
    vx = px[d0, d1, d2, 0] - px[c0, c1, c2, 0]
    vy = px[d0, d1, d2, 1] - px[c0, c1, c2, 1]
    return 0.5 * abs(ux * vy - uy * vx)


@numba.njit(cache=True, nogil=True)
def cell_silhouette_areas(
    lower, cell, nx, ny, nz, yaw_rad, r, fx, fy, cx, cy, near_m
):  # pragma: no cover
    """(X, Y, Z) image areas (px²) of the cells of one yaw-frame grid, as
    :func:`cog_ros.core.cog.binning.grid_cell_areas` documents (camera-facing faces summed)."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    px = np.empty((nx + 1, ny + 1, nz + 1, 2))
    for a in range(nx + 1):
        q0 = lower[0] + cell[0] * a
        for b in range(ny + 1):
            q1 = lower[1] + cell[1] * b
            x_up, y_up = q0 * c - q1 * s, q0 * s + q1 * c
            for k in range(nz + 1):
                z_up = lower[2] + cell[2] * k
                ox = x_up * r[0, 0] + y_up * r[1, 0] + z_up * r[2, 0]
                oy = x_up * r[0, 1] + y_up * r[1, 1] + z_up * r[2, 1]
                oz = max(x_up * r[0, 2] + y_up * r[1, 2] + z_up * r[2, 2], near_m)
                px[a, b, k, 0] = fx * ox / oz + cx
                px[a, b, k, 1] = fy * oy / oz + cy
    area = np.zeros((nx, ny, nz))
    for i in range(nx):
        show_i = (lower[0] + cell[0] * i > 0, lower[0] + cell[0] * (i + 1) < 0)
        for j in range(ny):
            show_j = (lower[1] + cell[1] * j > 0, lower[1] + cell[1] * (j + 1) < 0)
            for k in range(nz):
                show_k = (lower[2] + cell[2] * k > 0, lower[2] + cell[2] * (k + 1) < 0)
                total = 0.0
                for side in range(2):
                    if show_i[side]:
                        f = i + side
                        total += _quad(px, f, j, k, f, j + 1, k + 1, f, j + 1, k, f, j, k + 1)
                    if show_j[side]:
                        f = j + side
                        total += _quad(px, i, f, k, i + 1, f, k + 1, i + 1, f, k, i, f, k + 1)
                    if show_k[side]:
                        f = k + side
                        total += _quad(px, i, j, f, i + 1, j + 1, f, i, j + 1, f, i + 1, j, f)
                area[i, j, k] = total
    return area


@numba.njit(cache=True, nogil=True)
def box_quad_overlap_areas(lo, hi, quad):  # pragma: no cover
    """(M,) areas of the intersection of M axis-aligned rectangles ``[lo[m], hi[m]]`` (M, 2)
    with one convex quadrilateral ``quad`` (4, 2), counter-clockwise (Sutherland-Hodgman)."""
    m = lo.shape[0]
    out = np.zeros(m)
    buf_a = np.empty((12, 2))
    buf_b = np.empty((12, 2))
    for w in range(m):
        count = 4
        for v in range(4):
            buf_a[v, 0], buf_a[v, 1] = quad[v, 0], quad[v, 1]
        src, dst = buf_a, buf_b
        for edge in range(4):  # keep x >= lo, x <= hi, y >= lo, y <= hi
            axis = edge // 2
            sign = 1.0 if edge % 2 == 0 else -1.0
            bound = lo[w, axis] if edge % 2 == 0 else hi[w, axis]
            n_out = 0
            for v in range(count):
                p0, p1 = src[v], src[(v + 1) % count]
                d0 = sign * (p0[axis] - bound)
                d1 = sign * (p1[axis] - bound)
                if d0 >= 0:
                    dst[n_out, 0], dst[n_out, 1] = p0[0], p0[1]
                    n_out += 1
                if (d0 >= 0) != (d1 >= 0):
                    t = d0 / (d0 - d1)
                    dst[n_out, 0] = p0[0] + t * (p1[0] - p0[0])
                    dst[n_out, 1] = p0[1] + t * (p1[1] - p0[1])
                    n_out += 1
            count = n_out
            src, dst = dst, src
            if count == 0:
                break
        area = 0.0
        for v in range(count):
            a, b = src[v], src[(v + 1) % count]
            area += a[0] * b[1] - a[1] * b[0]
        out[w] = 0.5 * abs(area)
    return out


@numba.njit(cache=True, nogil=True)
def window_sums(table, mx, my):  # pragma: no cover
    """(mx, my) float64 ``sum_{a,b} table[i+a, j+b, a, b]`` over the (h, n) cell columns of every
    window start (i, j) of a grid's (X, Y, h, n) per-cell score table, added in the order
    a-major, b-minor (the order of the numpy formulation, so the sums are identical)."""
    h, n = table.shape[2], table.shape[3]
    out = np.zeros((mx, my))
    for i in range(mx):
        for j in range(my):
            total = 0.0
            for a in range(h):
                for b in range(n):
                    total += np.float64(table[i + a, j + b, a, b])
            out[i, j] = total
    return out
