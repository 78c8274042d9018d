"""Latent support surfaces (thesis §3.3.2): slice features, scoring, CCCP, model files, CLI."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from cog_ros.core.cog.binning import yaw_axes
from cog_ros.core.cog.calibration import ScoreCalibration
from cog_ros.core.cog.descriptor import cuboid_cells, cuboid_features
from cog_ros.core.cog.detection import DetectionParams
from cog_ros.core.cog.hypotheses import HypothesisParams
from cog_ros.core.cog.latent_surface import (
    LatentExample,
    LatentSurface,
    initial_surface,
    neutral_surface,
    support_height_m,
    surface_dim,
    surface_scores,
    surface_slices,
    train_latent_surface,
)
from cog_ros.core.cog.model_io import load_cog_model, model_paths, save_cog_model
from cog_ros.core.cog.params import CELL_CHANNELS, CogParams
from cog_ros.core.cog.pipeline import detect_rgbd, prepare_scenes
from cog_ros.core.cog.scene_features import sunrgbd_rgbd
from cog_ros.core.errors import DatasetError, InputError
from cog_ros.core.synthetic.indoor.generate import synthesize_indoor_frame

REPO = Path(__file__).resolve().parents[2]


def _bedroom():
    frame = synthesize_indoor_frame(8, 0, room_type='bedroom', image_scale=0.3).frame
    bed = next(b for b in frame.objects if b.category == 'bed')
    return frame, bed


def test_slices_are_the_descriptor_cells_finer_in_height() -> None:
    frame, bed = _bedroom()
    params = CogParams()
    model = load_cog_model(REPO / 'models' / 'cog_bed.npz')
    scene = next(iter(prepare_scenes(*sunrgbd_rgbd(frame), [model], max_depth_m=8.0).values()))
    n = params.cells_per_axis
    cubic = cuboid_cells(scene, [bed], (n, n, n), params=params)
    np.testing.assert_array_equal(
        cubic.reshape(1, -1), cuboid_features(scene, [bed], params=params)[:, : n**3 * 35]
    )
    slices = surface_slices(scene, [bed], params=params)
    assert slices.shape == (1, 7, n * n * CELL_CHANNELS)
    # a cell has density > 0 exactly where the box's points fall (half-open cells)
    local = scene.points_m @ yaw_axes(bed.yaw_rad).T - (
        bed.center_m @ yaw_axes(bed.yaw_rad).T - bed.size_m / 2
    )
    cell = np.floor(local / (bed.size_m / np.array([n, n, 7]))).astype(int)
    inside = np.all((cell >= 0) & (cell < [n, n, 7]), axis=1)
    counts = np.zeros((7, n, n))
    np.add.at(counts, (cell[inside, 2], cell[inside, 0], cell[inside, 1]), 1)
    density = slices[0].reshape(7, n, n, CELL_CHANNELS)[..., 0]
    assert counts.sum() > 50
    np.testing.assert_array_equal(density > 0, counts > 0)
    assert support_height_m(bed, 0) == pytest.approx(
        bed.center_m[2] - bed.size_m[2] / 2 + bed.size_m[2] / 14
    )
    with pytest.raises(InputError, match='shape'):
        cuboid_cells(scene, [bed], (n, 0, n), params=params)


def test_scores_take_the_best_height_and_reject_bad_shapes() -> None:
    d = CELL_CHANNELS
    w = np.zeros(surface_dim(1))
    w[0], w[1], w[1 + d + 3], w[-1] = 2.0, 1.0, 0.5, -1.0  # z scale, first channel, h = 3, bias
    model = LatentSurface(w)
    slices = np.zeros((2, 7, d))
    slices[0, 5, 0] = 3.0  # box 0: a strong surface at h = 5
    scores, heights = surface_scores(np.array([1.0, 0.0]), slices, model)
    np.testing.assert_allclose(scores, [2.0 + 3.0 - 1.0, 0.5 - 1.0])
    assert heights.tolist() == [5, 3]
    with pytest.raises(InputError, match='slices'):
        surface_scores(np.zeros(2), np.zeros((2, 6, d)), model)
    with pytest.raises(InputError, match='weights'):
        LatentSurface(np.zeros(surface_dim(1) + 1))


def _planted_examples(rng: np.random.Generator, n: int, pattern: np.ndarray):
    """Positives whose truth carries ``pattern`` at a random height in {1, 4} (z says nothing),
    negatives and candidates noise only."""
    d = len(pattern)
    out, planted = [], []
    for i in range(n):
        candidates = rng.normal(0.0, 0.3, (6, 7, d))
        z = rng.normal(0.0, 1.0, 6)
        if i % 3 == 2:
            out.append(LatentExample(z, candidates, np.ones(6)))
            planted.append(-1)
            continue
        h = int(rng.choice([1, 4]))
        truth = rng.normal(0.0, 0.3, (7, d))
        truth[h] += pattern
        loss = rng.uniform(0.8, 1.0, 6)
        out.append(LatentExample(z, candidates, loss, float(rng.normal()), truth))
        planted.append(h)
    return out, np.array(planted)


def test_cccp_learns_the_planted_surface_and_its_heights() -> None:
    rng = np.random.default_rng(3)
    params = CogParams(cells_per_axis=1)
    pattern = np.zeros(CELL_CHANNELS)
    pattern[[0, 4, 20]] = 1.0
    train, _ = _planted_examples(rng, 150, pattern)
    test, planted = _planted_examples(rng, 90, pattern)
    cuboid_w = np.zeros(params.descriptor_dim)
    cuboid_w[:CELL_CHANNELS] = pattern + rng.normal(0.0, 0.3, CELL_CHANNELS)  # "pre-trained"
    initial = initial_surface(cuboid_w, params, rng=rng)
    rounds: list[dict] = []
    result = train_latent_surface(
        train, initial, lam=0.01, rounds=6, epochs=40, rng=rng, on_round=rounds.append
    )
    assert rounds == result.rounds and result.converged
    assert result.rounds[-1]['primal'] <= result.rounds[0]['primal'] + 1e-9
    model = result.model
    hits, ranked = 0, 0
    positives = [(ex, h) for ex, h in zip(test, planted) if h >= 0]
    for ex, h in positives:
        truth_score, truth_h = surface_scores(np.array([ex.truth_z]), ex.truth_slices[None], model)
        hits += int(truth_h[0] == h)
        scores, _ = surface_scores(ex.candidate_z, ex.candidate_slices, model)
        ranked += int(truth_score[0] > scores.max())
    assert hits / len(positives) > 0.95
    assert ranked / len(positives) > 0.9
    negatives = [ex for ex, h in zip(test, planted) if h < 0]
    below = [
        surface_scores(ex.candidate_z, ex.candidate_slices, model)[0].max() < 0 for ex in negatives
    ]
    assert np.mean(below) > 0.8
    with pytest.raises(InputError, match='ground-truth'):
        train_latent_surface(negatives, initial, lam=0.01, rounds=1, epochs=1, rng=rng)
    # the regulariser pulls towards the first stage as it is: a huge lambda keeps it
    stiff = train_latent_surface(train, initial, lam=1e6, rounds=2, epochs=5, rng=rng).model
    np.testing.assert_allclose(stiff.w, neutral_surface(1).w, atol=1e-4)
    plain = train_latent_surface(
        train, initial, lam=1e6, rounds=2, epochs=5, rng=rng, centre=LatentSurface(0 * stiff.w)
    ).model
    np.testing.assert_allclose(plain.w, 0.0, atol=1e-4)


def _small_models(surface: bool = False):
    out = []
    for category in ('bed', 'night_stand'):
        packaged = load_cog_model(REPO / 'models' / f'cog_{category}.npz')
        model = replace(
            packaged,
            hypothesis_params=HypothesisParams(num_yaws=4),
            calibration=ScoreCalibration(),
        )
        if surface:
            w = np.zeros(surface_dim(model.params.cells_per_axis))
            w[0] = 1.0
            model = replace(model, surface=LatentSurface(w))
        out.append(model)
    return out


def test_a_neutral_latent_surface_keeps_the_first_stage_boxes() -> None:
    frame, _ = _bedroom()
    inputs = sunrgbd_rgbd(frame)
    params = DetectionParams(max_detections=3, candidates=6, min_confidence=0.3, stage='first')
    timings: dict[str, float] = {}
    first = detect_rgbd(*inputs, _small_models(), params=params)
    neutral = detect_rgbd(*inputs, _small_models(surface=True), params=params, timings=timings)
    assert first and [(b.category, b.score) for b in neutral] == [
        (b.category, b.score) for b in first
    ]
    assert 'surface' in timings
    # a model without one, scored with them, keeps its own box count
    mixed = [_small_models(surface=True)[0], _small_models()[1]]
    more = replace(params, min_confidence=0.0, max_detections=2)
    assert [b.category for b in detect_rgbd(*inputs, mixed, params=more)].count('night_stand') <= 2
    assert [b.category for b in detect_rgbd(*inputs, _small_models(), params=more)] == [
        b.category for b in detect_rgbd(*inputs, mixed, params=more)
    ]
    # a constant per-height bonus shifts every score and keeps the order
    shifted = []
    for m in _small_models(surface=True):
        w = np.array(m.surface.w)
        w[-1 - 7 :] += 0.25  # every height's indicator and the bias: + 0.5
        shifted.append(replace(m, surface=LatentSurface(w)))
    every = replace(params, min_confidence=0.0)
    lifted = detect_rgbd(*inputs, shifted, params=every, confidence=False)
    below = detect_rgbd(*inputs, _small_models(), params=every, confidence=False)
    assert [b.category for b in lifted] == [b.category for b in below]
    np.testing.assert_allclose([b.score for b in lifted], [b.score + 0.5 for b in below])


def test_model_files_keep_the_latent_surface_and_read_format_2(tmp_path: Path) -> None:
    model = _small_models(surface=True)[0]
    w = np.array(model.surface.w)
    w[5] = 0.75
    model = replace(model, surface=LatentSurface(w))
    npz, meta = save_cog_model(tmp_path / 'bed', model)
    loaded = load_cog_model(npz)
    assert loaded.surface is not None and loaded.surface.slices == 7
    np.testing.assert_array_equal(loaded.surface.w, w)
    doc = json.loads(meta.read_text())
    assert doc['format_version'] == 3 and doc['latent_surface'] == {'slices': 7}
    plain, plain_meta = save_cog_model(tmp_path / 'plain', replace(model, surface=None))
    doc2 = json.loads(plain_meta.read_text())
    del doc2['latent_surface']
    plain_meta.write_text(json.dumps({**doc2, 'format_version': 2}))
    assert load_cog_model(plain).surface is None
    meta.write_text(json.dumps({**doc, 'latent_surface': {'slices': 'seven'}}))
    with pytest.raises(DatasetError, match='latent_surface'):
        load_cog_model(npz)
    with pytest.raises(InputError, match='surface'):
        CogModel = type(model)
        CogModel('bed', model.w, model.templates, surface=LatentSurface(np.zeros(surface_dim(2))))


def test_train_support_then_evaluate_the_first_stage_with_surfaces(tmp_path: Path) -> None:
    from cog_ros.core.synthetic.indoor.generate import write_synthetic_indoor_frame
    from cog_ros.tools.cli import main
    from cog_ros.tools.eval_detection import eval_cog_command, node_detection_params
    from cog_ros.tools.train_support import LOG_NAME

    data, models, out = tmp_path / 'frames', tmp_path / 'models', tmp_path / 'latent'
    for index in range(3):
        frame = synthesize_indoor_frame(31, index, room_type='bedroom', image_scale=0.3)
        write_synthetic_indoor_frame(data, frame)
    for model in _small_models():
        save_cog_model(models / f'cog_{model.category}', model)
    command = ['train', 'support', '--data', str(data), '--model', str(models), '-o', str(out)]
    assert main([*command, '--workers', '1', '--rounds', '2', '--epochs-per-round', '5']) == 0
    log = json.loads((out / LOG_NAME).read_text())
    assert log['frames'] == 3 and set(log['categories']) <= {'bed', 'night_stand'}
    assert 'bed' in log['categories'] and log['categories']['bed']['positive'] >= 1
    trained = load_cog_model(out / 'cog_bed')
    assert trained.surface is not None and 'latent-surface' in trained.calibration.source
    np.testing.assert_array_equal(trained.w, load_cog_model(models / 'cog_bed').w)
    work = sorted((out.with_name('latent.work') / 'surfaces').iterdir())
    assert len(work) == 3
    stamps = [p.stat().st_mtime_ns for p in work]
    assert main([*command, '--workers', '1', '--rounds', '1', '--resume']) == 0
    assert [p.stat().st_mtime_ns for p in work] == stamps
    assert (
        main(['train', 'support', '--data', str(data), '--model', str(models), '-o', str(models)])
        == 2
    )
    first = replace(node_detection_params(), stage='first', threads=1)
    report = eval_cog_command(data, out, detection=first)
    assert report['frames'] == 3 and 0.0 <= report['AP']['bed'] <= 100.0
    assert model_paths(out / 'cog_night_stand')[0].is_file()


def test_the_packaged_latent_surface_folder_runs_the_node_pipeline() -> None:
    from cog_ros.core.cog.node_params import CogDetectorNodeParams
    from cog_ros.tools.eval_detection import load_models, load_stage_cascade

    folder = REPO / 'models' / 'latent_surfaces'
    # The documented opt-in is `-p model_dir:=.../latent_surfaces` alone: every default category.
    for category in CogDetectorNodeParams().categories:
        assert (folder / f'cog_{category}.npz').is_file(), category
    models = load_models(folder)
    large = [m for m in models if not m.on_supports]
    with_surface = {m.category for m in large if m.surface is not None}
    assert with_surface == {
        'bathtub', 'bed', 'bookshelf', 'chair', 'desk', 'dresser', 'night_stand', 'sofa',
        'table', 'toilet',
    }  # fmt: skip
    detection = DetectionParams(threads=1)
    cascade = load_stage_cascade(folder, detection, models)
    assert cascade is not None and set(cascade.categories) == with_surface
    frame, _ = _bedroom()
    fast = [replace(m, hypothesis_params=replace(m.hypothesis_params, num_yaws=4)) for m in models]
    boxes = detect_rgbd(*sunrgbd_rgbd(frame), fast, params=detection, cascade=cascade)
    assert all(0.0 <= b.score <= 1.0 for b in boxes)
    assert {b.category for b in boxes} <= {m.category for m in models}
