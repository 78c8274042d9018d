"""Compiled intersection areas of convex quadrilaterals and greedy NMS over them (numba).

The batched numpy clipping of :mod:`cog_ros.core.geometry.polygon` spends most of its time in
per-call array overhead when the batches are small (greedy NMS clips one kept box against a
few hundred others, a few hundred times per frame). These kernels clip one pair at a time
(Sutherland–Hodgman, at most 8 vertices) with the same result up to rounding, except that
pairs which only touch give exactly 0 (rounding leaves no sliver behind). Quadrilaterals
are (4, 2) vertex arrays, counter-clockwise (as ``_BoxArrays.corners_xy``: floor rectangles of
boxes with positive sizes). Compiled once per machine and cached on disk (``cache=True``).
"""

from __future__ import annotations

import numba
import numpy as np

_MAX_VERTICES = 8  # a convex quadrilateral clipped by another has at most 8 vertices
_SLIVER_REL = 1e-9  # intersections below this fraction of the smaller area are touching


@numba.njit(cache=True, nogil=True)
def quad_intersection_area(p, q):  # pragma: no cover
    """Area of the intersection of the counter-clockwise convex quadrilaterals ``p`` and ``q``
    ((4, 2) each; 0 when they are disjoint or only touch)."""
    xs = np.empty(_MAX_VERTICES + 1)
    ys = np.empty(_MAX_VERTICES + 1)
    out_x = np.empty(_MAX_VERTICES + 1)
    out_y = np.empty(_MAX_VERTICES + 1)
    n = 4
    for v in range(4):
        xs[v], ys[v] = p[v, 0], p[v, 1]
    for e in range(4):
        ax, ay = q[e, 0], q[e, 1]
        ex, ey = q[(e + 1) % 4, 0] - ax, q[(e + 1) % 4, 1] - ay
        m = 0
        for v in range(n):
            w = (v + 1) % n
            sx, sy, tx, ty = xs[v], ys[v], xs[w], ys[w]
            ds = ex * (sy - ay) - ey * (sx - ax)  # >= 0: left of the edge, inside
            dt = ex * (ty - ay) - ey * (tx - ax)
            if ds >= 0:
                out_x[m], out_y[m] = sx, sy
                m += 1
            if (ds >= 0) != (dt >= 0) and m <= _MAX_VERTICES:
                f = ds / (ds - dt)
                out_x[m], out_y[m] = sx + f * (tx - sx), sy + f * (ty - sy)
                m += 1
            if m > _MAX_VERTICES:  # only from rounding on a degenerate pair: drop extras
                m = _MAX_VERTICES
        n = m
        if n < 3:
            return 0.0
        for v in range(n):
            xs[v], ys[v] = out_x[v], out_y[v]
    doubled = 0.0
    for v in range(n):
        w = (v + 1) % n
        doubled += xs[v] * ys[w] - xs[w] * ys[v]
    # Boxes that only touch (adjacent windows on one lattice) leave a rounding sliver: no
    # overlap, exactly, since callers test ``overlap > 0``.
    if doubled <= _SLIVER_REL * min(_doubled_area(p), _doubled_area(q)):
        return 0.0
    return 0.5 * doubled


@numba.njit(cache=True, nogil=True, inline='always')
def _doubled_area(quad):  # pragma: no cover
    total = 0.0
    for v in range(4):
        w = (v + 1) % 4
        total += quad[v, 0] * quad[w, 1] - quad[w, 0] * quad[v, 1]
    return abs(total)


@numba.njit(cache=True, nogil=True)
def quad_pair_areas(corners_a, ia, corners_b, ib):  # pragma: no cover
    """(M,) intersection areas of the pairs ``(corners_a[ia[m]], corners_b[ib[m]])``."""
    out = np.empty(ia.shape[0])
    for m in range(ia.shape[0]):
        out[m] = quad_intersection_area(corners_a[ia[m]], corners_b[ib[m]])
    return out


@numba.njit(cache=True, nogil=True)
def greedy_nms_kernel(
    corners, z_min, z_max, volume, center_xy, radius, iou_threshold, limit
):  # pragma: no cover
    """Indices (at most ``limit``) greedy NMS keeps of boxes sorted by descending score: from
    the first down, keep a live box and kill every later one whose 3D IoU with it exceeds
    ``iou_threshold`` (overlap as ``cuboid_overlap``: floor-rectangle area × height overlap)."""
    n = volume.shape[0]
    alive = np.ones(n, np.bool_)
    kept = np.empty(min(max(limit, 0), n), np.int64)
    count = 0
    for best in range(n):
        if count >= kept.shape[0]:
            break
        if not alive[best]:
            continue
        kept[count] = best
        count += 1
        for other in range(best + 1, n):
            if not alive[other]:
                continue
            dz = min(z_max[best], z_max[other]) - max(z_min[best], z_min[other])
            if dz <= 0:
                continue
            dx = center_xy[best, 0] - center_xy[other, 0]
            dy = center_xy[best, 1] - center_xy[other, 1]
            reach = radius[best] + radius[other]
            if dx * dx + dy * dy >= reach * reach:
                continue
            overlap = quad_intersection_area(corners[best], corners[other]) * dz
            if overlap / (volume[best] + volume[other] - overlap) > iou_threshold:
                alive[other] = False
    return kept[:count]
