"""The segmentation refinement CRF (thesis Eqs. 4.1-4.2 and §4.3's temporal terms): energy, exact
inference, S-SVM."""

from __future__ import annotations

import numpy as np
import pytest

from cog_ros.core.errors import InputError
from cog_ros.core.scene_flow.graph_cut import edge_pairs
from cog_ros.core.scene_flow.segment_crf import (
    CrfSettings,
    SecondFrameCue,
    crf_problem,
    energy_features,
    refine_with_crf,
    signed_distance_px,
    solve_crf,
    train_crf_weights,
)

SETTINGS = CrfSettings(
    margin_px=12, distance_scale_px=3.0, sigma_img=30.0, sigma_disp_px=2.0, band_px=1000.0
)


def _scene(rng: np.random.Generator):
    """A red box at 20 px disparity on a textured grey-green background at 8 px, and an initial
    mask that is the box moved by a few pixels (the instance a segmenter roughly found)."""
    h, w = 90, 160
    image = rng.integers(60, 140, (h, w, 3)).astype(np.uint8)
    image[..., 0] //= 2
    top, left = int(rng.integers(20, 35)), int(rng.integers(30, 60))
    box = np.zeros((h, w), bool)
    box[top : top + 30, left : left + 60] = True
    image[box] = rng.normal((200, 30, 30), 10, (int(box.sum()), 3)).clip(0, 255).astype(np.uint8)
    disparity = np.where(box, 20.0, 8.0).astype(np.float32)
    dy, dx = (int(v) for v in rng.integers(-4, 5, 2))
    initial = np.roll(box, (dy, dx), axis=(0, 1))
    return image, disparity, initial, box


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum() / (a | b).sum())


def _energy(problem, labels, lam) -> float:
    """E(s) written out term by term (the module doc's formula)."""
    s_hat, phi = problem.initial, problem.distance_feature
    total = float(((lam[0] + lam[1] * phi) * (s_hat & ~labels)).sum())
    total += float(((lam[2] + lam[3] * phi) * (~s_hat & labels)).sum())
    for offset, rho_img in problem.rho_img.items():
        ri, ci, rj, cj = edge_pairs(labels.shape, offset)
        weight = lam[4] + lam[5] * rho_img + lam[6] * problem.rho_disp[offset]
        total += float((weight * (labels[ri, ci] != labels[rj, cj])).sum())
    linked, cost = problem.second_frame, problem.match_cost
    total += lam[7] * np.count_nonzero(~labels & (linked == 1))
    total += lam[8] * np.count_nonzero(labels & (linked == 0))
    same = (linked >= 0) & (labels == (linked == 1))
    total += float(((lam[9] + lam[10] * cost) * same).sum())
    return total


def _cue(rng, box):
    """A second-frame segmentation at the flow matches: the true box with some pixels wrong
    and a band without matches (left the image)."""
    linked = np.where(box ^ (rng.random(box.shape) < 0.05), 1, 0).astype(np.int8)
    linked[:, :10] = -1
    return SecondFrameCue(linked, rng.random(box.shape).astype(np.float32))


def test_the_features_give_the_energy_and_the_cut_minimises_it() -> None:
    rng = np.random.default_rng(0)
    image, disparity, initial, box = _scene(rng)
    problem = crf_problem(image, initial, disparity, SETTINGS, second_frame=_cue(rng, box))
    lam = np.array([1.0, 0.5, 1.0, -0.8, 0.1, 1.5, 0.3, 0.4, 0.6, -0.2, 0.3])
    for labels in (
        problem.initial,
        box[problem.rows, problem.cols],
        rng.random(problem.initial.shape) < 0.5,
    ):
        assert energy_features(problem, labels) @ lam == pytest.approx(
            _energy(problem, labels, lam)
        )
    best = solve_crf(problem, lam)
    for other in (problem.initial, box[problem.rows, problem.cols]):
        assert _energy(problem, best, lam) <= _energy(problem, other, lam) + 1e-2
    # Loss-augmented: the minimum of E - (pixels labelled unlike the truth).
    truth = box[problem.rows, problem.cols]
    augmented = solve_crf(problem, lam, loss_target=truth)
    score = _energy(problem, augmented, lam) - np.count_nonzero(augmented != truth)
    assert score <= _energy(problem, best, lam) - np.count_nonzero(best != truth) + 1e-2


def test_the_signed_distance_is_positive_inside_and_negative_outside() -> None:
    mask = np.zeros((9, 9), bool)
    mask[2:7, 2:7] = True
    distance = signed_distance_px(mask)
    assert distance[4, 4] == pytest.approx(3.0, abs=0.1) and distance[0, 4] == pytest.approx(
        -2.0, abs=0.1
    )
    assert (distance[mask] > 0).all() and (distance[~mask] < 0).all()


def test_learned_weights_move_a_shifted_mask_onto_the_object() -> None:
    scenes = [_scene(np.random.default_rng(seed)) for seed in range(10, 20)]
    examples = []
    for image, disparity, initial, box in scenes[:6]:
        problem = crf_problem(image, initial, disparity, SETTINGS)
        examples.append((problem, box[problem.rows, problem.cols]))
    weights, result = train_crf_weights(
        examples, lam=1e-3, max_epochs=20, rng=np.random.default_rng(0)
    )
    assert result.duality_gaps[-1] < result.duality_gaps[0]
    before, after = [], []
    for image, disparity, initial, box in scenes[6:]:  # held out
        refined = refine_with_crf(image, initial, disparity, weights, SETTINGS)
        before.append(_iou(initial, box))
        after.append(_iou(refined, box))
    assert np.mean(before) < 0.85 and np.mean(after) > 0.97
    # Without the pairwise terms nothing pulls the border off the initial mask.
    image, disparity, initial, _ = scenes[6]
    unary_only = np.array([1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    assert (refine_with_crf(image, initial, disparity, unary_only, SETTINGS) == initial).all()


def test_bad_inputs_are_named() -> None:
    image, disparity, initial, _ = _scene(np.random.default_rng(1))
    with pytest.raises(InputError, match='at least one object pixel'):
        crf_problem(image, np.zeros_like(initial), disparity, SETTINGS)
    with pytest.raises(InputError, match='disparity'):
        crf_problem(image, initial, disparity[:, :10], SETTINGS)
    problem = crf_problem(image, initial, disparity, SETTINGS)
    with pytest.raises(InputError, match='11 values'):
        solve_crf(problem, np.zeros(7))
    assert not refine_with_crf(
        image, np.zeros_like(initial), disparity, np.ones(7), SETTINGS
    ).any()


def test_the_temporal_terms_fix_a_mask_that_no_image_edge_can() -> None:
    """A box with the background's texture (no colour or disparity edge at its border): only the
    second-frame segmentation at the flow matches says where it ends, and the S-SVM learns to
    trust it."""

    def scene(seed: int):
        rng = np.random.default_rng(seed)
        image, disparity, initial, box = _scene(rng)
        image = rng.integers(60, 140, image.shape).astype(np.uint8)
        disparity = np.full(box.shape, 8.0, np.float32)
        return image, disparity, initial, box, _cue(rng, box)

    scenes = [scene(seed) for seed in range(30, 40)]

    def train(with_cue: bool):
        examples = []
        for image, disparity, initial, box, cue in scenes[:6]:
            problem = crf_problem(
                image, initial, disparity, SETTINGS, second_frame=cue if with_cue else None
            )
            examples.append((problem, box[problem.rows, problem.cols]))
        return train_crf_weights(examples, lam=1e-3, max_epochs=20, rng=np.random.default_rng(0))[
            0
        ]

    scores = {}
    for with_cue in (False, True):
        weights = train(with_cue)
        scores[with_cue] = np.mean(
            [
                _iou(
                    refine_with_crf(
                        image, initial, disparity, weights, SETTINGS,
                        second_frame=cue if with_cue else None,
                    ),
                    box,
                )
                for image, disparity, initial, box, cue in scenes[6:]
            ]
        )  # fmt: skip
    before = np.mean([_iou(initial, box) for _, _, initial, box, _ in scenes[6:]])
    assert scores[False] < before + 0.03 and scores[True] > 0.95 > before
