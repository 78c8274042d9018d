"""Margin-rescaled n-slack structural SVM by block-coordinate Frank-Wolfe (thesis Eq. 3.1).

Objective (Lacoste-Julien et al., ICML 2013, with ``lam = 1 / C``)::

    min_w  lam / 2 ||w||² + 1/n Σ_i H_i(w),   H_i(w) = max_y Δ(y_i, y) − w · (φ(y_i) − φ(y))

Each example brings its ground-truth feature vector and a loss-augmented inference oracle
``w -> (φ(ŷ), Δ(y_i, ŷ))`` with ``ŷ = argmax_y Δ(y_i, y) + w · φ(y)``. BCFW keeps one dual block
``(w_i, ℓ_i)`` per example; ``w = Σ w_i``, ``ℓ = Σ ℓ_i``, dual ``D = ℓ − lam/2 ||w||²``. A
block step moves towards the oracle's corner ``(ψ_i(ŷ) / (lam n), Δ / n)`` with the exact line
search. The duality gap (primal − dual, >= 0) is the sum of the block gaps
``lam (w_i − w_s) · w − ℓ_i + ℓ_s``.

:func:`cuboid_loss` is the cuboid loss Δ of Eq. 3.2.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from cog_ros.core.errors import InputError
from cog_ros.core.metrics.sunrgbd import cuboid_iou_matrix
from cog_ros.core.scene3d import Cuboid

Oracle = Callable[[np.ndarray], tuple[np.ndarray, float]]


def cuboid_loss(truth: Cuboid, hypotheses: Sequence[Cuboid]) -> np.ndarray:
    """(M,) Δ = 1 − IoU(B, B̄) · (1 + cos(θ̄ − θ)) / 2 of each hypothesis against ``truth``."""
    if not hypotheses:
        return np.zeros(0)
    iou = cuboid_iou_matrix(list(hypotheses), [truth])[:, 0]
    yaws = np.array([h.yaw_rad for h in hypotheses])
    return 1.0 - iou * (1.0 + np.cos(yaws - truth.yaw_rad)) / 2.0


@dataclass(frozen=True, slots=True, eq=False)
class SsvmExample:
    """One training example.

    Attributes:
        phi_true: (D,) features of the ground truth.
        oracle: loss-augmented inference (module docstring).
    """

    phi_true: np.ndarray
    oracle: Oracle


@dataclass(frozen=True, slots=True, eq=False)
class SsvmResult:
    """Result of :func:`train_ssvm`.

    Attributes:
        w: (D,) float64 weights.
        duality_gaps: (E,) duality gap after each epoch (exact: one extra oracle pass, or the
            sum of the block gaps seen during the epoch when ``exact_gap`` is False).
        primal: (E,) primal objective after each epoch (NaN without an exact gap pass).
        dual: (E,) dual objective after each epoch.
        epochs: epochs run.
        converged: whether the gap fell to ``gap_tolerance``.
    """

    w: np.ndarray
    duality_gaps: np.ndarray
    primal: np.ndarray
    dual: np.ndarray
    epochs: int
    converged: bool


def _corner(example: SsvmExample, w: np.ndarray, lam: float, n: int) -> tuple[np.ndarray, float]:
    phi_hat, loss = example.oracle(w)
    phi_hat = np.asarray(phi_hat, np.float64)
    if phi_hat.shape != example.phi_true.shape:
        raise InputError(
            f'oracle: expected features of shape {example.phi_true.shape}, got {phi_hat.shape}'
        )
    return (example.phi_true - phi_hat) / (lam * n), float(loss) / n


def primal_objective(examples: Sequence[SsvmExample], w: np.ndarray, *, lam: float) -> float:
    """``lam/2 ||w||² + 1/n Σ H_i(w)`` (one oracle call per example)."""
    n = len(examples)
    hinge = 0.0
    for ex in examples:
        w_s, l_s = _corner(ex, w, lam, n)
        hinge += l_s - lam * float(w_s @ w)  # = H_i(w) / n
    return 0.5 * lam * float(w @ w) + hinge


def train_ssvm(
    examples: Sequence[SsvmExample],
    *,
    lam: float,
    max_epochs: int,
    rng: np.random.Generator,
    gap_tolerance: float = 1e-3,
    exact_gap: bool = True,
    on_epoch: Callable[[int, float], None] | None = None,
) -> SsvmResult:
    """BCFW on the n-slack S-SVM (module docstring); examples are visited in a random order
    drawn from ``rng`` each epoch. ``on_epoch(epoch, gap)`` is called after every epoch."""
    if not examples:
        raise InputError('examples: expected at least one training example, got none')
    if not lam > 0:
        raise InputError(f'lam: expected > 0, got {lam}')
    if max_epochs < 1:
        raise InputError(f'max_epochs: expected >= 1, got {max_epochs}')
    n = len(examples)
    dim = np.asarray(examples[0].phi_true).shape
    for i, ex in enumerate(examples):
        if np.asarray(ex.phi_true).shape != dim or len(dim) != 1:
            raise InputError(
                f'examples[{i}].phi_true: expected shape {dim} (1-D), '
                f'got {np.asarray(ex.phi_true).shape}'
            )
    examples = [SsvmExample(np.asarray(ex.phi_true, np.float64), ex.oracle) for ex in examples]
    w = np.zeros(dim[0])
    ell = 0.0
    w_blocks = np.zeros((n, dim[0]))
    ell_blocks = np.zeros(n)
    gaps, primals, duals = [], [], []
    converged = False
    epoch = 0
    for epoch in range(1, max_epochs + 1):
        block_gap_sum = 0.0
        for i in rng.permutation(n):
            w_s, l_s = _corner(examples[i], w, lam, n)
            step = w_blocks[i] - w_s
            block_gap = lam * float(step @ w) - ell_blocks[i] + l_s
            block_gap_sum += block_gap
            denom = lam * float(step @ step)
            gamma = 1.0 if denom <= 0 else min(max(block_gap / denom, 0.0), 1.0)
            new_w_i = (1 - gamma) * w_blocks[i] + gamma * w_s
            new_l_i = (1 - gamma) * ell_blocks[i] + gamma * l_s
            w += new_w_i - w_blocks[i]
            ell += new_l_i - ell_blocks[i]
            w_blocks[i], ell_blocks[i] = new_w_i, new_l_i
        dual = ell - 0.5 * lam * float(w @ w)
        if exact_gap:
            primal = primal_objective(examples, w, lam=lam)
            gap = primal - dual
        else:
            primal, gap = float('nan'), block_gap_sum
        gaps.append(gap)
        primals.append(primal)
        duals.append(dual)
        if on_epoch is not None:
            on_epoch(epoch, gap)
        if gap <= gap_tolerance:
            converged = True
            break
    return SsvmResult(w, np.array(gaps), np.array(primals), np.array(duals), epoch, converged)
