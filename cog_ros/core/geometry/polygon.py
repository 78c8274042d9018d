"""Convex polygon areas and intersections (Sutherland–Hodgman), batched over polygon pairs.

General convex polygons of any vertex count; the boxes' floor rectangles go through the
compiled :mod:`cog_ros.core.geometry.rectangle_overlap` (tested against this module).

Polygons are (K, 2) vertex arrays in order (either orientation); batches are (N, K, 2).
Batched results pad each polygon to a common vertex count by repeating its last vertex:
repeated vertices add zero-length edges, so areas and further clipping are unaffected.
"""

from __future__ import annotations

import numpy as np

from cog_ros.core.errors import InputError, ShapeError

# Vertices this close to a clipping line (relative to the pair's extent) count as on it, which
# keeps the inside run of a convex polygon contiguous despite rounding.
_ON_LINE_REL_TOL = 1e-12

__all__ = [
    'clip_convex_polygon',
    'clip_convex_polygons',
    'convex_intersection_area',
    'ensure_ccw',
    'polygon_area',
    'polygon_signed_area',
]


def _as_polygon_batch(name: str, polygons: np.ndarray) -> np.ndarray:
    array = np.asarray(polygons, dtype=np.float64)
    if array.ndim != 3 or array.shape[2] != 2 or array.shape[1] < 3:
        raise ShapeError(f'{name}: expected shape (N, K>=3, 2), got {array.shape}')
    if not np.all(np.isfinite(array)):
        raise InputError(f'{name}: expected finite vertex coordinates')
    return array


def polygon_signed_area(vertices: np.ndarray) -> np.ndarray | float:
    """Shoelace area of (..., K, 2) polygons: positive when counter-clockwise."""
    v = np.asarray(vertices, dtype=np.float64)
    if v.ndim < 2 or v.shape[-1] != 2:
        raise ShapeError(f'vertices: expected shape (..., K, 2), got {v.shape}')
    x, y = v[..., 0], v[..., 1]
    doubled = np.sum(x * np.roll(y, -1, axis=-1) - np.roll(x, -1, axis=-1) * y, axis=-1)
    return 0.5 * doubled


def polygon_area(vertices: np.ndarray) -> np.ndarray | float:
    """Unsigned area of (..., K, 2) polygons."""
    return np.abs(polygon_signed_area(vertices))


def ensure_ccw(vertices: np.ndarray) -> np.ndarray:
    """(..., K, 2) polygons with clockwise ones reversed (a copy)."""
    v = np.array(vertices, dtype=np.float64)
    clockwise = np.asarray(polygon_signed_area(v)) < 0
    v[clockwise] = v[clockwise][..., ::-1, :]
    return v


def _clip_by_half_plane(
    poly: np.ndarray, start: np.ndarray, end: np.ndarray, tol: np.ndarray
) -> np.ndarray:
    """One Sutherland–Hodgman step: keep the part of (N, K, 2) ``poly`` left of start→end."""
    edge = end - start
    rel = poly - start[:, None, :]
    dist = edge[:, None, 0] * rel[..., 1] - edge[:, None, 1] * rel[..., 0]
    inside = dist >= -tol[:, None]
    dist = np.where(inside, np.maximum(dist, 0.0), dist)
    nxt = np.roll(poly, -1, axis=1)
    dist_next = np.roll(dist, -1, axis=1)
    inside_next = np.roll(inside, -1, axis=1)
    crossing = inside != inside_next
    with np.errstate(divide='ignore', invalid='ignore'):
        t = np.where(crossing, dist / (dist - dist_next), 0.0)
    cut = poly + t[..., None] * (nxt - poly)
    # Per edge cur→next, in order: the crossing point (if any), then next (if inside).
    n, k = inside.shape
    candidates = np.stack([cut, nxt], axis=2).reshape(n, 2 * k, 2)
    valid = np.stack([crossing, inside_next], axis=2).reshape(n, 2 * k)
    count = valid.sum(axis=1)
    width = max(int(count.max(initial=0)), 1)
    order = np.argsort(~valid, axis=1, kind='stable')[:, :width]
    out = np.take_along_axis(candidates, order[..., None], axis=1)
    # Pad with the last kept vertex; an empty result collapses to the origin (zero area).
    last = np.take_along_axis(out, np.maximum(count - 1, 0)[:, None, None], axis=1)
    last[count == 0] = 0.0
    pad = np.arange(width)[None, :] >= count[:, None]
    return np.where(pad[..., None], last, out)


def _check_pair(subject: np.ndarray, clip: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    subject = _as_polygon_batch('subject', subject)
    clip = _as_polygon_batch('clip', clip)
    if subject.shape[0] != clip.shape[0]:
        raise ShapeError(
            f'expected as many clip polygons as subjects, got {clip.shape[0]} '
            f'vs {subject.shape[0]}'
        )
    return subject, clip


def _clip_centred(subject: np.ndarray, clip: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Clipped polygons around the clip polygons' centroids (smaller coordinates, less
    rounding), and those (N, 1, 2) centroids."""
    clip = ensure_ccw(clip)
    origin = clip.mean(axis=1, keepdims=True)
    poly, clip = subject - origin, clip - origin
    extent = np.maximum(np.abs(poly).max(axis=(1, 2)), np.abs(clip).max(axis=(1, 2)))
    area_tol = _ON_LINE_REL_TOL * extent**2
    degenerate = (np.abs(polygon_signed_area(clip)) <= area_tol) | (
        np.abs(polygon_signed_area(poly)) <= area_tol
    )
    clip_next = np.roll(clip, -1, axis=1)
    for j in range(clip.shape[1]):
        start, end = clip[:, j], clip_next[:, j]
        tol = _ON_LINE_REL_TOL * extent * np.hypot(*(end - start).T)
        poly = _clip_by_half_plane(poly, start, end, tol)
    poly[degenerate] = 0.0
    return poly, origin


def clip_convex_polygons(subject: np.ndarray, clip: np.ndarray) -> np.ndarray:
    """Intersections of convex polygon pairs.

    Args:
        subject: (N, Ks, 2) convex polygons.
        clip: (N, Kc, 2) convex polygons.

    Returns:
        (N, W, 2) intersection polygons in the subject's orientation, padded by repeating the
        last vertex; empty intersections are W copies of one point.
    """
    subject, clip = _check_pair(subject, clip)
    if subject.shape[0] == 0:
        return np.zeros((0, 1, 2))
    poly, origin = _clip_centred(subject, clip)
    return poly + origin


def convex_intersection_area(subject: np.ndarray, clip: np.ndarray) -> np.ndarray:
    """(N,) areas of the intersections of (N, Ks, 2) and (N, Kc, 2) convex polygons."""
    subject, clip = _check_pair(subject, clip)
    if subject.shape[0] == 0:
        return np.zeros(0)
    poly, _ = _clip_centred(subject, clip)
    return np.abs(polygon_signed_area(poly))


def clip_convex_polygon(subject: np.ndarray, clip: np.ndarray) -> np.ndarray:
    """Intersection of two convex (K, 2) polygons as an (M, 2) polygon without repeated
    vertices (M = 0 when they do not overlap with positive area)."""
    subject = np.asarray(subject, dtype=np.float64)
    clip = np.asarray(clip, dtype=np.float64)
    for name, poly in (('subject', subject), ('clip', clip)):
        if poly.ndim != 2:
            raise ShapeError(f'{name}: expected shape (K>=3, 2), got {poly.shape}')
    out = clip_convex_polygons(subject[None], clip[None])[0]
    keep = np.any(out != np.roll(out, 1, axis=0), axis=1)
    out = out[keep]
    if out.shape[0] < 3 or polygon_area(out) == 0.0:
        return np.zeros((0, 2))
    return out
