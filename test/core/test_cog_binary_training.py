"""The binary-SVM + hard-negative baseline: dual solver, negative mining, resumable rounds."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cog_ros.core.cog.binary_training import (
    BinaryTrainingParams,
    mine_negatives,
    solve_binary_svm,
    train_binary_category,
)
from cog_ros.core.cog.detector import AnnotatedScene, annotate_frame
from cog_ros.core.cog.hypotheses import HypothesisParams, SizeTemplates, window_grids
from cog_ros.core.cog.mining import window_truth_ious
from cog_ros.core.cog.params import CogParams
from cog_ros.core.cog.training import TrainingFrame
from cog_ros.core.errors import InputError
from cog_ros.core.synthetic.indoor.generate import synthesize_indoor_frame

PARAMS = CogParams()
HYP = HypothesisParams(num_yaws=4)


@pytest.fixture(scope='module')
def scenes() -> list[AnnotatedScene]:
    frames = [
        synthesize_indoor_frame(5, i, room_type='bedroom', image_scale=0.3).frame for i in range(3)
    ]
    return [annotate_frame(f, params=PARAMS, hypothesis_params=HYP) for f in frames]


def _beds(item: AnnotatedScene):
    return tuple(b for b in item.boxes if b.category == 'bed')


def test_dual_solver_separates_separable_data_with_unit_margins() -> None:
    rng = np.random.default_rng(0)
    x = np.column_stack([rng.normal(size=(200, 2)), np.ones(200)]).astype(np.float32)
    y = np.where(x[:, 0] + 0.5 * x[:, 1] > 0.2, 1.0, -1.0)
    x[:, 0] += 0.6 * y  # a clear gap between the classes
    w, alpha = solve_binary_svm(x, y, c=100.0, epochs=500, tolerance=1e-6, rng=rng)
    margins = y * (x @ w)
    assert margins.min() > 1 - 1e-3  # hard-margin solution: every point outside the margin
    assert np.all((alpha >= 0) & (alpha <= 100.0))
    np.testing.assert_allclose(w, (alpha * y) @ x, atol=1e-4)  # primal-dual consistency
    assert np.sum(alpha > 1e-9) < 50  # sparse: only support vectors
    with pytest.raises(InputError, match=r'\{-1, 1\}'):
        solve_binary_svm(x, np.zeros(200), c=1.0, epochs=1, tolerance=0, rng=rng)


def test_mined_negatives_never_overlap_a_truth(scenes: list[AnnotatedScene]) -> None:
    item = scenes[0]
    beds = _beds(item)
    assert beds
    templates = SizeTemplates.from_boxes('bed', list(beds))
    rng = np.random.default_rng(1)
    w = rng.normal(size=PARAMS.descriptor_dim)
    feats, keys = mine_negatives(
        item.scene, item.floor_z_m, beds, templates, w, count=15, max_iou=0.3, rng=rng,
        params=PARAMS, hypothesis_params=HYP,
    )  # fmt: skip
    assert feats.shape == (15, PARAMS.descriptor_dim) and len(set(keys.tolist())) == 15
    scores = feats.astype(np.float64) @ w
    assert np.all(np.diff(scores) <= 1e-6)  # hardest first
    best_allowed = -np.inf  # no allowed window outscores the 15th
    for grid in window_grids(item.scene, templates, item.floor_z_m, params=PARAMS,
                             hypothesis_params=HYP):  # fmt: skip
        if len(grid):
            ok = window_truth_ious(grid, beds, item.floor_z_m).max(axis=1) <= 0.3
            s = grid.scores(w, params=PARAMS)[ok]
            if len(s):
                best_allowed = max(best_allowed, float(np.sort(s)[-min(15, len(s))]))
    assert scores[-1] >= best_allowed - 1e-4 or scores[-1] == pytest.approx(best_allowed)


def test_binary_training_mines_harder_negatives_and_resumes(
    scenes: list[AnnotatedScene], tmp_path: Path
) -> None:
    frames = [
        TrainingFrame(str(k), _beds(s), lambda s=s: (s.scene, s.floor_z_m))
        for k, s in enumerate(scenes)
    ]
    templates = SizeTemplates.from_boxes('bed', [b for f in frames for b in f.truths])
    training = BinaryTrainingParams(rounds=3, negatives_per_frame=20, solver_epochs=60)
    kwargs = dict(params=PARAMS, hypothesis_params=HYP, training=training, seed=2)
    whole = train_binary_category(frames, 'bed', templates, tmp_path / 'whole', **kwargs)
    rounds = whole.log['rounds']
    assert [r['round'] for r in rounds] == [0, 1, 2]
    assert rounds[1]['violating_new_negatives'] > 0  # random negatives were not the hard ones
    assert rounds[-1]['negatives'] > rounds[0]['negatives']
    truths = [f.truths for f in frames]
    scores = [
        float(v) for s, t in zip(scenes, truths) for v in (
            annotate_frame_features(s, t) @ whole.w)
    ]  # fmt: skip
    assert np.mean(np.array(scores) > 0) >= 0.5  # most true beds score positive

    first = train_binary_category(
        frames, 'bed', templates, tmp_path / 'cut',
        **{**kwargs, 'training': BinaryTrainingParams(rounds=1, negatives_per_frame=20,
                                                      solver_epochs=60)},
    )  # fmt: skip
    assert len(first.log['rounds']) == 1
    resumed = train_binary_category(
        frames, 'bed', templates, tmp_path / 'cut', resume=True, **kwargs
    )  # fmt: skip
    np.testing.assert_allclose(resumed.w, whole.w, atol=1e-9)
    with pytest.raises(InputError, match='other frames or parameters'):
        train_binary_category(frames[:2], 'bed', templates, tmp_path / 'cut', resume=True,
                              **kwargs)  # fmt: skip


def annotate_frame_features(item: AnnotatedScene, truths) -> np.ndarray:
    from cog_ros.core.cog.descriptor import cuboid_features

    return cuboid_features(item.scene, list(truths), params=PARAMS).astype(np.float64)
