"""Small objects in the context cascade (thesis §3.3.2): top-down overlaps, no context for the
large boxes, and the pipeline rescoring the small-object candidates it finds on supports."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from cog_ros.core.cog.calibration import ScoreCalibration
from cog_ros.core.cog.cascade import CascadeModel, cascade_scores
from cog_ros.core.cog.context import ContextFeatureParams, context_feature_dim, context_features
from cog_ros.core.cog.detection import DetectionParams
from cog_ros.core.cog.model_io import load_cog_model
from cog_ros.core.cog.pipeline import detect_rgbd
from cog_ros.core.cog.scene_features import sunrgbd_rgbd
from cog_ros.core.geometry.cuboid_overlap import (
    cuboid_overlap_volume_matrix,
    footprint_areas,
    footprint_overlap_area_matrix,
)
from cog_ros.core.scene3d import Cuboid, RoomLayout
from cog_ros.core.synthetic.indoor.generate import synthesize_indoor_frame

REPO = Path(__file__).resolve().parents[2]
ROOM = RoomLayout(np.array([[-2.0, 0.0], [2.0, 0.0], [2.0, 4.0], [-2.0, 4.0]]), -0.1, 2.5)
TOP_DOWN = ContextFeatureParams(top_down_categories=('lamp',))
CATEGORIES = ['table', 'chair', 'lamp']

TABLE = Cuboid('table', [0.0, 2.0, 0.375], [1.2, 0.8, 0.75], 0.0, 0.4)  # top at 0.75 m
LAMP = Cuboid('lamp', [0.3, 2.1, 1.0], [0.2, 0.2, 0.5], 0.3, -0.2)  # standing on it
CHAIR = Cuboid('chair', [0.0, 1.3, 0.45], [0.5, 0.5, 0.9], 1.5, 0.9)


def _block(psi: np.ndarray, category_index: int) -> np.ndarray:
    start = 3 + 11 * category_index
    return psi[start : start + 11]


def test_footprint_overlaps_ignore_heights() -> None:
    a = Cuboid('a', [0.0, 0.0, 0.5], [2.0, 1.0, 1.0], 0.0)
    above = Cuboid('b', [0.5, 0.0, 3.0], [1.0, 1.0, 0.2], 0.0)  # half over a, 2 m higher
    turned = Cuboid('c', [0.0, 0.0, 0.5], [1.0, 1.0, 1.0], np.pi / 4)  # a diamond
    area = footprint_overlap_area_matrix([a], [above, turned])
    # the diamond reaches 0.707 m across a's 0.5 m half-width: two tips 0.207 m high are cut
    tip = (np.sqrt(0.5) - 0.5) ** 2
    np.testing.assert_allclose(area, [[1.0 * 1.0, 1.0 - 2 * tip]])
    assert cuboid_overlap_volume_matrix([a], [above])[0, 0] == 0.0
    np.testing.assert_allclose(footprint_areas([a, above, turned]), [2.0, 1.0, 1.0])
    far = Cuboid('d', [5.0, 0.0, 0.5], [1.0, 1.0, 1.0], 0.0)
    assert footprint_overlap_area_matrix([a], [far])[0, 0] == 0.0


def test_a_lamp_on_a_table_sees_its_footprint_and_the_table_does_not_see_the_lamp() -> None:
    psi = context_features([TABLE, CHAIR, LAMP], CATEGORIES, ROOM, params=TOP_DOWN)
    # the lamp's box lies above the table's: no 3D overlap, its whole footprint top-down
    assert cuboid_overlap_volume_matrix([LAMP], [TABLE])[0, 0] == 0.0
    s1, s2 = 1.0, 0.04 / 0.96  # over the lamp's 0.04 m², over the table's 0.96 m²
    z_lamp, z_table = -0.2, 0.4
    np.testing.assert_allclose(
        _block(psi[2], 0),
        [
            *(s1, s1 * z_table, s1 * z_lamp),
            *(s2, s2 * z_table, s2 * z_lamp),
            *(s2, s2 * z_table, s2 * z_lamp),  # IoU = 0.04 / (0.04 + 0.96 - 0.04)
            z_lamp - z_table,
            z_lamp - z_table,
        ],
    )
    picked = context_features([TABLE, CHAIR, LAMP], CATEGORIES, ROOM, params=TOP_DOWN, rows=[2, 0])
    np.testing.assert_allclose(picked, psi[[2, 0]])  # the others as context only
    # the large boxes' features are those of a frame without the lamp
    without = context_features([TABLE, CHAIR], CATEGORIES, ROOM, params=TOP_DOWN)
    np.testing.assert_array_equal(psi[:2], without)
    lamp_block = _block(psi[0], 2)
    np.testing.assert_allclose(lamp_block[:10], 0.0)
    assert lamp_block[10] == pytest.approx(z_table - TOP_DOWN.missing_score_ssvm)
    # without top-down categories the lamp is an ordinary box: no overlap with the table
    plain = context_features([TABLE, CHAIR, LAMP], CATEGORIES, ROOM)
    np.testing.assert_allclose(_block(plain[2], 0)[:9], 0.0)


def test_small_box_scores_do_not_change_the_large_ones() -> None:
    dim = context_feature_dim(3, TOP_DOWN)
    rng = np.random.default_rng(4)
    model = CascadeModel(
        tuple(CATEGORIES), rng.normal(size=(3, dim)), np.zeros(dim), np.ones(dim), TOP_DOWN
    )
    lamps = [
        replace(LAMP, score=s, center_m=LAMP.center_m + np.array([0.1 * s, 0, 0]))
        for s in (-1, 0.5)
    ]
    alone = cascade_scores([TABLE, CHAIR], model, ROOM)
    both = cascade_scores([TABLE, CHAIR, *lamps], model, ROOM)
    np.testing.assert_allclose(both[:2], alone)
    assert not np.allclose(both[2:], [b.score for b in lamps])


def test_pipeline_rescores_small_objects_when_its_cascade_knows_them() -> None:
    """With zero weights and identity maps everywhere, a cascade trained for pillows publishes
    exactly what one that lets them pass through publishes; a cascade doubting pillows (and
    keep_first_stage off) removes them and leaves the large boxes as they were."""
    frame = synthesize_indoor_frame(11, 0, room_type='bedroom', image_scale=0.35).frame
    models = []
    for category in ('bed', 'night_stand', 'pillow'):
        packaged = load_cog_model(REPO / 'models' / f'cog_{category}.npz')
        hyp = replace(packaged.hypothesis_params, num_yaws=4)
        models.append(replace(packaged, hypothesis_params=hyp, calibration=ScoreCalibration()))
    large = ('bed', 'night_stand')
    small = ContextFeatureParams(top_down_categories=('pillow',))

    def neutral(categories: tuple[str, ...], params: ContextFeatureParams) -> CascadeModel:
        dim = context_feature_dim(len(categories), params)
        return CascadeModel(categories, np.zeros((len(categories), dim)), np.zeros(dim),
                            np.ones(dim), params)  # fmt: skip

    detection = DetectionParams(max_detections=3, candidates=3, min_confidence=0.3, threads=1)
    inputs = sunrgbd_rgbd(frame)
    passing = detect_rgbd(*inputs, models, params=detection, cascade=neutral(large, small))
    knowing = neutral((*large, 'pillow'), small)
    surfaces: list = []
    rescored = detect_rgbd(*inputs, models, params=detection, cascade=knowing, surfaces=surfaces)
    assert any(b.category == 'pillow' for b in passing) and surfaces
    assert [(b.category, b.score) for b in rescored] == [(b.category, b.score) for b in passing]
    weights = knowing.weights.copy()
    weights[2, 0] = -50.0
    doubt = replace(knowing, weights=weights)
    strict = replace(detection, keep_first_stage=False)
    left = detect_rgbd(*inputs, models, params=strict, cascade=doubt)
    assert [b for b in left if b.category == 'pillow'] == []
    assert [(b.category, b.score) for b in left] == [
        (b.category, b.score) for b in passing if b.category != 'pillow'
    ]


def test_supports_below_the_publishing_threshold_come_from_the_cascade_candidates() -> None:
    frame = synthesize_indoor_frame(11, 0, room_type='bedroom', image_scale=0.35).frame
    models = []
    for category in ('bed', 'night_stand', 'pillow'):
        packaged = load_cog_model(REPO / 'models' / f'cog_{category}.npz')
        hyp = replace(packaged.hypothesis_params, num_yaws=4)
        models.append(replace(packaged, hypothesis_params=hyp))
    dim = context_feature_dim(2, ContextFeatureParams())
    cascade = CascadeModel(('bed', 'night_stand'), np.zeros((2, dim)), np.zeros(dim), np.ones(dim))
    inputs = sunrgbd_rgbd(frame)

    def searched(**change: object) -> tuple[int, list]:
        detection = replace(DetectionParams(max_detections=3, threads=1), **change)
        surfaces: list = []
        boxes = detect_rgbd(*inputs, models, params=detection, cascade=cascade, surfaces=surfaces)
        return len(surfaces), [(b.category, b.score) for b in boxes if b.category != 'pillow']

    published, large = searched(min_confidence=0.5, support_min_confidence=0.5)
    lowered, same_large = searched(min_confidence=0.5, support_min_confidence=0.0)
    assert large and lowered > published > 0 and same_large == large  # the same large boxes
    first = searched(min_confidence=0.5, support_min_confidence=0.5, stage='first')
    # without the cascade only published boxes are supports
    assert (
        first[0] > 0
        and searched(min_confidence=0.5, support_min_confidence=0.0, stage='first') == first
    )
