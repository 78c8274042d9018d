"""Small objects on support surfaces (cog_ros.core.cog.support, thesis §3.3.2)."""

from __future__ import annotations

import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from cog_ros.core.cog.cascade_io import load_cascade_model
from cog_ros.core.cog.detection import DetectionParams, detect_models
from cog_ros.core.cog.detector import CogModel
from cog_ros.core.cog.hypotheses import (
    HypothesisParams,
    SizeTemplates,
    inside_footprint,
    window_grid,
    yaw_points,
)
from cog_ros.core.cog.mining import mine_frame
from cog_ros.core.cog.model_io import load_cog_model
from cog_ros.core.cog.params import CogParams
from cog_ros.core.cog.pipeline import detect_sunrgbd_frame
from cog_ros.core.cog.scene_features import SceneFeatures, prepare_sunrgbd_scene
from cog_ros.core.cog.small_objects import detect_on_supports
from cog_ros.core.cog.support import (
    SMALL_OBJECT_CATEGORIES,
    SUPPORT_CATEGORIES,
    room_surfaces,
    small_object_params,
    support_surfaces,
)
from cog_ros.core.cog.training import TrainingFrame, TrainingParams, train_category
from cog_ros.core.errors import InputError
from cog_ros.core.metrics.sunrgbd import cuboid_iou_matrix
from cog_ros.core.scene3d import Cuboid
from cog_ros.core.synthetic.indoor.generate import (
    synthesize_indoor_frame,
    write_synthetic_indoor_frame,
)
from cog_ros.tools.calibrate_cog import calibrate_cog_command
from cog_ros.tools.eval_detection import (
    eval_cog_command,
    node_detection_params,
    packaged_model_dir,
)
from cog_ros.tools.train_cog import train_cog_command

SEED = 11
PILLOW_FRAMES = (0, 1, 3, 4, 5, 8, 9, 10)  # bedrooms of seed 11 with pillows on the bed
PARAMS, HYP = small_object_params(CogParams(), HypothesisParams(num_yaws=8))


def _box(doc: dict) -> Cuboid:
    return Cuboid(doc['category'], np.array(doc['center_m']), np.array(doc['size_m']),
                  doc['yaw_rad'])  # fmt: skip


@pytest.fixture(scope='module')
def bedrooms() -> list[tuple[SceneFeatures, list[Cuboid], list[dict]]]:
    """(scene, annotated boxes, generator objects) of the pillow bedrooms."""
    out = []
    for index in PILLOW_FRAMES:
        result = synthesize_indoor_frame(SEED, index, room_type='bedroom', image_scale=0.35)
        scene = prepare_sunrgbd_scene(result.frame, params=PARAMS)
        out.append((scene, list(result.frame.objects), result.support['objects']))
    return out


def test_support_surfaces_find_the_generators_heights(bedrooms) -> None:
    """The surface found in each pillow's supporting box lies at the height the generator put
    the pillow on (mattress or duvet), within a few centimetres."""
    errors = []
    for scene, _, objects in bedrooms:
        for obj in objects:
            if obj['category'] != 'pillow' or not obj.get('supporter_box'):
                continue
            surfaces = support_surfaces(scene, [_box(obj['supporter_box'])], hypothesis_params=HYP)
            assert 1 <= len(surfaces) <= HYP.max_supports_per_box
            errors.append(min(abs(s.z_m - obj['rests_on_z_m']) for s in surfaces))
    assert len(errors) >= 8
    assert np.median(errors) < 0.04 and max(errors) < 0.08
    # No up-facing point in a box floating above the room: no surface.
    far = Cuboid('table', np.array([0.0, 0.0, 40.0]), np.array([1.0, 1.0, 0.7]), 0.0)
    assert support_surfaces(bedrooms[0][0], [far], hypothesis_params=HYP) == []


def test_footprint_windows_are_the_unrestricted_windows_over_the_box(bedrooms) -> None:
    scene, boxes, _ = bedrooms[1]
    bed = next(b for b in boxes if b.category == 'bed')
    (surface, *_) = support_surfaces(scene, [bed], hypothesis_params=HYP)
    size, w = (
        np.array([0.4, 0.6, 0.2]),
        np.random.default_rng(0).normal(size=PARAMS.descriptor_dim),
    )
    for yaw in (0.0, 0.7):
        points = yaw_points(scene, yaw)
        common = dict(params=PARAMS, hypothesis_params=HYP, points=points)
        whole = window_grid(scene, yaw, size, surface.z_m, **common)
        over = window_grid(scene, yaw, size, surface.z_m, footprint=bed, **common)
        assert 0 < len(over) < len(whole)
        assert np.all(inside_footprint(bed, over.centers_m[:, :2]))
        np.testing.assert_allclose(over.centers_m[:, 2], surface.z_m + size[2] / 2)
        # The same lattice: every footprint window is one of the unrestricted ones, same score.
        key = {
            tuple(np.round(c, 6)): s
            for c, s in zip(whole.centers_m, whole.scores(w, params=PARAMS))
        }
        scores = over.scores(w, params=PARAMS)
        inside = inside_footprint(bed, whole.centers_m[:, :2])
        assert len(over) == int(inside.sum())
        for c, s in zip(over.centers_m, scores):
            assert key[tuple(np.round(c, 6))] == pytest.approx(s, rel=1e-5, abs=1e-4)


def test_a_pillow_model_learns_to_find_pillows_on_beds(bedrooms, tmp_path: Path) -> None:
    """Trained on the GT supports of five bedrooms, it finds their pillows on the surfaces of
    the same beds (a fit, not a generalisation claim), and searches nothing without a
    support."""
    frames = []
    for k, (scene, boxes, _) in enumerate(bedrooms[:5]):
        truths = tuple(b for b in boxes if b.category == 'pillow')
        supports = tuple(b for b in boxes if b.category in SUPPORT_CATEGORIES)
        frames.append(TrainingFrame(f'f{k}', truths, lambda s=scene: (s, 0.0), supports))
    pillows = [b for f in frames for b in f.truths]
    templates = SizeTemplates.clustered('pillow', pillows, count=2)
    outcome = train_category(
        frames, 'pillow', templates, tmp_path, params=PARAMS, hypothesis_params=HYP,
        training=TrainingParams(rounds=3, epochs_per_round=6),
    )  # fmt: skip
    model = CogModel('pillow', outcome.w, templates, PARAMS, HYP)
    found = 0
    for frame, (scene, _, _) in zip(frames, bedrooms):
        boxes = detect_on_supports(scene, [model], frame.supports, max_detections=3)
        assert all(b.category == 'pillow' for b in boxes)
        threaded = detect_on_supports(scene, [model], frame.supports, max_detections=3, threads=2)
        assert [(b.score, *b.center_m) for b in threaded] == [
            (b.score, *b.center_m) for b in boxes
        ]
        if boxes:
            found += int(np.any(cuboid_iou_matrix(list(frame.truths), boxes) >= 0.25))
    assert found >= 4
    assert detect_on_supports(bedrooms[0][0], [model], [], max_detections=3) == []
    with pytest.raises(InputError, match='support surfaces'):
        detect_models(bedrooms[0][0], [model])
    with pytest.raises(InputError, match='not a support-placed model'):
        floor_model = replace(model, hypothesis_params=HypothesisParams(num_yaws=8))
        detect_on_supports(bedrooms[0][0], [floor_model], frames[0].supports)


def test_mining_on_supports_covers_only_windows_over_the_supports(bedrooms) -> None:
    scene, boxes, _ = bedrooms[0]
    truths = [b for b in boxes if b.category == 'pillow']
    supports = [b for b in boxes if b.category in SUPPORT_CATEGORIES]
    templates = SizeTemplates.clustered('pillow', truths, count=1)
    w = np.zeros(PARAMS.descriptor_dim)
    (example,) = mine_frame(
        scene, 0.0, truths, templates, w, params=PARAMS, hypothesis_params=HYP,
        supports=supports,
    )  # fmt: skip
    assert example.positive and len(example.psi) > 0
    # With w = 0 the most violating window is the one that overlaps the pillow least: loss 1.
    assert example.hinge == pytest.approx(1.0)
    (nothing,) = mine_frame(
        scene, 0.0, truths, templates, w, params=PARAMS, hypothesis_params=HYP, supports=()
    )
    assert len(nothing.psi) == 0 and nothing.hinge == pytest.approx(1.0)  # only the empty output


def test_pipeline_searches_supports_of_published_boxes_only() -> None:
    """Small-object boxes come after the large ones and only on boxes confident enough."""
    frame = synthesize_indoor_frame(SEED, 1, room_type='bedroom', image_scale=0.35).frame
    bed = next(b for b in frame.objects if b.category == 'bed')
    templates = SizeTemplates('bed', np.array([bed.size_m]))
    floor_params = CogParams(cells_per_axis=3)
    # A "bed detector" that scores every window by its point density only.
    w_bed = np.zeros(floor_params.descriptor_dim)
    w_bed[::35][:27] = 1.0
    bed_model = CogModel('bed', w_bed, templates, floor_params, HypothesisParams(num_yaws=8))
    w_small = np.zeros(PARAMS.descriptor_dim)
    w_small[-1] = 1.0  # every window on a support scores 1
    pillow = CogModel('pillow', w_small, SizeTemplates('pillow', np.array([[0.4, 0.6, 0.2]])),
                      PARAMS, HYP)  # fmt: skip
    first = DetectionParams(stage='first', min_confidence=0.0, max_detections=1)
    boxes = detect_sunrgbd_frame(frame, [pillow, bed_model], params=first)
    categories = [b.category for b in boxes]
    assert categories[0] == 'bed' and 'pillow' in categories
    strict = replace(first, support_min_confidence=1.0)  # no bed is that confident
    assert [
        b.category for b in detect_sunrgbd_frame(frame, [pillow, bed_model], params=strict)
    ] == ['bed']


def test_room_surfaces_include_the_supports_heights_without_knowing_the_boxes(bedrooms) -> None:
    """The room-wide search (no support reasoning) finds, among its surfaces, the height most
    pillows rest on (not those of frames whose floor is out of view: the floor estimate is then
    the bed), and nothing below its minimum height or above the points."""
    hits, total = 0, 0
    for scene, _, objects in bedrooms:
        floor = float(np.quantile(scene.points_m[:, 2], HYP.floor_quantile))
        surfaces = room_surfaces(scene, floor, hypothesis_params=HYP)
        assert len(surfaces) <= 8
        assert all(s.z_m >= floor + 0.1 and s.box.category == 'room' for s in surfaces)
        assert all(np.all(inside_footprint(s.box, scene.points_m[:, :2])) for s in surfaces)
        for obj in objects:
            if obj['category'] == 'pillow' and obj.get('supporter_box'):
                total += 1
                gaps = np.abs(np.subtract([s.z_m for s in surfaces], obj['rests_on_z_m']))
                hits += bool(len(gaps)) and float(gaps.min()) < 0.06
    assert total >= 8 and hits >= 0.6 * total
    scene = bedrooms[0][0]
    floor = float(np.quantile(scene.points_m[:, 2], HYP.floor_quantile))
    assert room_surfaces(scene, floor + 40.0, hypothesis_params=HYP) == []
    assert len(room_surfaces(scene, floor, hypothesis_params=HYP, max_surfaces=2)) <= 2


def test_room_search_finds_small_objects_without_any_large_box() -> None:
    """``small_object_search`` 'room': the small-object model searches the frame's surfaces
    even when no large box is published; 'supports' then searches nothing; per category, each
    model searches where its category is sent."""
    frame = synthesize_indoor_frame(SEED, 1, room_type='bedroom', image_scale=0.35).frame
    w_small = np.zeros(PARAMS.descriptor_dim)
    w_small[-1] = 1.0
    pillow = CogModel('pillow', w_small, SizeTemplates('pillow', np.array([[0.4, 0.6, 0.2]])),
                      PARAMS, HYP)  # fmt: skip
    supports = DetectionParams(stage='first', min_confidence=0.0, max_detections=3)
    assert detect_sunrgbd_frame(frame, [pillow], params=supports) == []
    room = replace(supports, small_object_search='room')
    boxes = detect_sunrgbd_frame(frame, [pillow], params=room)
    assert 1 <= len(boxes) <= 3 and {b.category for b in boxes} == {'pillow'}
    lamp = replace(pillow, category='lamp')
    per_category = replace(supports, small_object_search='lamp:supports, pillow:room')
    found = detect_sunrgbd_frame(frame, [pillow, lamp], params=per_category)
    assert [(b.category, *b.center_m, b.score) for b in found] == [
        (b.category, *b.center_m, b.score) for b in boxes
    ]
    assert per_category.search_of('lamp') == 'supports' == per_category.search_of('tv')
    both = detect_sunrgbd_frame(frame, [pillow, lamp], params=room)
    assert {b.category for b in both} == {'pillow', 'lamp'}
    for bad in ('floor', 'lamp:floor', 'lamp', 'lamp:room,lamp:supports', ':room'):
        with pytest.raises(InputError, match='small_object_search'):
            DetectionParams(small_object_search=bad)


def test_small_object_params_and_categories() -> None:
    params, hyp = small_object_params(CogParams(), HypothesisParams())
    assert params.cell_shape == (3, 3, 3) and hyp.placement == 'support'
    thin, _ = small_object_params(CogParams(), HypothesisParams(), heading_cells=1)
    assert thin.cell_shape == (1, 3, 3) and thin.descriptor_dim == 9 * 35 + 12  # the thesis' 3x1x3
    assert set(SMALL_OBJECT_CATEGORIES) == {'pillow', 'lamp', 'monitor', 'tv'}
    assert not set(SMALL_OBJECT_CATEGORIES) & set(SUPPORT_CATEGORIES)
    with pytest.raises(InputError, match='placement'):
        HypothesisParams(placement='wall')


def test_train_and_eval_commands_with_a_small_object_model(tmp_path: Path) -> None:
    """`train cog` of a small-object category trains on the annotated large boxes' surfaces;
    `eval detection` runs it on the surfaces of the packaged bed model's boxes."""
    data = tmp_path / 'data'
    for index in PILLOW_FRAMES[:4]:
        result = synthesize_indoor_frame(SEED, index, room_type='bedroom', image_scale=0.35)
        write_synthetic_indoor_frame(data, result)
    models = tmp_path / 'models'
    params, hyp = small_object_params(CogParams(), HypothesisParams(num_yaws=4))
    logs = train_cog_command(
        data, ['pillow'], models, work=tmp_path / 'work', workers=1, progress=False,
        params=params, hypothesis_params=hyp, training=TrainingParams(rounds=2),
    )  # fmt: skip
    assert logs['pillow']['frames'] and (models / 'cog_pillow.npz').exists()
    pillow = load_cog_model(models / 'cog_pillow.npz')
    assert pillow.on_supports and pillow.params.cells_per_axis == 3
    for suffix in ('npz', 'json'):
        shutil.copy(packaged_model_dir() / f'cog_bed.{suffix}', models)
    first = replace(node_detection_params(), stage='first', min_confidence=0.0)
    report = eval_cog_command(data, models, detection=first)
    assert set(report['AP']) == {'bed', 'pillow'} and report['categories']['pillow']['num_gt'] >= 4
    assert report['mAP10'] == report['AP']['bed'] and report['mAP_small'] == report['AP']['pillow']
    assert report['categories']['pillow']['detections'] > 0
    # Calibrated with the packaged cascade (stage full), which rescores pillows too: the maps
    # of both go into it, the models keep theirs.
    shutil.copy(packaged_model_dir() / 'cog_context.npz', models)
    shutil.copy(packaged_model_dir() / 'cog_context.json', models)
    fits = calibrate_cog_command(data, models, stage='full')
    assert set(fits) == {'bed', 'pillow'}
    cascade = load_cascade_model(models / 'cog_context.npz')
    for category in ('bed', 'pillow'):
        assert cascade.calibration_of(category).slope == pytest.approx(fits[category]['slope'])
    assert load_cog_model(models / 'cog_pillow.npz').calibration == pillow.calibration
