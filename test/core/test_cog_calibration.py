"""Score calibration (fit, inverse, model files, calibrate command) and what is evaluated."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from cog_ros.core.cog.calibration import ScoreCalibration, fit_platt
from cog_ros.core.cog.detection import DetectionParams
from cog_ros.core.cog.detector import CogModel
from cog_ros.core.cog.hypotheses import HypothesisParams, SizeTemplates
from cog_ros.core.cog.model_io import load_cog_model, save_cog_model
from cog_ros.core.errors import InputError
from cog_ros.core.synthetic.indoor.generate import (
    synthesize_indoor_frame,
    write_synthetic_indoor_frame,
)
from cog_ros.tools.calibrate_cog import calibrate_cog_command
from cog_ros.tools.eval_detection import frame_loaders, run_detection

REPO = Path(__file__).resolve().parents[2]


def test_fit_recovers_a_known_logistic() -> None:
    rng = np.random.default_rng(0)
    scores = rng.normal(0, 2, 20000)
    truth = ScoreCalibration(1.7, -0.8)
    labels = rng.uniform(size=scores.size) < truth.confidence(scores)
    fit = fit_platt(scores, labels, source='test')
    assert fit.slope == pytest.approx(1.7, rel=0.08) and fit.offset == pytest.approx(
        -0.8, abs=0.08
    )
    # separable data: Platt's targets keep the slope finite
    separable = fit_platt(
        np.array([-2.0, -1.0, 1.0, 2.0]), np.array([0, 0, 1, 1], bool), source=''
    )
    assert math.isfinite(separable.slope) and separable.confidence(2.0) < 1.0
    with pytest.raises(InputError, match='true and false detections, got 0 and 2'):
        fit_platt(np.zeros(2), np.zeros(2, bool), source='')


def test_score_at_inverts_confidence() -> None:
    cal = ScoreCalibration(0.6, 0.3)
    for p in (0.01, 0.3, 0.5, 0.99):
        assert cal.confidence(cal.score_at(p)) == pytest.approx(p)
    assert cal.score_at(0.0) == -math.inf and cal.score_at(1.0) == math.inf
    assert ScoreCalibration().confidence(0.0) == 0.5
    assert cal.confidence(np.array([-1e6, 1e6])).tolist() == [0.0, 1.0]  # no overflow
    with pytest.raises(InputError, match='slope > 0'):
        ScoreCalibration(0.0, 1.0)


def test_model_files_keep_the_calibration_and_read_format_1(tmp_path: Path) -> None:
    model = CogModel('bed', np.zeros(7572), SizeTemplates('bed', [[2.0, 1.5, 0.6]]))
    calibrated = replace(model, calibration=ScoreCalibration(2.0, -1.0, 'unit test'))
    npz, meta = save_cog_model(tmp_path / 'bed', calibrated)
    assert load_cog_model(npz).calibration == calibrated.calibration
    doc = json.loads(meta.read_text())
    assert doc['format_version'] == 3
    del doc['calibration']
    meta.write_text(json.dumps({**doc, 'format_version': 1}))
    assert load_cog_model(npz).calibration == ScoreCalibration()


def test_calibrate_command_writes_fitted_models(tmp_path: Path) -> None:
    data = tmp_path / 'val'
    for index in range(3):
        write_synthetic_indoor_frame(
            data, synthesize_indoor_frame(21, index, room_type='bedroom', image_scale=0.3)
        )
    packaged = load_cog_model(REPO / 'models' / 'cog_bed.npz')
    small = replace(packaged, hypothesis_params=HypothesisParams(num_yaws=4))
    save_cog_model(tmp_path / 'in' / 'cog_bed', small)
    fits = calibrate_cog_command(data, tmp_path / 'in', out=tmp_path / 'out', stage='first')
    fit = fits['bed']
    assert fit['frames'] == 3 and fit['true_positives'] >= 1 and fit['false_positives'] >= 1
    model = load_cog_model(tmp_path / 'out' / 'cog_bed.npz')
    assert model.calibration.slope == pytest.approx(fit['slope'])
    assert model.metadata['calibration_fit']['frames'] == 3
    assert 'Platt fit on' in model.calibration.source
    np.testing.assert_array_equal(model.w, small.w)


def test_unannotated_frames_are_left_out_of_the_evaluation() -> None:
    votenet = REPO.parent / 'shared' / 'data' / 'sunrgbd' / 'votenet_rgbd'
    if not votenet.is_dir():
        pytest.skip(f'{votenet} not present')
    loaders = [(n, f) for n, f in frame_loaders(votenet, None) if n.endswith(('05', '11'))]
    assert [n for n, _ in loaders] == ['votenet_rgbd/000005', 'votenet_rgbd/000011']
    packaged = load_cog_model(REPO / 'models' / 'cog_bed.npz')
    model = replace(packaged, hypothesis_params=HypothesisParams(num_yaws=2))
    detections, truth, seconds = run_detection(
        loaders, [model], detection=DetectionParams(), progress=False
    )
    assert list(detections) == list(truth) == list(seconds) == ['votenet_rgbd/000005']
    assert [b.category for b in truth['votenet_rgbd/000005']] == ['bed']
