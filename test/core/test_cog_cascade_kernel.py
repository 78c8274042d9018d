"""The cascade's RBF-kernel classifiers: random Fourier features, the validation choice of the
kernel width, model files with a kernel."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from cog_ros.core.cog.cascade import (
    CascadeModel,
    CascadeTrainingParams,
    cascade_examples,
    cascade_scores,
    train_cascade,
)
from cog_ros.core.cog.cascade_io import load_cascade_model, save_cascade_model
from cog_ros.core.cog.cascade_kernel import (
    draw_fourier_features,
    rbf_features,
    validation_average_precision,
)
from cog_ros.core.cog.context import ContextFeatureParams, context_feature_dim
from cog_ros.core.errors import InputError
from cog_ros.core.scene3d import Cuboid, RoomLayout
from cog_ros.tools.eval_detection import load_models

REPO = Path(__file__).resolve().parents[2]

ROOM = RoomLayout(np.array([[-2.0, 0.0], [2.0, 0.0], [2.0, 4.0], [-2.0, 4.0]]), -0.1, 2.5)
CATEGORIES = ['bed', 'night_stand']


def test_fourier_features_approximate_the_rbf_kernel() -> None:
    rng = np.random.default_rng(0)
    x = rng.normal(size=(40, 6))
    gamma = 0.2
    fourier = draw_fourier_features(6, 20000, rng=rng)
    f = rbf_features(x, gamma, fourier)
    exact = np.exp(-gamma * ((x[:, None] - x[None]) ** 2).sum(axis=2))
    assert np.abs(f @ f.T - exact).max() < 0.05
    assert not rbf_features(x, 0.0, fourier).any()
    with pytest.raises(InputError, match=r'\(N, 6\)'):
        rbf_features(x[:, :5], gamma, fourier)
    with pytest.raises(InputError, match='gamma'):
        rbf_features(x, -1.0, fourier)


def test_validation_ap_keeps_the_best_boxes_per_frame() -> None:
    truth = [Cuboid('night_stand', [0, 1, 0.3], [0.5, 0.5, 0.6], 0.0)]
    hit = Cuboid('night_stand', [0, 1, 0.3], [0.5, 0.5, 0.6], 0.0)
    miss = Cuboid('night_stand', [1.5, 3, 0.3], [0.5, 0.5, 0.6], 0.0)
    other = Cuboid('bed', [0, 1, 0.3], [0.5, 0.5, 0.6], 0.0)
    frames = [([miss, hit, other], truth)]
    assert validation_average_precision(
        frames, [np.array([0.0, 1.0, 5.0])], 'night_stand', max_detections=1
    ) == pytest.approx(1.0)
    # the best box is the miss: with one box per frame the hit is cut
    assert validation_average_precision(
        frames, [np.array([2.0, 1.0, 5.0])], 'night_stand', max_detections=1
    ) == pytest.approx(0.0)
    assert validation_average_precision(
        frames, [np.array([2.0, 1.0, 5.0])], 'night_stand', max_detections=2
    ) == pytest.approx(0.5)


def _xor_frames(rng: np.random.Generator, n: int) -> list:
    """One night stand per frame near the front wall, true (annotated) exactly when it stands in
    a bed XOR it runs along the wall: no linear function of ψ separates them."""
    frames = []
    for _ in range(n):
        x = rng.uniform(-1.2, 1.2)
        along = bool(rng.random() < 0.5)
        in_bed = bool(rng.random() < 0.5)
        yaw = (0.0 if along else np.pi / 2) + rng.normal(0.0, 0.1)
        stand = Cuboid('night_stand', [x, 0.6, 0.3], [0.5, 0.4, 0.6], yaw, rng.normal(0, 0.1))
        bed_xy = [x, 0.9] if in_bed else [-x, 3.0]
        bed = Cuboid('bed', [*bed_xy, 0.4], [2.0, 1.6, 0.8], 0.0, rng.normal(0, 0.1))
        truth = (
            [Cuboid('night_stand', stand.center_m, stand.size_m, yaw)] if along != in_bed else []
        )
        frames.append(([stand, bed], truth, ROOM))
    return frames


def test_a_validation_chosen_rbf_kernel_learns_what_no_linear_classifier_can(
    tmp_path: Path,
) -> None:
    rng = np.random.default_rng(4)
    train, validation, test = _xor_frames(rng, 600), _xor_frames(rng, 200), _xor_frames(rng, 200)
    examples = cascade_examples(train, CATEGORIES)
    params = CascadeTrainingParams(lam=1e-3, gammas=(0.03, 0.1, 0.3), fourier_features=256)
    model = train_cascade(
        examples, CATEGORIES, params=params, validation=validation, rng=np.random.default_rng(0)
    )
    table = model.metadata['validation_ap']['night_stand']
    assert set(table) == {'0', '0.03', '0.1', '0.3'} and 'bed' not in model.metadata.get(
        'validation_ap', {}
    )  # beds: no true example, no classifier
    assert model.gammas[0] == 0.0 and model.gammas[1] > 0
    assert max(table.values()) == table[f'{model.gammas[1]:g}'] > table['0'] + 20

    linear = train_cascade(
        examples, CATEGORIES, params=CascadeTrainingParams(lam=1e-3), rng=np.random.default_rng(0)
    )
    assert linear.fourier is None and linear.gammas == (0.0, 0.0)

    def test_ap(cascade: CascadeModel) -> float:
        scores = [cascade_scores(boxes, cascade, room) for boxes, _, room in test]
        pairs = [(boxes, truth) for boxes, truth, _ in test]
        return validation_average_precision(pairs, scores, 'night_stand', max_detections=5)

    assert test_ap(model) > 0.9 and test_ap(linear) < 0.75

    shutil.copy(REPO / 'models' / 'cog_bed.npz', tmp_path)
    shutil.copy(REPO / 'models' / 'cog_bed.json', tmp_path)
    npz, _ = save_cascade_model(tmp_path / 'cog_context_rbf', model)
    assert [m.category for m in load_models(tmp_path)] == ['bed']  # a cascade is no detector
    back = load_cascade_model(npz)
    assert back.gammas == model.gammas
    np.testing.assert_array_equal(back.fourier.directions, model.fourier.directions)
    boxes, _, room = test[0]
    np.testing.assert_array_equal(
        cascade_scores(boxes, back, room), cascade_scores(boxes, model, room)
    )


def test_kernel_training_and_model_errors() -> None:
    examples = cascade_examples(_xor_frames(np.random.default_rng(1), 50), CATEGORIES)
    with pytest.raises(InputError, match='validation frames'):
        train_cascade(
            examples,
            CATEGORIES,
            params=CascadeTrainingParams(gammas=(0.1,)),
            rng=np.random.default_rng(0),
        )
    with pytest.raises(InputError, match='gammas'):
        CascadeTrainingParams(gammas=(-0.1,))
    unannotated = [
        (boxes, [], room) for boxes, _, room in _xor_frames(np.random.default_rng(2), 20)
    ]
    blind = train_cascade(
        examples,
        CATEGORIES,
        params=CascadeTrainingParams(gammas=(0.1,), fourier_features=16),
        validation=unannotated,
        rng=np.random.default_rng(0),
    )  # no validation truth to choose by: the linear classifier
    assert blind.gammas == (0.0, 0.0) and np.any(blind.weights[1])
    assert blind.metadata['validation_ap']['night_stand'] == {'0': None, '0.1': None}
    dim = context_feature_dim(2, ContextFeatureParams())
    fourier = draw_fourier_features(dim, 8, rng=np.random.default_rng(0))
    weights, mean, scale = np.zeros((2, dim + 8)), np.zeros(dim), np.ones(dim)
    CascadeModel(('bed', 'chair'), weights, mean, scale, fourier=fourier, gammas=(0.0, 0.1))
    with pytest.raises(InputError, match=r'weights \(2, 46\)'):
        CascadeModel(('bed', 'chair'), weights[:, :dim], mean, scale, fourier=fourier)
    with pytest.raises(InputError, match='needs fourier features'):
        CascadeModel(('bed', 'chair'), weights[:, :dim], mean, scale, gammas=(0.0, 0.1))
