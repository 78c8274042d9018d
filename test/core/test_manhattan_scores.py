"""The fast Manhattan-voxel scores equal the features' scores (thesis Sec. 3.2.1 voxels)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cog_ros.core.errors import InputError
from cog_ros.core.layout.hypotheses import LayoutHypotheses, enumerate_layouts
from cog_ros.core.layout.manhattan_scores import manhattan_voxel_scores
from cog_ros.core.layout.manhattan_voxels import (
    FEATURE_DIM,
    LayoutPoints,
    ManhattanVoxelParams,
    manhattan_voxel_features,
)


def _cloud(rng: np.random.Generator, n: int = 3000) -> LayoutPoints:
    points = np.column_stack(
        [rng.uniform(-3, 3, n), rng.uniform(-0.5, 5, n), rng.uniform(-0.2, 3.2, n)]
    )
    normals = rng.normal(size=(n, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    normals[: n // 10] = 0  # unknown normals count for density only
    return LayoutPoints(points, normals)


def _random_boxes(rng: np.random.Generator, k: int, step: float) -> LayoutHypotheses:
    """Boxes on the step grid anywhere, thin, huge or missing the points, 5 orientations."""
    lo = rng.integers(-60, 40, (k, 2))
    size = rng.integers(1, 50, (k, 2))
    orientation = rng.integers(0, 5, k)
    return LayoutHypotheses(
        orientation * math.pi / 5, orientation, lo[:, 0] * step, (lo[:, 0] + size[:, 0]) * step,
        lo[:, 1] * step, (lo[:, 1] + size[:, 1]) * step, np.ones(k), 0.0, 3.0, step,
    )  # fmt: skip


@pytest.mark.parametrize(('step', 'band'), [(0.1, 0.15), (0.2, 0.25), (0.1, 0.05), (0.1, 0.4)])
def test_scores_equal_the_features_times_the_weights(step: float, band: float) -> None:
    rng = np.random.default_rng(7)
    cloud = _cloud(rng)
    hyps = _random_boxes(rng, 600, step)
    params = ManhattanVoxelParams(wall_band_m=band)
    w = rng.normal(size=FEATURE_DIM)
    expected = manhattan_voxel_features(cloud, hyps, params=params).astype(np.float64) @ w
    scores = manhattan_voxel_scores(cloud, hyps, w, params=params)
    assert scores == pytest.approx(expected, abs=1e-7)


def test_scores_of_enumerated_hypotheses_and_the_cubical_path() -> None:
    rng = np.random.default_rng(3)
    cloud = _cloud(rng, 2000)
    hyps = enumerate_layouts(cloud.points_m)
    rows = rng.choice(len(hyps), 400, replace=False)
    w = rng.normal(size=FEATURE_DIM)
    for params in (ManhattanVoxelParams(), ManhattanVoxelParams(cubical=True)):
        scores = manhattan_voxel_scores(cloud, hyps, w, params=params)
        phi = manhattan_voxel_features(cloud, hyps, params=params, rows=rows)
        assert scores.shape == (len(hyps),)
        assert scores[rows] == pytest.approx(phi.astype(np.float64) @ w, abs=1e-6)


def test_wrong_weights_are_named() -> None:
    cloud = _cloud(np.random.default_rng(0), 10)
    with pytest.raises(InputError, match='w: expected 1872 weights'):
        manhattan_voxel_scores(cloud, enumerate_layouts(cloud.points_m), np.zeros(5))
