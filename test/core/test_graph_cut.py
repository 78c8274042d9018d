"""The binary graph cut: the exact minimum of small random energies, found by enumeration."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from cog_ros.core.errors import InputError
from cog_ros.core.scene_flow.graph_cut import EIGHT_NEIGHBOURS, edge_pairs, minimum_cut_labels


def _energy(labels, unary_0, unary_1, edges) -> float:
    total = float(np.where(labels, unary_1, unary_0).sum())
    for offset, weights in edges.items():
        ri, ci, rj, cj = edge_pairs(labels.shape, offset)
        total += float((np.maximum(weights, 0) * (labels[ri, ci] != labels[rj, cj])).sum())
    return total


def _random_edges(rng, shape, low=0.0):
    edges = {}
    for offset in EIGHT_NEIGHBOURS:
        ri, ci, _, _ = edge_pairs(shape, offset)
        edges[offset] = rng.uniform(low, 1.0, np.zeros(shape)[ri, ci].shape)
    return edges


def test_the_cut_is_the_global_minimum_of_every_small_energy() -> None:
    rng = np.random.default_rng(3)
    for _ in range(120):
        shape = (int(rng.integers(1, 4)), int(rng.integers(1, 4)))
        unary_0, unary_1 = rng.normal(size=shape), rng.normal(size=shape)
        edges = _random_edges(rng, shape, low=-0.3)  # negative weights are clipped to 0
        found = _energy(minimum_cut_labels(unary_0, unary_1, edges), unary_0, unary_1, edges)
        best = min(
            _energy(np.array(bits, bool).reshape(shape), unary_0, unary_1, edges)
            for bits in itertools.product((0, 1), repeat=shape[0] * shape[1])
        )
        assert found <= best + 1e-2  # energies are cut at a resolution of 1e-3 per edge


def test_smoothing_removes_isolated_noise_and_keeps_a_region() -> None:
    rng = np.random.default_rng(4)
    truth = np.zeros((40, 60), bool)
    truth[10:30, 15:45] = True
    flipped = truth ^ (rng.random(truth.shape) < 0.1)
    unary_0 = flipped.astype(float)  # label 0 costs 1 where the noisy observation says 1
    unary_1 = (~flipped).astype(float)
    alone = minimum_cut_labels(unary_0, unary_1, {})
    assert (alone == flipped).all()
    shape = truth.shape
    edges = {
        o: np.full(np.zeros(shape)[edge_pairs(shape, o)[:2]].shape, 0.4) for o in EIGHT_NEIGHBOURS
    }
    smooth = minimum_cut_labels(unary_0, unary_1, edges)
    wrong = smooth != truth
    assert wrong.mean() < 0.02 and (flipped != truth).mean() > 0.08
    near_border = np.zeros_like(truth)
    near_border[8:33, 13:48] = True
    near_border[13:27, 18:42] = False
    assert not (wrong & ~near_border).any()  # what smoothing gets wrong: the region's corners


def test_wrong_shapes_are_named() -> None:
    with pytest.raises(InputError, match='unary_1'):
        minimum_cut_labels(np.zeros((3, 4)), np.zeros((4, 3)), {})
    with pytest.raises(InputError, match=r'edge_weights\[\(0, 1\)\]'):
        minimum_cut_labels(np.zeros((3, 4)), np.zeros((3, 4)), {(0, 1): np.zeros((3, 4))})


def test_fixed_pixels_give_the_minimum_over_the_free_ones() -> None:
    rng = np.random.default_rng(5)
    for _ in range(60):
        shape = (int(rng.integers(2, 4)), int(rng.integers(2, 4)))
        unary_0, unary_1 = rng.normal(size=shape), rng.normal(size=shape)
        edges = _random_edges(rng, shape)
        fixed = rng.random(shape) < 0.4
        given = rng.random(shape) < 0.5
        found = minimum_cut_labels(unary_0, unary_1, edges, fixed=fixed, fixed_labels=given)
        assert (found[fixed] == given[fixed]).all()
        best = np.inf
        for bits in itertools.product((0, 1), repeat=int((~fixed).sum())):
            labels = given.copy()
            labels[~fixed] = np.array(bits, bool)
            best = min(best, _energy(labels, unary_0, unary_1, edges))
        assert _energy(found, unary_0, unary_1, edges) <= best + 1e-2
