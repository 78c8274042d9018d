"""Loss-augmented inference of one frame's training examples over every sliding window.

The label space of an example is the ground truth, every window of the category's (yaw, size)
grids — standing on the floor, or on the support surfaces of the frame's large boxes for a
small-object category (:mod:`cog_ros.core.cog.support`) — and the *empty* output (no
detection, φ = 0):

* positive example (one per ground-truth instance ``B_i`` of the category in the frame, as in
  thesis Eq. 3.1): Δ(B_i, window) is Eq. 3.2 and Δ(B_i, empty) = 1, so the ground truth must
  score at least 1;
* negative example (a frame without the category): the truth is the empty output, every
  window has Δ = 1, so every window must score at most −1.

With both kinds the bias and the scale of ``w · φ`` are identified across frames (plain Eq. 3.1
compares windows of one image only, where the bias cancels), so 0 is a meaningful score
threshold. Windows that overlap another instance of the category more than this one (IoU) are
left out of this example's label set, so a correct detection of a neighbour is never a violated
constraint (instead of removing the neighbour's points, as the thesis does).

One frame's grids are built once and shared by all its examples; the IoU of windows against
instances is one (near windows × instances) array per grid (no per-window objects). For each
example the result is the exact hinge ``H_i(w)`` (for the duality gap) and the ``top_k`` most
violating windows — the best of each grid, then the best ``top_k`` of those — as constraint
vectors ``ψ = φ_true − φ(window)`` for a cutting-plane working set.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from cog_ros.core.cog.descriptor import cuboid_features
from cog_ros.core.cog.fused import box_quad_overlap_areas
from cog_ros.core.cog.hypotheses import HypothesisParams, SizeTemplates
from cog_ros.core.cog.params import CogParams
from cog_ros.core.cog.scene_features import SceneFeatures
from cog_ros.core.cog.support import placed_window_grids
from cog_ros.core.cog.window_grid import WindowGrid
from cog_ros.core.errors import InputError
from cog_ros.core.scene3d import Cuboid

EMPTY_KEY = -1
_GRID_KEY = 1 << 40
_ROW_KEY = 1 << 20


@dataclass(frozen=True, slots=True, eq=False)
class MinedExample:
    """Loss-augmented inference of one example under ``w``.

    Attributes:
        phi_true: (D,) float32 features of the truth (zeros for a negative example).
        positive: whether the truth is a box (else the empty output).
        hinge: exact ``H_i(w) = max_y Δ(y_i, y) − w · (φ_true − φ(y))`` over the whole label
            space (>= 0: the truth itself is in it).
        psi: (m, D) float32 ``φ_true − φ(window)`` of the most violating windows, worst first.
        losses: (m,) Δ of those windows.
        keys: (m,) int64 identities of those windows (grid, start cell), stable across rounds.
    """

    phi_true: np.ndarray
    positive: bool
    hinge: float
    psi: np.ndarray
    losses: np.ndarray
    keys: np.ndarray


def window_truth_ious(grid: WindowGrid, truths: Sequence[Cuboid], floor_z_m: float) -> np.ndarray:
    """(M, k) 3D IoU of every window with each of k truths (0 where they cannot touch)."""
    m, k = len(grid), len(truths)
    iou = np.zeros((m, k))
    if m == 0 or k == 0:
        return iou
    centers = np.array([t.center_m for t in truths])
    sizes = np.array([t.size_m for t in truths])
    yaws = np.array([t.yaw_rad for t in truths])
    reach = (math.hypot(*grid.size_m[:2]) + np.hypot(sizes[:, 0], sizes[:, 1])) / 2
    gap = np.hypot(
        grid.centers_m[:, None, 0] - centers[None, :, 0],
        grid.centers_m[:, None, 1] - centers[None, :, 1],
    )
    z_ok = (floor_z_m < centers[:, 2] + sizes[:, 2] / 2) & (
        floor_z_m + grid.size_m[2] > centers[:, 2] - sizes[:, 2] / 2
    )
    close = (gap < reach) & z_ok
    near = np.flatnonzero(np.any(close, axis=1))
    if len(near):
        iou[near] = _window_truth_iou(grid, near, close[near], centers, sizes, yaws, floor_z_m)
    return iou


def window_losses(
    grid: WindowGrid, truths: Sequence[Cuboid], floor_z_m: float
) -> tuple[np.ndarray, np.ndarray]:
    """(M, k) Δ of every window against each of k truths, and (M, k) whether the window
    belongs to truth j's label set (module docstring)."""
    iou = window_truth_ious(grid, truths, floor_z_m)
    allowed = np.ones(iou.shape, bool)
    if iou.size == 0:
        return np.ones(iou.shape), allowed
    yaws = np.array([t.yaw_rad for t in truths])
    loss = 1.0 - iou * (1.0 + np.cos(grid.yaw_rad - yaws)) / 2.0
    if len(truths) > 1:
        for j in range(len(truths)):
            others = np.delete(iou, j, axis=1).max(axis=1)
            allowed[:, j] = others <= iou[:, j]
    return loss, allowed


def window_key(grid_index: int, start: np.ndarray) -> int:
    """A window's identity (grid, start cell), stable across passes over the same frame."""
    return grid_index * _GRID_KEY + int(start[0]) * _ROW_KEY + int(start[1])


def _window_truth_iou(
    grid: WindowGrid,
    near: np.ndarray,
    close: np.ndarray,
    centers: np.ndarray,
    sizes: np.ndarray,
    yaws: np.ndarray,
    floor_z_m: float,
) -> np.ndarray:
    """(len(near), k) 3D IoU of the windows ``near`` with each truth, as the SUN RGB-D toolbox
    defines it (floor-rectangle intersection × vertical overlap), computed in the grid's yaw
    frame where every window is an axis-aligned rectangle; pairs not ``close`` are 0."""
    c, s = math.cos(grid.yaw_rad), math.sin(grid.yaw_rad)
    to_yaw = np.array([[c, s], [-s, c]])
    window_xy = grid.centers_m[near, :2] @ to_yaw.T
    half = grid.size_m[:2] / 2
    lo, hi = window_xy - half, window_xy + half
    window_volume = float(np.prod(grid.size_m))
    iou = np.zeros((len(near), len(centers)))
    signs = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], np.float64)
    for j in range(len(centers)):
        rows = np.flatnonzero(close[:, j])
        if not len(rows):
            continue
        cj, sj = math.cos(yaws[j]), math.sin(yaws[j])
        axes = np.array([[cj, sj], [-sj, cj]])  # heading, side (rows)
        corners = centers[j, :2] + (signs * sizes[j, :2] / 2) @ axes
        area = box_quad_overlap_areas(
            np.ascontiguousarray(lo[rows]), np.ascontiguousarray(hi[rows]), corners @ to_yaw.T
        )
        z_low = max(floor_z_m, centers[j, 2] - sizes[j, 2] / 2)
        z_high = min(floor_z_m + grid.size_m[2], centers[j, 2] + sizes[j, 2] / 2)
        overlap = area * max(z_high - z_low, 0.0)
        iou[rows, j] = overlap / (window_volume + float(np.prod(sizes[j])) - overlap)
    return iou


class _TopK:
    """The ``k`` largest (value, loss, key, features) seen, features extracted lazily."""

    def __init__(self, k: int) -> None:
        self.k = k
        self.items: list[tuple[float, float, int, np.ndarray]] = []

    def threshold(self) -> float:
        return -math.inf if len(self.items) < self.k else self.items[-1][0]

    def offer(self, value: float, loss: float, key: int, features) -> None:
        if value <= self.threshold():
            return
        self.items.append((value, loss, key, features()))
        self.items.sort(key=lambda item: -item[0])
        del self.items[self.k :]


def _masked(phi: np.ndarray, mask: np.ndarray | None) -> np.ndarray:
    return phi if mask is None else phi * mask


def mine_frame(
    scene: SceneFeatures,
    floor_z_m: float,
    truths: Sequence[Cuboid],
    templates: SizeTemplates,
    w: np.ndarray,
    *,
    params: CogParams = CogParams(),
    hypothesis_params: HypothesisParams = HypothesisParams(),
    top_k: int = 4,
    feature_mask: np.ndarray | None = None,
    supports: Sequence[Cuboid] = (),
) -> list[MinedExample]:
    """Loss-augmented inference of the examples of one frame (module docstring).

    The windows are where ``hypothesis_params.placement`` puts them: on the floor, or on the
    support surfaces of the boxes ``supports`` (:mod:`cog_ros.core.cog.support`).

    ``truths``: the frame's boxes of the category (one positive example each), or none (one
    negative example). Returns the examples in the order of ``truths``. ``feature_mask``:
    (D,) 0/1 multiplied into every returned feature vector (a feature-set ablation,
    :func:`~cog_ros.core.cog.params.descriptor_mask`); ``w`` must be zero where it is 0.
    """
    if top_k < 1:
        raise InputError(f'top_k: expected >= 1, got {top_k}')
    w = np.asarray(w, np.float64)
    if w.shape != (params.descriptor_dim,):
        raise InputError(f'w: expected shape ({params.descriptor_dim},), got {w.shape}')
    truths = list(truths)
    positive = bool(truths)
    if positive:
        phis = cuboid_features(scene, truths, params=params)
    else:
        phis = np.zeros((1, params.descriptor_dim), np.float32)
    phis = _masked(phis, feature_mask)
    count = len(phis)
    best_window = np.full(count, -math.inf)  # max over windows of Δ + w·φ
    tops = [_TopK(top_k) for _ in range(count)]
    grids = placed_window_grids(
        scene,
        templates,
        floor_z_m,
        supports=supports,
        params=params,
        hypothesis_params=hypothesis_params,
    )
    for g, (base_z, grid) in enumerate(grids):
        if not len(grid):
            continue
        scores = grid.scores(w, params=params)
        if positive:
            loss, allowed = window_losses(grid, truths, base_z)
        else:
            loss, allowed = np.ones((len(grid), 1)), np.ones((len(grid), 1), bool)
        value = np.where(allowed, scores[:, None] + loss, -np.inf)
        best = np.argmax(value, axis=0)
        for j in range(count):
            b = int(best[j])
            v = float(value[b, j])
            if not math.isfinite(v):
                continue
            best_window[j] = max(best_window[j], v)
            key = window_key(g, grid.starts[b])
            tops[j].offer(
                v,
                float(loss[b, j]),
                key,
                lambda grid=grid, b=b: _masked(
                    grid.features(np.array([b]), params=params)[0], feature_mask
                ),
            )
    out = []
    for j in range(count):
        true_score = float(phis[j].astype(np.float64) @ w)
        candidates = [0.0, best_window[j] - true_score]
        if positive:
            candidates.append(1.0 - true_score)  # the empty output
        items = tops[j].items
        psi = np.array([phis[j] - f for _, _, _, f in items], np.float32).reshape(
            len(items), params.descriptor_dim
        )
        out.append(
            MinedExample(
                phi_true=phis[j],
                positive=positive,
                hinge=max(candidates),
                psi=psi,
                losses=np.array([it[1] for it in items]),
                keys=np.array([it[2] for it in items], np.int64),
            )
        )
    return out
