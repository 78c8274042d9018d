"""RBF-kernel context classifiers for the cascade (thesis §3.2.3: an SVM with an RBF kernel per
category, its width γ chosen on validation frames).

An exact kernel machine keeps every training row (thousands per category) and scores each box
against all of them; here the kernel ``k(x, y) = exp(−γ‖x − y‖²)`` is replaced by random Fourier
features (Rahimi and Recht, 2007): ``f(x) = √(2/R) cos(√(2γ) Ω x + b)`` with the rows of Ω drawn
from N(0, I) and ``b`` from U[0, 2π), so ``f(x) · f(y)`` approximates ``k(x, y)`` (error
O(1/√R)) and a linear classifier on ``[x, f(x)]`` is a classifier with the kernel
``x · y + k(x, y)``. One Ω serves every category; each category has its own γ (0: the plain
linear classifier). The model file keeps Ω, ``b`` and the γs (``cascade_io``).

:func:`validation_average_precision` is the selection criterion: the SUN RGB-D toolbox AP of
one category on validation frames' first-stage candidates rescored, the best
``max_detections`` per frame kept (what the node publishes without a threshold).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from cog_ros.core.errors import InputError
from cog_ros.core.metrics.sunrgbd import average_precision, normalize_category
from cog_ros.core.scene3d import Cuboid


@dataclass(frozen=True, slots=True, eq=False)
class FourierFeatures:
    """``directions`` (R, D) standard normal, ``phases`` (R,) in [0, 2π)."""

    directions: np.ndarray
    phases: np.ndarray

    def __post_init__(self) -> None:
        directions = np.asarray(self.directions, np.float64)
        phases = np.asarray(self.phases, np.float64).reshape(-1)
        if directions.ndim != 2 or directions.shape[0] != phases.size or not phases.size:
            raise InputError(
                'fourier features: expected directions (R, D) and phases (R,) with R > 0, got '
                f'{directions.shape} and {phases.shape}'
            )
        if not (np.all(np.isfinite(directions)) and np.all(np.isfinite(phases))):
            raise InputError('fourier features: expected finite directions and phases')
        object.__setattr__(self, 'directions', directions)
        object.__setattr__(self, 'phases', phases)

    @property
    def count(self) -> int:
        return int(self.phases.size)

    @property
    def dim(self) -> int:
        return int(self.directions.shape[1])


def draw_fourier_features(dim: int, count: int, *, rng: np.random.Generator) -> FourierFeatures:
    """Ω and ``b`` for ``count`` features of ``dim``-dimensional inputs."""
    if dim < 1 or count < 1:
        raise InputError(f'fourier features: expected dim and count >= 1, got {dim}, {count}')
    return FourierFeatures(rng.normal(size=(count, dim)), rng.uniform(0.0, 2 * np.pi, count))


def rbf_features(x: np.ndarray, gamma: float, fourier: FourierFeatures) -> np.ndarray:
    """(N, R) ``f(x)`` of the rows of ``x`` (N, D) for the kernel width ``gamma`` (0: zeros)."""
    x = np.asarray(x, np.float64)
    if x.ndim != 2 or x.shape[1] != fourier.dim:
        raise InputError(f'rbf features: expected (N, {fourier.dim}) inputs, got {x.shape}')
    if gamma < 0 or not np.isfinite(gamma):
        raise InputError(f'rbf features: expected a kernel width gamma >= 0, got {gamma}')
    if gamma == 0:
        return np.zeros((len(x), fourier.count))
    projection = np.sqrt(2.0 * gamma) * (x @ fourier.directions.T) + fourier.phases
    return np.sqrt(2.0 / fourier.count) * np.cos(projection)


def validation_average_precision(
    frames: Sequence[tuple[Sequence[Cuboid], Sequence[Cuboid]]],
    scores: Sequence[np.ndarray],
    category: str,
    *,
    max_detections: int,
) -> float:
    """AP (0–1; NaN without a ground-truth box of ``category``) of ``category``'s boxes of every
    ``(boxes, truth)`` frame, scored by ``scores[frame]`` (one per box), the best
    ``max_detections`` per frame kept."""
    if len(frames) != len(scores):
        raise InputError(f'validation: expected {len(frames)} score arrays, got {len(scores)}')
    name = normalize_category(category)
    detections, truths = [], []
    for (boxes, truth), score in zip(frames, scores):
        if len(score) != len(boxes):
            raise InputError(f'validation: expected {len(boxes)} scores, got {len(score)}')
        mine = sorted(
            (
                replace(b, score=float(s))
                for b, s in zip(boxes, score)
                if normalize_category(b.category) == name
            ),
            key=lambda b: -b.score,
        )
        detections.append(mine[:max_detections])
        truths.append(list(truth))
    return average_precision(detections, truths, category=category).ap
