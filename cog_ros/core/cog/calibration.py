"""Scores that mean the same in every frame: a per-category logistic map of the S-SVM score.

``confidence = 1 / (1 + exp(-(slope · s + offset)))`` with ``s = w · φ``. :func:`fit_platt`
chooses slope and offset on held-out detections labelled true / false positive (Platt 1999,
with his smoothed targets so that a perfectly separated set does not give an infinite slope).
A model without a fit uses slope 1, offset 0: the S-SVM is trained so that a true box scores
at least 1 and any window of a frame without the category at most −1
(:mod:`cog_ros.core.cog.mining`), so 0 (confidence 0.5) is already its decision boundary.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize

from cog_ros.core.errors import InputError


@dataclass(frozen=True, slots=True)
class ScoreCalibration:
    """Logistic map from S-SVM score to confidence; ``source`` says where it came from."""

    slope: float = 1.0
    offset: float = 0.0
    source: str = 'default: logistic of the S-SVM score (no held-out fit)'

    def __post_init__(self) -> None:
        if not (math.isfinite(self.slope) and self.slope > 0 and math.isfinite(self.offset)):
            raise InputError(
                f'calibration: expected a finite slope > 0 and offset, got {self.slope}, '
                f'{self.offset}'
            )

    def confidence(self, scores: np.ndarray) -> np.ndarray:
        z = self.slope * np.asarray(scores, np.float64) + self.offset
        return 0.5 * (1.0 + np.tanh(0.5 * z))  # the logistic, without overflow

    def score_at(self, confidence: float) -> float:
        """The S-SVM score whose confidence is ``confidence`` (-inf for 0, inf for 1)."""
        if not 0.0 <= confidence <= 1.0:
            raise InputError(f'confidence: expected a value in [0, 1], got {confidence}')
        if confidence == 0.0:
            return -math.inf
        if confidence == 1.0:
            return math.inf
        return (math.log(confidence / (1.0 - confidence)) - self.offset) / self.slope


def fit_platt(scores: np.ndarray, is_true: np.ndarray, *, source: str) -> ScoreCalibration:
    """Maximum-likelihood logistic fit with Platt's targets ``(N+ + 1)/(N+ + 2)`` and
    ``1/(N- + 2)``. Needs at least one true and one false example."""
    s = np.asarray(scores, np.float64)
    y = np.asarray(is_true, bool)
    if s.shape != y.shape or s.ndim != 1:
        raise InputError(f'expected equal 1-D scores and labels, got {s.shape} and {y.shape}')
    positives, negatives = int(y.sum()), int((~y).sum())
    if positives == 0 or negatives == 0:
        raise InputError(
            f'calibration needs true and false detections, got {positives} and {negatives}'
        )
    target = np.where(y, (positives + 1) / (positives + 2), 1 / (negatives + 2))

    def loss(theta: np.ndarray) -> tuple[float, np.ndarray]:
        z = theta[0] * s + theta[1]
        log_p = -np.logaddexp(0.0, -z)
        log_q = -np.logaddexp(0.0, z)
        value = -float(np.sum(target * log_p + (1 - target) * log_q))
        p = np.exp(log_p)
        grad = np.array([np.sum((p - target) * s), np.sum(p - target)])
        return value, grad

    start = np.array([1.0, 0.0])
    result = minimize(
        loss, start, jac=True, method='L-BFGS-B', bounds=[(1e-6, None), (None, None)]
    )
    slope, offset = (float(v) for v in result.x)
    return ScoreCalibration(slope, offset, source)
