"""Local refinement of detected cuboids: size, position and yaw off the sliding-window grid.

The sliding-window search only tries each category's few size templates, the grid's position
step and a fixed set of yaws, so even a well-placed window can miss a real box's size by 30 %
(issue: "boxes that fit"). Refinement is a coordinate ascent of the model's own score
``w · φ(box)`` around each kept detection: every iteration scores the box and its 12
neighbours (±shift along its heading and side axes, ±relative size step on each axis with the
bottom kept on the floor, ±yaw step) with the exact descriptor
(:func:`cog_ros.core.cog.descriptor.cuboid_features`), moves to the best, and halves the steps
of a box that no neighbour improves. All boxes of one model are scored in one batch.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from cog_ros.core.cog.descriptor import cuboid_features
from cog_ros.core.cog.detector import CogModel
from cog_ros.core.cog.scene_features import SceneFeatures
from cog_ros.core.config import param
from cog_ros.core.errors import InputError
from cog_ros.core.scene3d import Cuboid

# (shift along heading, shift along side, log-scale depth, width, height, yaw), per unit step.
_MOVES = np.array(
    [[0, 0, 0, 0, 0, 0]] + [list(sign * row) for row in np.eye(6) for sign in (1.0, -1.0)],
    dtype=np.float64,
)


@dataclass(frozen=True, slots=True)
class RefinementParams:
    """Coordinate-ascent steps of :func:`refine_cuboids` (0 iterations: off)."""

    iterations: int = param(3, 'refinement rounds per detected box (0 = off)', (0, 50))
    shift_m: float = param(0.08, 'first position step along the box axes', (0.0, 2.0))
    size_step: float = param(0.12, 'first relative size step per axis', (0.0, 0.9))
    yaw_step_deg: float = param(4.0, 'first yaw step', (0.0, 45.0))


def _candidates(
    centers: np.ndarray, sizes: np.ndarray, yaws: np.ndarray, steps: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(B, 13) neighbours of every box: centre (B, 13, 3), size (B, 13, 3), yaw (B, 13)."""
    moves = _MOVES[None] * steps[:, None, :]  # (B, 13, 6)
    c, s = np.cos(yaws)[:, None], np.sin(yaws)[:, None]
    size = sizes[:, None, :] * np.exp(moves[:, :, 2:5])
    center = np.repeat(centers[:, None, :], len(_MOVES), axis=1)
    center[..., 0] += c * moves[..., 0] - s * moves[..., 1]
    center[..., 1] += s * moves[..., 0] + c * moves[..., 1]
    bottom = centers[:, None, 2] - sizes[:, None, 2] / 2
    center[..., 2] = bottom + size[..., 2] / 2
    return center, size, yaws[:, None] + moves[..., 5]


def refine_cuboids(
    scene: SceneFeatures,
    model: CogModel,
    boxes: Sequence[Cuboid],
    *,
    params: RefinementParams = RefinementParams(),
) -> list[Cuboid]:
    """``boxes`` (of ``model``'s category, raw S-SVM scores) moved to a local maximum of the
    model's score; each returned box's score is ``w · φ`` of its refined pose (never lower
    than the input's own score under the same descriptor)."""
    boxes = list(boxes)
    if params.iterations == 0 or not boxes:
        return boxes
    if any(b.category != model.category for b in boxes):
        raise InputError(f'boxes: expected {model.category!r} boxes only')
    centers = np.array([b.center_m for b in boxes], np.float64)
    sizes = np.array([b.size_m for b in boxes], np.float64)
    yaws = np.array([b.yaw_rad for b in boxes], np.float64)
    first = np.array(
        [params.shift_m, params.shift_m]
        + [math.log1p(params.size_step)] * 3
        + [math.radians(params.yaw_step_deg)]
    )
    steps = np.tile(first, (len(boxes), 1))
    w = model.w.astype(np.float64)
    scores = None
    for _ in range(params.iterations):
        center, size, yaw = _candidates(centers, sizes, yaws, steps)
        flat = [
            Cuboid(model.category, center[i, j], size[i, j], float(yaw[i, j]))
            for i in range(len(boxes))
            for j in range(len(_MOVES))
        ]
        values = (cuboid_features(scene, flat, params=model.params) @ w).reshape(len(boxes), -1)
        best = np.argmax(values, axis=1)  # ties keep the current pose (index 0)
        rows = np.arange(len(boxes))
        centers, sizes, yaws = center[rows, best], size[rows, best], yaw[rows, best]
        scores = values[rows, best]
        steps[best == 0] /= 2
    assert scores is not None
    return [
        replace(b, center_m=centers[i], size_m=sizes[i], yaw_rad=float(yaws[i]),
                score=float(scores[i]))
        for i, b in enumerate(boxes)
    ]  # fmt: skip
