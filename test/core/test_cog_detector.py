from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from cog_ros.core.cog.cell_volume import accumulate_cell_volume, window_features
from cog_ros.core.cog.detection import (
    DetectionParams,
    detect_cuboids,
)
from cog_ros.core.cog.detector import (
    AnnotatedScene,
    CogModel,
    annotate_frame,
    train_cog_model,
)
from cog_ros.core.cog.hypotheses import (
    HypothesisParams,
    SizeTemplates,
    generate_windows,
    scene_floor_z,
    window_grid,
    window_grids,
    yaw_points,
)
from cog_ros.core.cog.model_io import load_cog_model, model_paths, save_cog_model
from cog_ros.core.cog.params import LAYOUT_RBF_DIM, CogParams
from cog_ros.core.cog.pipeline import detect_sunrgbd_frame
from cog_ros.core.cog.training import TrainingParams
from cog_ros.core.cog.window_grid import mirrored_grid
from cog_ros.core.datasets.sunrgbd import SunRgbdFrame
from cog_ros.core.errors import DatasetError, InputError
from cog_ros.core.metrics.sunrgbd import average_precision, cuboid_iou_matrix
from cog_ros.core.scene3d import Cuboid
from cog_ros.core.synthetic.indoor.generate import (
    synthesize_indoor_frame,
    write_synthetic_indoor_frame,
)
from cog_ros.tools.eval_detection import eval_cog_command, node_detection_params
from cog_ros.tools.train_cog import train_cog_command

SEED = 11
TRAIN, TEST = range(6), range(6, 10)
SCALE = 0.35
PARAMS = CogParams()
HYP = HypothesisParams(num_yaws=8)


def _bed(boxes: tuple[Cuboid, ...]) -> list[Cuboid]:
    return [b for b in boxes if b.category == 'bed']


@pytest.fixture(scope='module')
def frames() -> list[SunRgbdFrame]:
    return [
        synthesize_indoor_frame(SEED, i, room_type='bedroom', image_scale=SCALE).frame
        for i in [*TRAIN, *TEST]
    ]


@pytest.fixture(scope='module')
def scenes(frames: list[SunRgbdFrame]) -> list[AnnotatedScene]:
    return [annotate_frame(f, params=PARAMS, hypothesis_params=HYP) for f in frames]


@pytest.fixture(scope='module')
def bed_model(scenes: list[AnnotatedScene]) -> CogModel:
    model, outcome = train_cog_model(
        scenes[: len(TRAIN)],
        'bed',
        params=PARAMS,
        hypothesis_params=HYP,
        training=TrainingParams(rounds=4, epochs_per_round=6),
    )
    gaps = [p['duality_gap'] for p in outcome.log['passes']]
    assert len(gaps) == 4 and gaps[0] == pytest.approx(1.0) and gaps[-1] < 0.5 * gaps[0]
    assert all(g >= -1e-9 for g in gaps)
    return model


def test_size_templates_are_quantile_combinations() -> None:
    boxes = [
        Cuboid('chair', [0, 2, 0], [0.5 + 0.1 * i, 0.4 + 0.1 * i, 0.9], 0.0) for i in range(5)
    ]
    templates = SizeTemplates.from_boxes(
        'chair',
        boxes,
        width_quantiles=(0.0, 0.5, 1.0),
        depth_quantiles=(0.5,),
        height_quantiles=(0.5,),
    )
    np.testing.assert_allclose(
        templates.sizes_m, [[0.7, 0.4, 0.9], [0.7, 0.6, 0.9], [0.7, 0.8, 0.9]]
    )
    with pytest.raises(InputError, match='at least one'):
        SizeTemplates.from_boxes('chair', [])
    with pytest.raises(InputError, match='width_quantiles'):
        SizeTemplates.from_boxes('chair', boxes, width_quantiles=(1.5,))
    with pytest.raises(InputError, match=r'shape \(K>=1, 3\)'):
        SizeTemplates('chair', np.zeros((0, 3)))


def test_clustered_templates_cover_every_mode_of_a_bimodal_size_distribution() -> None:
    rng = np.random.default_rng(4)
    low = [[0.36, 0.95, 0.95]] * 30
    tall = [[0.38, 1.0, 1.85]] * 50
    sizes = np.array(low + tall) * rng.uniform(0.97, 1.03, size=(80, 3))
    boxes = [Cuboid('bookshelf', [0, 2, 0], s, 0.0) for s in sizes]
    templates = SizeTemplates.clustered('bookshelf', boxes, count=2)
    np.testing.assert_allclose(templates.sizes_m, [low[0], tall[0]], rtol=0.03)
    assert len(SizeTemplates.clustered('bookshelf', boxes[:1], count=4).sizes_m) == 1
    medians = SizeTemplates.from_boxes('bookshelf', boxes).sizes_m[:, 2]
    assert np.all(np.abs(medians - 1.85) < 0.1)  # the quantile grid misses the low shelves
    with pytest.raises(InputError, match='count'):
        SizeTemplates.clustered('bookshelf', boxes, count=0)


def test_floor_height_from_layout_or_points(
    scenes: list[AnnotatedScene], frames: list[SunRgbdFrame]
) -> None:
    scene = scenes[0].scene
    layout = frames[0].layout
    assert layout is not None
    assert scene_floor_z(scene, layout_floor_z_m=-1.25) == -1.25
    assert abs(scene_floor_z(scene) - layout.floor_z_m) < 0.05


def _visible_footprint(box: Cuboid, scene) -> np.ndarray:
    """(2,) fraction of the box's depth and width spanned by the scene points inside it."""
    points = scene.points_m[box.contains(scene.points_m)][:, :2] - box.center_m[:2]
    if len(points) == 0:
        return np.zeros(2)
    local = points @ box.axes_xy().T
    return (local.max(axis=0) - local.min(axis=0)) / box.size_m[:2]


def test_hypotheses_contain_a_window_close_to_each_bed(scenes: list[AnnotatedScene]) -> None:
    """Every bed seen over most of its footprint (points spanning >= 60 % of its depth and
    width) has a window of its size with IoU > 0.5; a bed cut off by the image border can lie
    beyond the grid, which spans the visible points plus a margin."""
    checked = 0
    for item in scenes:
        for bed in _bed(item.boxes):
            if np.any(_visible_footprint(bed, item.scene) < 0.6):
                continue
            templates = SizeTemplates('bed', bed.size_m[None])
            grids = list(
                window_grids(
                    item.scene,
                    templates,
                    item.floor_z_m,
                    params=PARAMS,
                    hypothesis_params=HypothesisParams(),
                )
            )
            assert len(grids) == 16
            best = max(
                cuboid_iou_matrix(g.cuboids(np.arange(len(g))), [bed]).max()
                for g in grids
                if len(g)
            )
            assert best > 0.5
            checked += 1
    assert checked >= 5


def test_grid_scores_equal_descriptor_dot_products(scenes: list[AnnotatedScene]) -> None:
    item = scenes[0]
    templates = SizeTemplates('night_stand', np.array([[0.45, 0.45, 0.6]]))
    grid = max(
        window_grids(item.scene, templates, item.floor_z_m, params=PARAMS, hypothesis_params=HYP),
        key=len,
    )
    assert len(grid) > 20
    assert np.all(grid.starts[:, 2] == 0)
    w = np.random.default_rng(4).normal(size=PARAMS.descriptor_dim)
    direct = grid.features(np.arange(len(grid)), params=PARAMS).astype(np.float64) @ w
    np.testing.assert_allclose(grid.scores(w, params=PARAMS), direct, rtol=1e-5, atol=1e-4)
    boxes = grid.cuboids(np.arange(len(grid)))
    np.testing.assert_allclose([b.z_min_m for b in boxes], item.floor_z_m, atol=1e-9)
    assert np.all(grid.points >= HYP.min_window_points)


@pytest.mark.parametrize(
    'params',
    [PARAMS, CogParams(cells_per_axis=3, heading_cells=1), CogParams(layout_rbf=True)],
    ids=['6x6x6', '1x3x3', 'layout'],
)
def test_shared_yaw_points_give_the_per_size_results(
    scenes: list[AnnotatedScene], params: CogParams
) -> None:
    item = scenes[1]
    sizes = SizeTemplates('chair', np.array([[0.5, 0.45, 0.8], [0.6, 0.7, 0.8], [0.4, 0.5, 1.0]]))
    hyp = HypothesisParams(num_yaws=4)
    shared = list(
        window_grids(item.scene, sizes, item.floor_z_m, params=params, hypothesis_params=hyp)
    )
    w = np.random.default_rng(5).normal(size=params.descriptor_dim)
    assert len(shared) == 12 and sum(len(g) for g in shared) > 100
    yaw_order = [0, 2, 1, 3]  # each binned yaw, then its opposite mirrored from it
    for g, grid in enumerate(shared):
        yaw, k = float(hyp.yaws_rad()[yaw_order[g // 3]]), g % 3
        alone = window_grid(
            item.scene, yaw, sizes.sizes_m[k], item.floor_z_m, params=params, hypothesis_params=hyp
        )
        assert grid.template == k and grid.yaw_rad == yaw and grid.mirrored == (g // 3 % 2 == 1)
        np.testing.assert_array_equal(grid.starts, alone.starts)
        np.testing.assert_array_equal(grid.points, alone.points)
        if grid.mirrored:  # the same cells binned from the other end: equal up to rounding
            np.testing.assert_allclose(grid.centers_m, alone.centers_m, rtol=0, atol=1e-9)
            np.testing.assert_allclose(grid.view, alone.view, rtol=0, atol=1e-6)
            np.testing.assert_allclose(
                grid.scores(w, params=params), alone.scores(w, params=params), atol=1e-4
            )
            np.testing.assert_allclose(
                grid.features(np.arange(len(grid)), params=params),
                alone.features(np.arange(len(alone)), params=params),
                rtol=0,
                atol=1e-5,
            )
            continue
        np.testing.assert_array_equal(grid.volume.cells, alone.volume.cells)
        np.testing.assert_array_equal(grid.volume.origin_q, alone.volume.origin_q)
        np.testing.assert_array_equal(grid.centers_m, alone.centers_m)
        np.testing.assert_array_equal(
            grid.scores(w, params=params), alone.scores(w, params=params)
        )
        if len(grid):
            direct = window_features(grid.volume, grid.starts, params=params).astype(np.float64)
            if params.layout_rbf:  # the grid fills in the layout RBFs of its windows
                direct[:, -1 - LAYOUT_RBF_DIM : -1] = grid.view[:, -LAYOUT_RBF_DIM:]
            np.testing.assert_allclose(
                grid.scores(w, params=params), direct @ w, rtol=1e-5, atol=1e-4
            )
    other = yaw_points(item.scene, 0.3)
    with pytest.raises(InputError, match=r'points: expected .* at yaw 0.0, got .* at yaw 0.3'):
        window_grid(item.scene, 0.0, sizes.sizes_m[0], item.floor_z_m, points=other)
    with pytest.raises(InputError, match=r'bins: expected the bins .* at yaw 0.0, got'):
        accumulate_cell_volume(item.scene, 0.0, np.full(3, 0.1), bins=other.bins)
    with pytest.raises(InputError, match=r'points: expected the points of this \d+-point scene'):
        window_grid(scenes[2].scene, 0.3, sizes.sizes_m[0], item.floor_z_m, points=other)
    with pytest.raises(InputError, match=r'yaw_rad: expected the opposite of 0.0'):
        mirrored_grid(shared[0], 1.0)
    with pytest.raises(InputError, match='got a mirrored one'):
        mirrored_grid(shared[3], 0.0)


def test_generate_windows_chunks(scenes: list[AnnotatedScene]) -> None:
    item = scenes[0]
    templates = SizeTemplates('bed', np.array([[2.0, 1.6, 0.6]]))
    hyp = HypothesisParams(num_yaws=2)
    total = sum(
        len(g)
        for g in window_grids(
            item.scene, templates, item.floor_z_m, params=PARAMS, hypothesis_params=hyp
        )
    )
    chunks = list(
        generate_windows(
            item.scene,
            templates,
            params=PARAMS,
            hypothesis_params=hyp,
            floor_z_m=item.floor_z_m,
            chunk=7,
        )
    )
    assert sum(len(c) for c, _ in chunks) == total > 0
    assert all(len(c) == len(f) <= 7 for c, f in chunks)
    assert all(f.shape[1] == PARAMS.descriptor_dim for _, f in chunks)
    assert {c[0].category for c, _ in chunks} == {'bed'}
    with pytest.raises(InputError, match='chunk'):
        next(generate_windows(item.scene, templates, chunk=0))


def test_trained_bed_detector_finds_held_out_beds(
    bed_model: CogModel, scenes: list[AnnotatedScene]
) -> None:
    held_out = scenes[len(TRAIN) :]
    truth = [_bed(s.boxes) for s in held_out]
    assert sum(map(len, truth)) >= 2
    detections = [detect_cuboids(s.scene, bed_model, floor_z_m=s.floor_z_m) for s in held_out]
    assert all(d and all(b.category == 'bed' for b in d) for d in detections)
    assert all(np.all(np.diff([b.score for b in d]) <= 0) for d in detections)
    ap = average_precision(detections, truth, category='bed').ap
    # the same pipeline with random weights: the learned w must do much better
    rng = np.random.default_rng(1)
    random_model = CogModel(
        'bed', rng.normal(size=PARAMS.descriptor_dim), bed_model.templates, PARAMS, HYP
    )
    chance = [detect_cuboids(s.scene, random_model, floor_z_m=s.floor_z_m) for s in held_out]
    chance_ap = average_precision(chance, truth, category='bed').ap
    assert ap > 0.5 and ap > chance_ap + 0.3
    top_hits = [cuboid_iou_matrix(d[:1], t).max() > 0.25 for d, t in zip(detections, truth) if t]
    assert np.mean(top_hits) >= 0.5


def test_frame_pipeline_runs_every_model(bed_model: CogModel, frames: list[SunRgbdFrame]) -> None:
    stand = CogModel(
        'Night Stand', bed_model.w, SizeTemplates('night_stand', [[0.4, 0.4, 0.6]]), PARAMS, HYP
    )
    found = detect_sunrgbd_frame(
        frames[-1], [bed_model, stand], params=DetectionParams(max_detections=3)
    )
    assert [b.category for b in found] == ['bed'] * 3 + ['night_stand'] * 3
    alone = detect_sunrgbd_frame(frames[-1], [stand], params=DetectionParams(max_detections=3))
    assert [(b.score, b.yaw_rad) for b in alone] == [(b.score, b.yaw_rad) for b in found[3:]]
    one_thread = detect_sunrgbd_frame(
        frames[-1], [bed_model, stand], params=DetectionParams(max_detections=3, threads=1)
    )
    assert [(b.score, b.yaw_rad, tuple(b.center_m)) for b in one_thread] == [
        (b.score, b.yaw_rad, tuple(b.center_m)) for b in found
    ]
    none = DetectionParams(max_detections=0)
    assert detect_sunrgbd_frame(frames[-1], [bed_model], params=none) == []


def test_model_round_trip_and_errors(
    bed_model: CogModel, scenes: list[AnnotatedScene], tmp_path: Path
) -> None:
    model = CogModel(
        bed_model.category,
        bed_model.w,
        bed_model.templates,
        PARAMS,
        HYP,
        {'note': 'test', 'gaps': [0.5, 0.1]},
    )
    npz, meta = save_cog_model(tmp_path / 'bed', model)
    assert (npz.name, meta.name) == ('bed.npz', 'bed.json')
    loaded = load_cog_model(npz)
    np.testing.assert_array_equal(loaded.w, model.w)
    np.testing.assert_array_equal(loaded.templates.sizes_m, model.templates.sizes_m)
    assert (loaded.params, loaded.hypothesis_params) == (PARAMS, HYP)
    assert loaded.metadata == model.metadata and loaded.category == 'bed'
    item = scenes[-1]
    a = detect_cuboids(item.scene, model, floor_z_m=item.floor_z_m, max_detections=5)
    b = detect_cuboids(item.scene, loaded, floor_z_m=item.floor_z_m, max_detections=5)
    assert [x.score for x in a] == [x.score for x in b]
    assert model_paths(tmp_path / 'bed.json') == (npz, meta)

    doc = json.loads(meta.read_text())
    meta.write_text(json.dumps({**doc, 'format_version': 99}))
    with pytest.raises(DatasetError, match=r'format_version 3 \(or 1, 2\), got 99'):
        load_cog_model(npz)
    meta.write_text(json.dumps({**doc, 'feature_dim': 12}))
    with pytest.raises(DatasetError, match='feature_dim 12 does not match'):
        load_cog_model(npz)
    meta.write_text(json.dumps(doc))
    np.savez(npz, w=np.zeros(5), template_sizes_m=model.templates.sizes_m)
    with pytest.raises(DatasetError, match=r'expected w of shape \(7572,\), got \(5,\)'):
        load_cog_model(npz)
    with pytest.raises(DatasetError, match='model file not found'):
        load_cog_model(tmp_path / 'missing')
    with pytest.raises(InputError, match='expected 7572 weights'):
        CogModel('bed', np.zeros(3), model.templates)


def test_train_and_eval_commands(tmp_path: Path) -> None:
    data = tmp_path / 'data'
    for i in range(3):
        result = synthesize_indoor_frame(SEED, i, room_type='bedroom', image_scale=0.25)
        write_synthetic_indoor_frame(data, result)
    models = tmp_path / 'models'
    train_cog_command(
        data,
        ['bed'],
        models,
        work=tmp_path / 'work',
        max_frames=2,
        seed=0,
        workers=1,
        progress=False,
        training=TrainingParams(rounds=2, epochs_per_round=2),
        hypothesis_params=HypothesisParams(num_yaws=4),
    )
    meta = json.loads((models / 'cog_bed.json').read_text())
    assert meta['metadata']['frames_read'] == 2 and len(meta['metadata']['passes']) == 2
    log = json.loads((tmp_path / 'work' / 'bed' / 'log.json').read_text())
    assert len(log['epochs']) == 2 and log['duality_gap'] == meta['metadata']['duality_gap']
    first = replace(node_detection_params(), stage='first')  # these models have no cascade
    report = eval_cog_command(
        data, models, max_frames=None, json_out=tmp_path / 'ap.json', detection=first
    )
    assert report['frames'] == 3 and set(report['AP']) == set(report['categories']) == {'bed'}
    assert report['categories']['bed']['num_gt'] >= 2
    assert 0.0 <= report['AP']['bed'] <= 100.0 and report['mAP'] == report['AP']['bed']
    assert report['mAP10'] == report['mAP'] and report['mAP_small'] is None
    missing = report['AP_without_model']  # mAP(19): no model = AP 0 where annotated
    assert len(missing) == 18 and {ap for ap in missing.values() if ap is not None} <= {0.0}
    annotated = sum(ap is not None for ap in missing.values())
    assert report['mAP19'] == pytest.approx(report['AP']['bed'] / (1 + annotated))
    assert report['frames_over_time_budget'] == []
    rushed = replace(first, time_budget_s=1e-9)  # only the first yaw of each frame runs
    late = eval_cog_command(data, models, detection=rushed)['frames_over_time_budget']
    assert len(late) == 3
    assert json.loads((tmp_path / 'ap.json').read_text())['frames'] == 3
    with pytest.raises(DatasetError, match=r'no .* box'):
        train_cog_command(
            data, ['toilet'], models, max_frames=1, seed=0, workers=1, progress=False
        )
    baseline = train_cog_command(
        data,
        ['bed'],
        tmp_path / 'binary',
        work=tmp_path / 'work',  # the prepared features are shared with the S-SVM run
        max_frames=2,
        workers=1,
        progress=False,
        solver='binary',
        training=TrainingParams(rounds=2),
        hypothesis_params=HypothesisParams(num_yaws=4),
    )
    assert [r['round'] for r in baseline['bed']['rounds']] == [0, 1]
    assert (tmp_path / 'work' / 'bed_binary' / 'log.json').exists()
    assert eval_cog_command(data, tmp_path / 'binary', detection=first)['frames'] == 3
    with pytest.raises(DatasetError, match='cog_context'):
        eval_cog_command(data, tmp_path / 'binary')  # the node's default stage: full
    with pytest.raises(InputError, match='solver'):
        train_cog_command(data, ['bed'], models, solver='svm', progress=False)
    with pytest.raises(InputError, match='binary solver learns from every descriptor entry'):
        geom = TrainingParams(feature_set='geom')
        train_cog_command(data, ['bed'], models, solver='binary', training=geom, progress=False)


def test_training_leaves_out_frames_without_depth_points(tmp_path: Path, capsys) -> None:
    data = tmp_path / 'data'
    for i in range(3):
        result = synthesize_indoor_frame(SEED, i, room_type='bedroom', image_scale=0.25)
        if i == 1:  # a frame whose depth is entirely missing: nothing to learn from
            frame = replace(result.frame, depth_mm=np.zeros_like(result.frame.depth_mm))
            result = replace(result, frame=frame)
        write_synthetic_indoor_frame(data, result)
    logs = train_cog_command(
        data,
        ['bed'],
        tmp_path / 'models',
        work=tmp_path / 'work',
        workers=1,
        progress=False,
        training=TrainingParams(rounds=1),
        hypothesis_params=HypothesisParams(num_yaws=4),
    )
    index = json.loads((tmp_path / 'work' / 'scenes' / 'index.json').read_text())['frames']
    assert sorted(e['points'] == 0 for e in index.values()) == [False, False, True]
    assert logs['bed']['frames'] <= 2
    assert '1 frame(s) without valid depth points left out' in capsys.readouterr().out


def test_coarse_to_fine_yaw_order_spreads_every_prefix() -> None:
    from cog_ros.core.cog.detection import coarse_to_fine

    assert coarse_to_fine(16)[:4] == [0, 8, 4, 12]
    assert sorted(coarse_to_fine(16)) == list(range(16))
    assert sorted(coarse_to_fine(12)) == list(range(12)) and coarse_to_fine(1) == [0]


def test_time_budget_skips_the_finer_yaws_and_says_which(
    bed_model: CogModel, frames: list[SunRgbdFrame]
) -> None:
    from cog_ros.core.cog.pipeline import detect_rgbd
    from cog_ros.core.cog.scene_features import sunrgbd_rgbd

    inputs = sunrgbd_rgbd(frames[-1])
    yaws = bed_model.hypothesis_params.yaws_rad()
    unlimited: list[float] = []
    full = detect_rgbd(*inputs, [bed_model], params=DetectionParams(time_budget_s=0.0),
                       skipped_yaws=unlimited)  # fmt: skip
    assert unlimited == [] and full
    skipped: list[float] = []
    hurried = detect_rgbd(
        *inputs, [bed_model], params=DetectionParams(time_budget_s=1e-9), skipped_yaws=skipped
    )
    ran = {0, len(yaws) // 2}  # only the first yaw and its opposite, mirrored from it
    assert sorted(skipped) == sorted(float(y) for i, y in enumerate(yaws) if i not in ran)
    assert hurried and {b.yaw_rad for b in hurried} <= {float(yaws[i]) for i in ran}
