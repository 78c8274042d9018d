"""The second-stage context cascade: features, labels, training, model files, the pipeline."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from cog_ros.core.cog.calibration import ScoreCalibration
from cog_ros.core.cog.cascade import (
    CascadeExamples,
    CascadeModel,
    CascadeTrainingParams,
    cascade_labels,
    cascade_scores,
    second_stage,
    train_cascade,
)
from cog_ros.core.cog.cascade_io import load_cascade_model, save_cascade_model
from cog_ros.core.cog.context import (
    ContextFeatureParams,
    context_feature_dim,
    context_features,
    wall_distance_and_cosine,
)
from cog_ros.core.cog.detection import DetectionParams
from cog_ros.core.cog.hypotheses import HypothesisParams
from cog_ros.core.cog.model_io import load_cog_model
from cog_ros.core.cog.pipeline import detect_rgbd
from cog_ros.core.cog.scene_features import sunrgbd_rgbd
from cog_ros.core.errors import DatasetError, InputError
from cog_ros.core.scene3d import Cuboid, RoomLayout
from cog_ros.core.synthetic.indoor.generate import synthesize_indoor_frame

REPO = Path(__file__).resolve().parents[2]
ROOM = RoomLayout(np.array([[-2.0, 0.0], [2.0, 0.0], [2.0, 4.0], [-2.0, 4.0]]), -0.1, 2.5)


def _block(psi: np.ndarray, category_index: int) -> np.ndarray:
    """The 11 per-category columns of ψ (S1..S3 with products, two differences)."""
    start = 3 + 11 * category_index
    return psi[start : start + 11]


def test_context_features_of_a_bed_and_a_night_stand_inside_it() -> None:
    bed = Cuboid('bed', [0.0, 2.0, 0.5], [2.0, 1.0, 1.0], 0.0, 0.7)  # volume 2
    stand = Cuboid('night_stand', [0.5, 2.0, 0.25], [1.0, 1.0, 0.5], 0.0, -0.3)  # volume 0.5
    psi = context_features([bed, stand], ['bed', 'night_stand'], ROOM)
    assert psi.shape == (2, context_feature_dim(2, ContextFeatureParams()))
    np.testing.assert_allclose(psi[:, :3], [[1, 0.7, 0.49], [1, -0.3, 0.09]])
    # overlap 1 x 1 x 0.5 = 0.5 m³: for the bed S1 = 0.25, S2 = 1, IoU = 0.5 / 2 = 0.25
    np.testing.assert_allclose(
        _block(psi[0], 1),
        [0.25, 0.25 * -0.3, 0.25 * 0.7, 1.0, -0.3, 0.7, 0.25, 0.25 * -0.3, 0.25 * 0.7, 1.0, 1.0],
    )
    # the bed's own category: nothing else of it overlaps; it is the frame's best bed
    np.testing.assert_allclose(_block(psi[0], 0), np.zeros(11))
    np.testing.assert_allclose(
        _block(psi[1], 0),
        [1.0, 0.7, -0.3, 0.25, 0.175, -0.075, 0.25, 0.175, -0.075, -1.0, -1.0],
    )
    # night stand vs other night stands: none, so only the gap to the frame's best (itself)
    np.testing.assert_allclose(_block(psi[1], 1), np.zeros(11))
    # walls: the bed centre is 2 m from the nearest wall, the night stand 1.5 m (x = 2)
    centres = ContextFeatureParams().wall_centres_m()
    rbf = psi[:, 25 : 25 + len(centres)]
    assert centres[rbf[0].argmax()] == 2.0 and centres[rbf[1].argmax()] == 1.5
    assert rbf[0].max() == pytest.approx(1.0)
    np.testing.assert_allclose(psi[:, -2:], [[1.0, 0.0], [0.0, 0.0]])  # |cos A|, no-room bit


def test_context_features_without_room_or_boxes_and_bad_categories() -> None:
    bed = Cuboid('bed', [0.0, 2.0, 0.5], [2.0, 1.0, 1.0], 0.3, 0.7)
    psi = context_features([bed], ['bed', 'chair'], None)
    assert psi[0, -1] == 1.0 and not np.any(psi[0, 25:-1])
    missing = ContextFeatureParams().missing_score_ssvm
    assert _block(psi[0], 1)[-1] == pytest.approx(0.7 - missing)  # no chair in the frame
    assert context_features([], ['bed'], ROOM).shape == (
        0,
        context_feature_dim(1, ContextFeatureParams()),
    )
    with pytest.raises(InputError, match='sofa'):
        context_features([replace(bed, category='sofa')], ['bed'], ROOM)
    with pytest.raises(InputError, match='distinct'):
        context_features([bed], ['bed', 'bed'], ROOM)


def test_wall_distance_and_cosine_in_a_rotated_room() -> None:
    angle = 0.4
    rot = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    room = RoomLayout(ROOM.floor_polygon_xy_m @ rot.T, 0.0, 2.5)
    centre = rot @ np.array([1.5, 2.0])  # 0.5 m from the wall x = 2 (rotated)
    distance, cosine = wall_distance_and_cosine(centre[None], np.array([angle + np.pi / 2]), room)
    assert distance[0] == pytest.approx(0.5)
    assert cosine[0] == pytest.approx(1.0)  # heading along that wall


def test_cascade_labels_keep_each_truths_best_detection() -> None:
    truth = [
        Cuboid('bed', [0, 2, 0.5], [2, 1.6, 1], 0.0),
        Cuboid('chair', [2, 2, 0.4], [0.5, 0.5, 0.8], 0.0),
    ]
    boxes = [
        Cuboid('bed', [0.1, 2, 0.5], [2, 1.6, 1], 0.0, 0.2),  # best of the bed
        Cuboid('bed', [0.4, 2, 0.5], [2, 1.6, 1], 0.0, 0.9),  # a worse duplicate, higher score
        Cuboid('chair', [0, 2, 0.5], [2, 1.6, 1], 0.0, 0.5),  # on the bed: wrong category
        Cuboid('chair', [2.3, 2.3, 0.4], [0.5, 0.5, 0.8], 0.0, 0.1),  # IoU < 0.25
    ]
    np.testing.assert_array_equal(cascade_labels(boxes, truth), [True, False, False, False])
    assert not cascade_labels(boxes, []).any()


def _synthetic_examples(rng: np.random.Generator, n: int) -> CascadeExamples:
    """Truth depends on a context column only (S1 with a bed), not on the score z."""
    dim = context_feature_dim(2, ContextFeatureParams())
    x = rng.normal(size=(n, dim))
    x[:, 0] = 1.0
    s1_bed = 3
    is_true = x[:, s1_bed] + 0.3 * rng.normal(size=n) > 0.5
    return CascadeExamples(x, np.array(['night_stand'] * n, dtype=object), is_true)


def _auc(score: np.ndarray, is_true: np.ndarray) -> float:
    pos, neg = score[is_true], score[~is_true]
    return float((pos[:, None] > neg[None, :]).mean())


@pytest.mark.parametrize('loss', ['logistic', 'hinge'])
def test_trained_cascade_learns_what_the_first_stage_score_misses(loss: str) -> None:
    rng = np.random.default_rng(3)
    train, test = _synthetic_examples(rng, 1500), _synthetic_examples(rng, 500)
    model = train_cascade(
        train,
        ['bed', 'night_stand'],
        params=CascadeTrainingParams(loss=loss, lam=1e-3),
        rng=np.random.default_rng(0),
    )
    assert not np.any(model.weights[0])  # no bed examples: z' = 0 for beds
    z = test.features[:, 1]
    contextual = ((test.features - model.mean) / model.scale) @ model.weights[1]
    assert _auc(z, test.is_true) < 0.6
    assert _auc(z + contextual, test.is_true) > 0.95
    if loss == 'logistic':  # with a free constant, the fitted probabilities average to the rate
        xs = (train.features - model.mean) / model.scale
        p = 1 / (1 + np.exp(-(train.features[:, 1] + xs @ model.weights[1])))
        assert p.mean() == pytest.approx(train.is_true.mean(), abs=2e-3)
    with pytest.raises(InputError, match='no first-stage box'):
        train_cascade(
            CascadeExamples(
                np.zeros((0, train.features.shape[1])), np.array([]), np.array([], bool)
            ),
            ['bed', 'night_stand'],
            rng=rng,
        )


def _model(categories: tuple[str, ...], rng: np.random.Generator) -> CascadeModel:
    dim = context_feature_dim(len(categories), ContextFeatureParams())
    return CascadeModel(
        categories,
        rng.normal(size=(len(categories), dim)),
        rng.normal(size=dim),
        rng.uniform(0.5, 2.0, size=dim),
        calibration={categories[0]: ScoreCalibration(2.0, -0.5, 'test')},
        metadata={'note': 'unit test'},
    )


def test_cascade_model_files_round_trip_and_reject_bad_ones(tmp_path: Path) -> None:
    model = _model(('bed', 'chair'), np.random.default_rng(1))
    npz, meta = save_cascade_model(tmp_path / 'cog_context', model)
    back = load_cascade_model(npz)
    assert back.categories == model.categories and back.metadata == model.metadata
    for name in ('weights', 'mean', 'scale'):
        np.testing.assert_array_equal(getattr(back, name), getattr(model, name))
    assert back.calibration == model.calibration
    assert back.calibration_of('chair') == ScoreCalibration()
    boxes = [
        Cuboid('bed', [0, 2, 0.5], [2, 1.6, 1], 0.0, 0.4),
        Cuboid('chair', [1, 2, 0.4], [0.5, 0.5, 0.8], 1.0, -0.2),
    ]
    np.testing.assert_array_equal(
        cascade_scores(boxes, back, ROOM), cascade_scores(boxes, model, ROOM)
    )
    doc = json.loads(meta.read_text())
    meta.write_text(json.dumps({**doc, 'categories': ['bed']}))
    with pytest.raises(DatasetError, match='feature_dim'):
        load_cascade_model(npz)
    meta.write_text(json.dumps({**doc, 'format_version': 7}))
    with pytest.raises(DatasetError, match='format_version'):
        load_cascade_model(npz)
    meta.write_text(json.dumps(doc))
    npz.write_bytes(b'not a zip')
    with pytest.raises(DatasetError, match='not a cascade array file'):
        load_cascade_model(npz)
    with pytest.raises(InputError, match='scale'):
        replace(model, scale=np.zeros_like(model.scale))


def test_second_stage_keeps_the_best_confident_boxes_per_category() -> None:
    model = _model(('bed', 'chair'), np.random.default_rng(2))
    rng = np.random.default_rng(5)
    boxes = [
        Cuboid(
            c,
            [rng.uniform(-1, 1), rng.uniform(1, 3), 0.5],
            [1, 1, 1],
            rng.uniform(0, 3),
            rng.normal(),
        )
        for c in ['bed'] * 6 + ['chair'] * 6
    ]
    scores = cascade_scores(boxes, model, ROOM)
    kept = second_stage(boxes, model, ROOM, max_detections=3, min_confidence=0.3)
    raw = second_stage(boxes, model, ROOM, max_detections=3, min_confidence=0.3, confidence=False)
    assert [b.category for b in kept] == [b.category for b in raw]
    for category in ('bed', 'chair'):
        mine = [b for b in kept if b.category == category]
        calibration = model.calibration_of(category)
        expected = sorted(
            (calibration.confidence(s) for b, s in zip(boxes, scores) if b.category == category),
            reverse=True,
        )
        expected = [p for p in expected if p >= 0.3][:3]
        np.testing.assert_allclose([b.score for b in mine], expected)
    assert second_stage([], model, None, max_detections=3, min_confidence=0.0) == []
    floor = np.linspace(0.0, 0.99, len(boxes))
    lifted = second_stage(
        boxes, model, ROOM, max_detections=6, min_confidence=0.0, first_confidence=floor,
        keep_first_stage=True,
    )  # fmt: skip
    by_box = {tuple(b.center_m): b.score for b in lifted}  # the centres are all distinct
    for box, s, f in zip(boxes, scores, floor):
        expected = max(model.calibration_of(box.category).confidence(s), f)
        assert by_box[tuple(box.center_m)] == pytest.approx(expected)
    # a category the cascade was not trained for passes through with its first-stage
    # confidence and is no context for the others
    sofas = [replace(b, category='sofa') for b in boxes[:3]]
    mixed = second_stage(
        boxes + sofas, model, ROOM, max_detections=6, min_confidence=0.0,
        first_confidence=np.r_[floor, 0.7, 0.2, 0.9],
    )  # fmt: skip
    assert [b.score for b in mixed if b.category == 'sofa'] == [0.9, 0.7, 0.2]
    np.testing.assert_allclose(cascade_scores(boxes + sofas, model, ROOM)[: len(boxes)], scores)
    with pytest.raises(InputError, match='sofa'):
        second_stage(boxes + sofas, model, ROOM, max_detections=6, min_confidence=0.0)


def test_second_stage_drops_a_lifted_box_beside_a_more_confident_one() -> None:
    """The first stage's NMS (IoU 0.25) keeps a box overlapping its best one by 0.2; when the
    cascade lifts both, ``nms_iou`` drops the less confident — of its own category only."""
    model = _model(('bed', 'chair'), np.random.default_rng(2))
    best = Cuboid('bed', [0.0, 2.0, 0.5], [2.0, 1.0, 1.0], 0.0, 3.0)
    beside = replace(best, center_m=[4.0 / 3.0, 2.0, 0.5], score=2.0)  # IoU (2/3) / (10/3)
    apart = replace(best, center_m=[0.0, 3.5, 0.5], score=1.0)
    chair = Cuboid('chair', [0.5, 2.0, 0.5], [1.0, 1.0, 1.0], 0.0, 1.5)  # inside the bed
    boxes = [best, beside, apart, chair]
    everything = second_stage(boxes, model, ROOM, max_detections=5, min_confidence=0.0)
    assert len(everything) == 4
    by_centre = {tuple(b.center_m): b.score for b in everything}
    pair = sorted((best, beside), key=lambda b: -by_centre[tuple(b.center_m)])
    for threshold, expected in ((1.0, 4), (0.25, 4), (0.21, 4), (0.15, 3), (0.0, 3)):
        kept = second_stage(
            boxes, model, ROOM, max_detections=5, min_confidence=0.0, nms_iou=threshold
        )
        centres = [tuple(b.center_m) for b in kept]
        assert len(kept) == expected, threshold
        assert tuple(pair[0].center_m) in centres and tuple(apart.center_m) in centres
        assert (tuple(pair[1].center_m) in centres) == (expected == 4)
        assert [b.category for b in kept].count('chair') == 1


def test_a_box_inside_a_surer_box_of_another_category_loses_its_first_stage_floor() -> None:
    """keep_first_stage keeps a doubted chair at its first-stage confidence; with
    ``floor_inside`` the cascade's doubt stands where the chair lies inside a more confident
    bed, and nowhere else."""
    dim = context_feature_dim(2, ContextFeatureParams())
    weights = np.zeros((2, dim))
    weights[1, 0] = -50.0  # ψ[0] = 1: the cascade doubts every chair
    model = CascadeModel(('bed', 'chair'), weights, np.zeros(dim), np.ones(dim))
    bed = Cuboid('bed', [0.0, 2.0, 0.5], [2.0, 1.6, 1.0], 0.0, 3.0)
    weak_bed = Cuboid('bed', [0.0, 4.0, 0.5], [2.0, 1.6, 1.0], 0.0, -3.0)
    in_bed = Cuboid('chair', [0.3, 2.0, 0.4], [0.5, 0.5, 0.8], 0.0, 0.0)
    in_weak_bed = replace(in_bed, center_m=[0.3, 4.0, 0.4])
    apart = replace(in_bed, center_m=[1.5, 0.8, 0.4])
    boxes = [bed, weak_bed, in_bed, in_weak_bed, apart]
    first = np.array([1 / (1 + np.exp(-3.0)), 1 / (1 + np.exp(3.0)), 0.6, 0.6, 0.6])

    def chairs(**kwargs) -> list[tuple[float, ...]]:
        kept = second_stage(
            boxes, model, ROOM, max_detections=5, min_confidence=0.1, first_confidence=first,
            keep_first_stage=True, **kwargs,
        )  # fmt: skip
        return [tuple(b.center_m) for b in kept if b.category == 'chair']

    everyone = {tuple(b.center_m) for b in (in_bed, in_weak_bed, apart)}
    assert set(chairs()) == everyone
    assert set(chairs(floor_inside=0.5)) == everyone - {tuple(in_bed.center_m)}
    assert set(chairs(floor_inside=1.0)) == everyone


def test_pipeline_with_a_neutral_cascade_equals_the_first_stage() -> None:
    """Zero weights and identity maps: z + z' = z, so 'full' must keep exactly what 'first'
    keeps when the first stage hands over as many candidates as it would keep itself."""
    frame = synthesize_indoor_frame(8, 0, room_type='bedroom', image_scale=0.3).frame
    models = []
    for category in ('bed', 'night_stand'):
        packaged = load_cog_model(REPO / 'models' / f'cog_{category}.npz')
        models.append(
            replace(
                packaged,
                hypothesis_params=HypothesisParams(num_yaws=4),
                calibration=ScoreCalibration(),
            )
        )
    categories = ('bed', 'night_stand')
    dim = context_feature_dim(2, ContextFeatureParams())
    neutral = CascadeModel(categories, np.zeros((2, dim)), np.zeros(dim), np.ones(dim))
    # the same candidates in the same order; the re-ranked boxes' extra NMS is tested apart
    params = DetectionParams(
        max_detections=3, candidates=3, min_confidence=0.3, threads=1, published_nms_iou=1.0
    )
    inputs = sunrgbd_rgbd(frame)
    first = detect_rgbd(*inputs, models, params=replace(params, stage='first'))
    timings: dict[str, float] = {}
    full = detect_rgbd(*inputs, models, params=params, cascade=neutral, timings=timings)
    assert first and [(b.category, b.score) for b in full] == [
        (b.category, b.score) for b in first
    ]
    assert {'room', 'context'} <= set(timings)
    # a cascade that doubts every bed removes them at the same threshold
    doubt = np.zeros((2, dim))
    doubt[0, 0] = -50.0
    sceptic = CascadeModel(categories, doubt, np.zeros(dim), np.ones(dim))
    strict = replace(params, keep_first_stage=False)
    rescored = detect_rgbd(*inputs, models, params=strict, cascade=sceptic)
    assert 'bed' in {b.category for b in first}
    assert [b for b in rescored if b.category == 'bed'] == []
    assert [b.score for b in rescored] == [b.score for b in first if b.category != 'bed']
    # keep_first_stage (default): a doubting cascade cannot drop what the first stage publishes
    kept = detect_rgbd(*inputs, models, params=params, cascade=sceptic)
    assert [(b.category, b.score) for b in kept] == [(b.category, b.score) for b in first]
    with pytest.raises(InputError, match='stage'):
        DetectionParams(stage='second')


def test_train_context_then_calibrate_and_evaluate_the_full_pipeline(tmp_path: Path) -> None:
    from cog_ros.core.cog.model_io import save_cog_model
    from cog_ros.core.synthetic.indoor.generate import write_synthetic_indoor_frame
    from cog_ros.tools.calibrate_cog import calibrate_cog_command
    from cog_ros.tools.cli import main
    from cog_ros.tools.eval_detection import eval_cog_command

    data, models = tmp_path / 'frames', tmp_path / 'models'
    for index in range(3):
        frame = synthesize_indoor_frame(31, index, room_type='bedroom', image_scale=0.3)
        write_synthetic_indoor_frame(data, frame)
    for category in ('bed', 'night_stand', 'pillow'):  # pillow: searched on supports
        packaged = load_cog_model(REPO / 'models' / f'cog_{category}.npz')
        save_cog_model(
            models / f'cog_{category}',
            replace(packaged, hypothesis_params=replace(packaged.hypothesis_params, num_yaws=4)),
        )
    with pytest.raises(DatasetError, match='cog_context'):
        eval_cog_command(data, models)  # stage 'full' without a cascade
    out = models / 'cog_context'
    command = ['train', 'context', '--data', str(data), '--model', str(models), '-o', str(out)]
    command += ['--validation', str(data), '--gammas', '0.01', '--fourier-features', '64']
    assert main([*command, '--workers', '1']) == 0
    log = json.loads((models / 'cog_context.log.json').read_text())
    assert log['frames'] == 3 and set(log['examples']) == {'bed', 'night_stand', 'pillow'}
    assert log['validation_frames'] == 3 and set(log['gammas']) == set(log['examples'])
    assert log['small_objects']['categories'] == ['pillow']
    assert log['examples']['pillow']['true'] + log['examples']['pillow']['false'] > 0
    assert log['training']['gammas'] == [0.01]
    assert log['fingerprint']['detection']['time_budget_s'] == 0.0  # not load-dependent
    assert log['training']['loss'] == 'logistic' and log['training']['lam'] == 0.01
    work = models / 'cog_context.work'
    candidates = sorted((work / 'candidates').iterdir()) + sorted((work / 'small').iterdir())
    assert len(candidates) == 6 and len(list((work / 'validation_small').iterdir())) == 3
    stamps = [p.stat().st_mtime_ns for p in candidates]
    assert main([*command, '--workers', '1', '--resume']) == 0  # nothing to recompute
    assert [p.stat().st_mtime_ns for p in candidates] == stamps
    cascade = load_cascade_model(out)
    assert cascade.categories == ('bed', 'night_stand', 'pillow') and np.any(cascade.weights)
    assert cascade.feature_params.top_down_categories == ('pillow',)
    plain = models / 'plain' / 'cog_context'
    assert main([*command[:-8], '-o', str(plain), '--work', str(work), '--resume',
                 '--no-small-objects']) == 0  # fmt: skip
    assert load_cascade_model(plain).categories == ('bed', 'night_stand')
    assert cascade.fourier is not None and cascade.fourier.count == 64
    assert cascade.gammas == tuple(log['gammas'].values())
    assert 'logistic fit' in cascade.calibration_of('bed').source

    fits = calibrate_cog_command(data, models, stage='full')
    assert set(fits) <= {'bed', 'night_stand', 'pillow'} and fits['bed']['stage'] == 'full'
    calibrated = load_cascade_model(out)
    assert calibrated.calibration_of('bed').slope == pytest.approx(fits['bed']['slope'])
    np.testing.assert_array_equal(calibrated.weights, cascade.weights)
    packaged = load_cog_model(REPO / 'models' / 'cog_bed.npz')
    assert load_cog_model(models / 'cog_bed.npz').calibration == packaged.calibration

    report = eval_cog_command(data, models)
    assert report['stage'] == 'full' and report['frames'] == 3
    assert 0.0 <= report['AP']['bed'] <= 100.0


def test_node_loads_the_cascade_only_for_stage_full(tmp_path: Path) -> None:
    from cog_ros.core.cog.node_params import CogDetectorNodeParams
    from cog_ros.nodes.cog_detector import load_cascade

    full = CogDetectorNodeParams(categories=('bed',))
    assert full.detection.stage == 'full'
    packaged = load_cascade('', full, full.categories)
    assert packaged is not None and 'bed' in packaged.categories
    with pytest.raises(InputError, match=r'cog_context.*stage: first'):
        load_cascade(str(tmp_path), full, full.categories)  # a model folder without a cascade
    first = replace(full, detection=DetectionParams(stage='first'))
    assert load_cascade(str(tmp_path), first, first.categories) is None
    save_cascade_model(
        tmp_path / 'cog_context', _model(('bed', 'chair'), np.random.default_rng(0))
    )
    with pytest.raises(InputError, match='none of the detectors sofa'):
        load_cascade(str(tmp_path), full, ('sofa',))
    assert load_cascade(str(tmp_path), full, ('bed', 'sofa')).categories == ('bed', 'chair')
