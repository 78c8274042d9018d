"""Second-stage context features of first-stage detections (thesis §3.2.3, §3.5.2).

For every first-stage box ``B_i`` (score ``z_i = w · φ``) of a frame, ``ψ_i`` describes how it
sits among the other categories' boxes and in the room:

1. a constant, ``z_i`` and ``z_i²`` (the thesis' "quadratic function of ``z_i``");
2. per category ``c`` (the model's category list, the box's own included): with ``i_c`` the
   highest-scoring box of ``c`` that overlaps ``B_i`` (another box than ``B_i``),
   ``S_m(i, i_c)``, ``S_m · z_{i_c}`` and ``S_m · z_i`` for ``m`` = 1, 2, 3 —
   ``S_1 = O / V(B_i)``, ``S_2 = O / V(B_{i_c})``, ``S_3`` = IoU; zeros when nothing of ``c``
   overlaps;
3. per category: ``z_i − z_{i_c}`` (0 when nothing of ``c`` overlaps) and ``z_i − max z_c``,
   the difference to the frame's best box of ``c`` (``missing_score_ssvm`` when ``c`` has
   none). The thesis lists one difference; the second lets the stage see that a box is not its
   own category's best in the frame, the cross-frame ranking error the first stage makes most;
4. a radial-basis expansion of ``D``, the horizontal distance from the box centre to the
   nearest wall of the room (centres 0..5 m every 0.5 m, σ 0.5 m);
5. ``|cos A|``, ``A`` the angle between the box heading and that wall, and a bit that is 1
   when the frame has no room estimate (4 and 5 are then 0).

Small objects (``top_down_categories``: lamps, pillows, monitors, TVs; thesis §3.3.2) are found
after the large boxes, on their support surfaces, so a large box's ψ ignores them (their
columns hold what a frame without them gives), and in a small box's ψ the top-down 2D overlap
of the floor rectangles (m², over footprint areas) replaces the 3D overlap in S1–S3: a lamp
on a table overlaps it by its whole footprint, not by a sliver of volume.

Everything here is a pure function of boxes and a room; :mod:`cog_ros.core.cog.cascade`
scores it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from cog_ros.core.config import param
from cog_ros.core.errors import InputError
from cog_ros.core.geometry.cuboid_overlap import (
    cuboid_overlap_volume_matrix,
    cuboid_volumes,
    footprint_areas,
    footprint_overlap_area_matrix,
)
from cog_ros.core.scene3d import Cuboid, RoomLayout


@dataclass(frozen=True, slots=True)
class ContextFeatureParams:
    """The fixed parts of ψ (module docstring); stored with a cascade model."""

    wall_rbf_step_m: float = param(0.5, 'spacing of the wall-distance RBF centres', (0.01, 5))
    wall_rbf_max_m: float = param(5.0, 'last wall-distance RBF centre', (0.0, 50))
    wall_rbf_sigma_m: float = param(0.5, 'width of the wall-distance RBFs', (0.01, 10))
    missing_score_ssvm: float = param(
        -2.0, 'z used for a category with no first-stage box in the frame', (-100, 0)
    )
    top_down_categories: tuple[str, ...] = param(
        (),
        'small-object categories: not context for the others, top-down 2D overlap in their '
        'own features',
    )

    def wall_centres_m(self) -> np.ndarray:
        count = math.floor(self.wall_rbf_max_m / self.wall_rbf_step_m + 1e-9) + 1
        return np.arange(count) * self.wall_rbf_step_m


def context_feature_dim(num_categories: int, params: ContextFeatureParams) -> int:
    """Length of ψ for ``num_categories`` categories."""
    return 3 + 11 * num_categories + len(params.wall_centres_m()) + 2


def wall_distance_and_cosine(
    centers_xy_m: np.ndarray, yaws_rad: np.ndarray, room: RoomLayout
) -> tuple[np.ndarray, np.ndarray]:
    """(N,) distances from box centres to the nearest edge of the room's floor polygon, and
    ``|cos|`` of the angle between each box heading and that edge."""
    poly = room.floor_polygon_xy_m
    start, end = poly, np.roll(poly, -1, axis=0)
    edge = end - start
    length2 = np.maximum(np.einsum('ij,ij->i', edge, edge), 1e-12)
    rel = centers_xy_m[:, None, :] - start[None, :, :]
    t = np.clip(np.einsum('nij,ij->ni', rel, edge) / length2, 0.0, 1.0)
    nearest = start[None] + t[..., None] * edge[None]
    distance = np.linalg.norm(centers_xy_m[:, None, :] - nearest, axis=2)
    which = distance.argmin(axis=1)
    rows = np.arange(len(centers_xy_m))
    direction = edge[which] / np.sqrt(length2[which])[:, None]
    heading = np.stack([np.cos(yaws_rad), np.sin(yaws_rad)], axis=1)
    cosine = np.abs(np.einsum('ij,ij->i', heading, direction))
    return distance[rows, which], cosine


def context_features(
    boxes: Sequence[Cuboid],
    categories: Sequence[str],
    room: RoomLayout | None,
    *,
    params: ContextFeatureParams = ContextFeatureParams(),
    rows: Sequence[int] | None = None,
) -> np.ndarray:
    """(N, :func:`context_feature_dim`) float64 ψ of every box (``Cuboid.score`` = raw
    first-stage S-SVM score), in input order; ``rows``: only those boxes' ψ (in that order),
    the others being context only.

    Raises:
        InputError: a box of a category not in ``categories``, or repeated categories.
    """
    categories = list(categories)
    if len(set(categories)) != len(categories):
        raise InputError(f'categories: expected distinct names, got {categories}')
    index = {c: k for k, c in enumerate(categories)}
    unknown = sorted({b.category for b in boxes} - set(index))
    if unknown:
        raise InputError(f'boxes of {unknown}: expected categories among {categories}')
    n, num_c = len(boxes), len(categories)
    picked = np.arange(n) if rows is None else np.asarray(rows, np.int64).reshape(-1)
    r = len(picked)
    out = np.zeros((r, context_feature_dim(num_c, params)))
    if r == 0:
        return out
    z = np.array([b.score for b in boxes], np.float64)
    cat = np.array([index[b.category] for b in boxes])
    small = np.array([b.category in params.top_down_categories for b in boxes], bool)
    mine_boxes = [boxes[i] for i in picked]
    overlap = cuboid_overlap_volume_matrix(mine_boxes, boxes)
    volume = cuboid_volumes(boxes)
    mine = np.broadcast_to(volume[picked, None], (r, n)).copy()
    theirs = np.broadcast_to(volume[None, :], (r, n)).copy()
    small_rows = small[picked]
    if small_rows.any():  # a small box's row: top-down overlaps with everything
        flat = [mine_boxes[k] for k in np.flatnonzero(small_rows)]
        overlap[small_rows] = footprint_overlap_area_matrix(flat, boxes)
        area = footprint_areas(boxes)
        mine[small_rows] = area[picked[small_rows], None]
        theirs[small_rows] = area[None, :]
    overlap[np.ix_(~small_rows, small)] = 0.0  # small boxes are no context for large ones
    overlap[np.arange(r), picked] = 0.0
    s1 = overlap / mine
    s2 = overlap / theirs
    s3 = overlap / (mine + theirs - overlap)

    zi = z[picked]
    out[:, 0], out[:, 1], out[:, 2] = 1.0, zi, zi * zi
    col = 3
    best_large = np.full(num_c, params.missing_score_ssvm)
    np.maximum.at(best_large, cat[~small], z[~small])
    best_all = best_large.copy()
    np.maximum.at(best_all, cat[small], z[small])
    best_in_frame = np.where(small_rows[:, None], best_all[None, :], best_large[None, :])
    at = np.arange(r)
    for c in range(num_c):
        candidates = np.where((overlap > 0) & (cat[None, :] == c), z[None, :], -np.inf)
        j = candidates.argmax(axis=1)
        has = np.isfinite(candidates[at, j])
        for s in (s1, s2, s3):
            value = np.where(has, s[at, j], 0.0)
            out[:, col] = value
            out[:, col + 1] = value * np.where(has, z[j], 0.0)
            out[:, col + 2] = value * zi
            col += 3
        out[:, col] = np.where(has, zi - z[j], 0.0)
        out[:, col + 1] = zi - best_in_frame[:, c]
        col += 2
    centres = params.wall_centres_m()
    if room is None:
        out[:, -1] = 1.0
    else:
        distance, cosine = wall_distance_and_cosine(
            np.array([b.center_m[:2] for b in mine_boxes]),
            np.array([b.yaw_rad for b in mine_boxes]),
            room,
        )
        gap = distance[:, None] - centres[None, :]
        rbf = np.exp(-(gap**2) / (2 * params.wall_rbf_sigma_m**2))
        out[:, col : col + len(centres)] = rbf
        out[:, col + len(centres)] = cosine
    assert col + len(centres) + 2 == out.shape[1]
    return out
