"""The Geom+HOG ablation (thesis Table 3.1): fixed 2D image-angle bins in the COG channels."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from cog_ros.core.cog.detector import annotate_frame
from cog_ros.core.cog.hypotheses import HypothesisParams, SizeTemplates, window_grid, window_grids
from cog_ros.core.cog.params import CogParams
from cog_ros.core.cog.training import TrainingParams
from cog_ros.core.errors import InputError
from cog_ros.core.synthetic.indoor.generate import (
    synthesize_indoor_frame,
    write_synthetic_indoor_frame,
)
from cog_ros.tools.eval_detection import eval_cog_command, node_detection_params
from cog_ros.tools.train_cog import train_cog_command

SEED = 11


def test_mirrored_grids_with_image_orientation_bins() -> None:
    """HOG-style bins do not turn with the yaw: mirroring permutes only the normal channels."""
    frame = synthesize_indoor_frame(SEED, 1, room_type='bedroom', image_scale=0.35).frame
    item = annotate_frame(
        frame, params=CogParams(), hypothesis_params=HypothesisParams(num_yaws=8)
    )
    scene = replace(item.scene, orientation_bins='image')
    params = CogParams(orientation_bins='image')
    hyp = HypothesisParams(num_yaws=4)
    sizes = SizeTemplates('chair', np.array([[0.6, 0.7, 0.8]]))
    grids = list(window_grids(scene, sizes, item.floor_z_m, params=params, hypothesis_params=hyp))
    w = np.random.default_rng(6).normal(size=params.descriptor_dim)
    for grid, yaw in zip(grids, hyp.yaws_rad()[[0, 2, 1, 3]]):
        if not grid.mirrored:
            continue
        alone = window_grid(
            scene, float(yaw), sizes.sizes_m[0], item.floor_z_m, params=params,
            hypothesis_params=hyp,
        )  # fmt: skip
        assert len(alone) > 10
        np.testing.assert_allclose(
            grid.features(np.arange(len(grid)), params=params),
            alone.features(np.arange(len(alone)), params=params),
            rtol=0,
            atol=1e-5,
        )
        np.testing.assert_allclose(
            grid.scores(w, params=params), alone.scores(w, params=params), atol=1e-4
        )


def test_train_and_eval_a_hog_model(tmp_path: Path) -> None:
    data = tmp_path / 'data'
    for i in range(3):
        result = synthesize_indoor_frame(SEED, i, room_type='bedroom', image_scale=0.25)
        write_synthetic_indoor_frame(data, result)
    first = replace(node_detection_params(), stage='first')  # these models have no cascade
    train_cog_command(
        data,
        ['bed'],
        tmp_path / 'hog',
        work=tmp_path / 'work_hog',
        max_frames=2,
        workers=1,
        progress=False,
        training=TrainingParams(rounds=1, epochs_per_round=2, feature_set='geom+hog'),
        params=CogParams(orientation_bins='image'),
        hypothesis_params=HypothesisParams(num_yaws=4),
    )
    hog_meta = json.loads((tmp_path / 'hog' / 'cog_bed.json').read_text())
    assert hog_meta['cog_params']['orientation_bins'] == 'image'
    assert eval_cog_command(data, tmp_path / 'hog', detection=first)['frames'] == 3
    with pytest.raises(InputError, match="needs orientation_bins 'image'"):
        hog_set = TrainingParams(feature_set='geom+hog')
        train_cog_command(data, ['bed'], tmp_path / 'models', training=hog_set, progress=False)
