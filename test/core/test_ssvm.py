from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import minimize

from cog_ros.core.cog.ssvm import (
    SsvmExample,
    cuboid_loss,
    primal_objective,
    train_ssvm,
)
from cog_ros.core.errors import InputError
from cog_ros.core.scene3d import Cuboid

CLASSES = 3


def _joint(x: np.ndarray, y: int) -> np.ndarray:
    out = np.zeros(CLASSES * len(x))
    out[y * len(x) : (y + 1) * len(x)] = x
    return out


def _toy_examples(rng: np.random.Generator, n: int = 12) -> list[SsvmExample]:
    """Multiclass toy: 2-D points + bias, joint features e_y ⊗ x, 0-1 loss; labels noisy so
    some slacks are active."""
    means = np.array([[2.0, 0.0], [-1.0, 1.7], [-1.0, -1.7]])
    examples = []
    for i in range(n):
        y = i % CLASSES
        x = np.append(means[y] + rng.normal(scale=1.2, size=2), 1.0)

        def oracle(w: np.ndarray, x: np.ndarray = x, y: int = y) -> tuple[np.ndarray, float]:
            values = [float(y != k) + w @ _joint(x, k) for k in range(CLASSES)]
            k = int(np.argmax(values))
            return _joint(x, k), float(y != k)

        examples.append(SsvmExample(_joint(x, y), oracle))
    return examples


def _brute_force_qp(examples: list[SsvmExample], lam: float) -> np.ndarray:
    """The n-slack QP over (w, xi) with every constraint written out, by SLSQP."""
    n, dim = len(examples), len(examples[0].phi_true)
    rows, losses, owners = [], [], []
    for i, ex in enumerate(examples):
        x = ex.phi_true.reshape(CLASSES, -1).sum(axis=0)
        y = int(np.flatnonzero(np.abs(ex.phi_true.reshape(CLASSES, -1)).sum(axis=1))[0])
        for k in range(CLASSES):
            rows.append(ex.phi_true - _joint(x, k))
            losses.append(float(y != k))
            owners.append(i)
    psi, loss, owner = np.array(rows), np.array(losses), np.array(owners)

    def objective(z: np.ndarray) -> float:
        return 0.5 * lam * z[:dim] @ z[:dim] + z[dim:].sum() / n

    def constraints(z: np.ndarray) -> np.ndarray:
        return psi @ z[:dim] - loss + z[dim:][owner]

    result = minimize(
        objective,
        np.concatenate([np.zeros(dim), np.ones(n)]),
        constraints=[{'type': 'ineq', 'fun': constraints}],
        bounds=[(None, None)] * dim + [(0, None)] * n,
        method='SLSQP',
        options={'maxiter': 500, 'ftol': 1e-12},
    )
    assert result.success, result.message
    return result.x[:dim]


@pytest.mark.parametrize('lam', [1.0, 0.1])
def test_bcfw_matches_brute_force_qp_and_closes_the_gap(lam: float) -> None:
    examples = _toy_examples(np.random.default_rng(3))
    tolerance = 1e-6 if lam == 1.0 else 1e-4
    result = train_ssvm(
        examples, lam=lam, max_epochs=1000, rng=np.random.default_rng(0), gap_tolerance=tolerance
    )
    assert result.converged
    assert result.duality_gaps[-1] <= tolerance
    assert np.all(result.duality_gaps >= -1e-9)
    w_qp = _brute_force_qp(examples, lam)
    qp_value = primal_objective(examples, w_qp, lam=lam)
    # weak duality brackets the optimum; strong convexity bounds the distance to it
    assert result.dual[-1] <= qp_value + 1e-7 <= result.primal[-1] + 2e-7
    assert np.linalg.norm(result.w - w_qp) <= np.sqrt(2 * tolerance / lam) + 1e-4


def test_bcfw_primal_decreases_towards_dual() -> None:
    examples = _toy_examples(np.random.default_rng(5), n=30)
    result = train_ssvm(
        examples, lam=0.01, max_epochs=30, rng=np.random.default_rng(1), gap_tolerance=0.0
    )
    assert result.epochs == 30 and not result.converged
    np.testing.assert_allclose(result.primal - result.dual, result.duality_gaps)
    assert np.all(np.diff(result.dual) >= -1e-12)  # exact line search: dual ascent
    assert result.duality_gaps[-1] < 0.1 * result.duality_gaps[0]
    assert result.primal[-1] < result.primal[0]


def test_block_gap_estimate_without_exact_pass() -> None:
    examples = _toy_examples(np.random.default_rng(3))
    calls = []
    result = train_ssvm(
        examples,
        lam=0.1,
        max_epochs=5,
        rng=np.random.default_rng(0),
        exact_gap=False,
        gap_tolerance=0.0,
        on_epoch=lambda e, g: calls.append((e, g)),
    )
    assert [e for e, _ in calls] == [1, 2, 3, 4, 5]
    assert np.all(np.isnan(result.primal))
    np.testing.assert_allclose([g for _, g in calls], result.duality_gaps)


def test_train_ssvm_rejects_bad_input() -> None:
    rng = np.random.default_rng(0)
    with pytest.raises(InputError, match='at least one'):
        train_ssvm([], lam=1.0, max_epochs=1, rng=rng)
    examples = _toy_examples(rng)
    with pytest.raises(InputError, match='lam'):
        train_ssvm(examples, lam=0.0, max_epochs=1, rng=rng)
    with pytest.raises(InputError, match='max_epochs'):
        train_ssvm(examples, lam=1.0, max_epochs=0, rng=rng)
    bad = [SsvmExample(np.zeros(4), lambda w: (np.zeros(3), 1.0))]
    with pytest.raises(InputError, match=r'expected features of shape \(4,\)'):
        train_ssvm(bad, lam=1.0, max_epochs=1, rng=rng)
    mixed = [SsvmExample(np.zeros(4), bad[0].oracle), SsvmExample(np.zeros(5), bad[0].oracle)]
    with pytest.raises(InputError, match=r'phi_true: expected shape \(4,\)'):
        train_ssvm(mixed, lam=1.0, max_epochs=1, rng=rng)


def test_cuboid_loss_values() -> None:
    box = Cuboid('bed', [1.0, 3.0, -0.8], [2.0, 1.5, 0.6], 0.3)
    same = Cuboid('bed', box.center_m, box.size_m, 0.3)
    flipped = Cuboid('bed', box.center_m, box.size_m, 0.3 + np.pi)
    far = Cuboid('bed', [5.0, 3.0, -0.8], box.size_m, 0.3)
    half = Cuboid('bed', [2.0, 3.0, -0.8], [2.0, 1.5, 0.6], 0.0)
    square = Cuboid('box', [0.0, 2.0, 0.0], [1.0, 1.0, 1.0], 0.0)
    turned = Cuboid('box', [0.0, 2.0, 0.0], [1.0, 1.0, 1.0], np.pi / 2)
    loss = cuboid_loss(box, [same, flipped, far])
    np.testing.assert_allclose(loss, [0.0, 1.0, 1.0], atol=1e-12)
    # same volume, 90° turn: IoU 1, orientation term 1/2
    np.testing.assert_allclose(cuboid_loss(square, [turned]), [0.5], atol=1e-12)
    shifted = Cuboid('box', [0.5, 2.0, 0.0], [1.0, 1.0, 1.0], 0.0)
    np.testing.assert_allclose(cuboid_loss(square, [shifted]), [1 - 1 / 3], atol=1e-12)
    assert 0 < cuboid_loss(box, [half])[0] < 1
    assert cuboid_loss(box, []).shape == (0,)
