from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from cog_ros.core.datasets.sunrgbd import read_sunrgbd_frame
from cog_ros.core.errors import InputError, ShapeError
from cog_ros.core.metrics.sunrgbd import (
    SUNRGBD_10_CLASSES,
    SUNRGBD_19_CLASSES,
    average_precision,
    cuboid_iou_3d,
    cuboid_iou_matrix,
    cuboid_overlap_volume,
    cuboid_overlap_volume_matrix,
    greedy_iou_matching,
    mean_average_precision,
    mean_scene_understanding_metrics,
    nms_3d,
    normalize_category,
    scene_understanding_metrics,
    voc_average_precision,
)
from cog_ros.core.scene3d import Cuboid

REPO = Path(__file__).resolve().parents[2]
DATA = REPO.parent / 'shared' / 'data'
FRAME = DATA / 'sunrgbd' / 'SUNRGBD' / 'kv1' / 'b3dodata' / 'img_0063'


def box(category='chair', x=0.0, y=0.0, z=0.0, size=(1.0, 1.0, 1.0), yaw=0.0, score=1.0):
    return Cuboid(category, [x, y, z], size, yaw, score)


def _random_boxes(rng: np.random.Generator, n: int) -> list[Cuboid]:
    return [
        box(
            x=rng.uniform(-1, 1),
            y=rng.uniform(-1, 1),
            z=rng.uniform(-0.5, 0.5),
            size=rng.uniform(0.3, 1.5, 3),
            yaw=rng.uniform(-np.pi, np.pi),
        )
        for _ in range(n)
    ]


# ---- 3D IoU ---------------------------------------------------------------------------------


def test_iou_known_answers():
    unit = box()
    assert cuboid_iou_3d(unit, box()) == pytest.approx(1.0)
    assert cuboid_iou_3d(unit, box(x=3.0)) == 0.0
    assert cuboid_iou_3d(unit, box(x=1.0)) == pytest.approx(0.0, abs=1e-12)  # touching faces
    # Overlap 0.5 m³, union 1.5 m³.
    assert cuboid_iou_3d(unit, box(x=0.5)) == pytest.approx(1 / 3)
    # Square vs the same square turned 45°: a regular octagon of area 1 - 4 corner triangles
    # with legs 1 - sqrt(2)/2, i.e. 2 sqrt(2) - 2; IoU = (2√2 - 2) / (2 - (2√2 - 2)) = 1/√2.
    turned = box(yaw=math.pi / 4)
    assert cuboid_overlap_volume(unit, turned) == pytest.approx(2 * math.sqrt(2) - 2)
    assert cuboid_iou_3d(unit, turned) == pytest.approx(1 / math.sqrt(2))


def test_iou_vertical_overlap_only():
    tall = box(z=1.0, size=(1, 1, 2))  # z in [0, 2]
    assert cuboid_iou_3d(tall, box(z=2.0, size=(1, 1, 2))) == pytest.approx(1 / 3)
    assert cuboid_iou_3d(tall, box(z=3.0, size=(1, 1, 2))) == 0.0  # touching top / bottom
    # Contained: the overlap is the small box, IoU the volume ratio.
    small = box(z=0.5, size=(0.5, 0.5, 1))
    assert cuboid_overlap_volume(tall, small) == pytest.approx(0.25)
    assert cuboid_iou_3d(tall, small) == pytest.approx(0.25 / 2)


def test_iou_invariant_to_heading_convention_and_rigid_motion():
    rng = np.random.default_rng(7)
    for a, b in zip(_random_boxes(rng, 10), _random_boxes(rng, 10)):
        iou = cuboid_iou_3d(a, b)
        sx, sy, sz = b.size_m
        swapped = box(x=b.center_m[0], y=b.center_m[1], z=b.center_m[2], size=(sy, sx, sz),
                      yaw=b.yaw_rad + math.pi / 2)  # fmt: skip
        flipped = Cuboid('chair', b.center_m, b.size_m, b.yaw_rad + math.pi)
        assert cuboid_iou_3d(a, swapped) == pytest.approx(iou, abs=1e-12)
        assert cuboid_iou_3d(a, flipped) == pytest.approx(iou, abs=1e-12)
        angle, shift = rng.uniform(-np.pi, np.pi), rng.uniform(-5, 5, 3)
        c, s = math.cos(angle), math.sin(angle)
        rot = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
        moved = [Cuboid('chair', rot @ q.center_m + shift, q.size_m, q.yaw_rad + angle)
                 for q in (a, b)]  # fmt: skip
        assert cuboid_iou_3d(*moved) == pytest.approx(iou, abs=1e-12)


def test_iou_matches_point_sampling_with_cuboid_contains():
    # Independent oracle: the boxes' own point-membership test, not their corners.
    rng = np.random.default_rng(21)
    for a, b in zip(_random_boxes(rng, 6), _random_boxes(rng, 6)):
        lo = np.minimum(a.corners().min(axis=0), b.corners().min(axis=0))
        hi = np.maximum(a.corners().max(axis=0), b.corners().max(axis=0))
        points = rng.uniform(lo, hi, (40_000, 3))
        in_a, in_b = a.contains(points), b.contains(points)
        estimate = np.count_nonzero(in_a & in_b) / max(np.count_nonzero(in_a | in_b), 1)
        assert cuboid_iou_3d(a, b) == pytest.approx(estimate, abs=0.02)


def test_iou_matrix_is_symmetric_and_equals_pairwise_calls():
    rng = np.random.default_rng(2)
    boxes_a, boxes_b = _random_boxes(rng, 12), _random_boxes(rng, 9)
    matrix = cuboid_iou_matrix(boxes_a, boxes_b)
    assert matrix.shape == (12, 9)
    assert np.count_nonzero(matrix > 0.05) > 10  # the sample overlaps
    pairwise = np.array([[cuboid_iou_3d(a, b) for b in boxes_b] for a in boxes_a])
    np.testing.assert_allclose(matrix, pairwise, atol=1e-14)
    np.testing.assert_allclose(cuboid_iou_matrix(boxes_b, boxes_a), matrix.T, atol=1e-12)
    overlap = cuboid_overlap_volume_matrix(boxes_a, boxes_b)
    vol_a = np.array([np.prod(b.size_m) for b in boxes_a])[:, None]
    vol_b = np.array([np.prod(b.size_m) for b in boxes_b])[None, :]
    np.testing.assert_allclose(matrix, overlap / (vol_a + vol_b - overlap), atol=1e-14)
    assert np.all((matrix >= 0) & (matrix <= 1 + 1e-12))
    assert cuboid_iou_matrix([], boxes_b).shape == (0, 9)


def test_iou_rejects_non_cuboids():
    with pytest.raises(InputError, match='sequence of Cuboid'):
        cuboid_iou_matrix([box()], [(0, 0, 0)])


# ---- NMS ------------------------------------------------------------------------------------


def test_nms_keeps_best_and_lets_suppressed_boxes_not_suppress():
    # a-b and b-d overlap with IoU 1/3, a-d only touch; c is far away.
    a, b, c, d = box(x=0.0), box(x=0.5), box(x=5.0), box(x=1.0)
    boxes = [d, b, c, a]
    scores = np.array([0.6, 0.8, 0.7, 0.9])
    np.testing.assert_array_equal(nms_3d(boxes, scores, iou_threshold=0.25), [3, 2, 0])
    np.testing.assert_array_equal(nms_3d(boxes, scores, iou_threshold=0.5), [3, 1, 2, 0])
    # Strict: IoU exactly at the threshold does not suppress.
    np.testing.assert_array_equal(nms_3d(boxes, scores, iou_threshold=1 / 3), [3, 1, 2, 0])


def test_nms_uses_cuboid_scores_and_handles_edge_cases():
    boxes = [box(x=0.0, score=0.2), box(x=0.1, score=0.9)]
    np.testing.assert_array_equal(nms_3d(boxes, iou_threshold=0.5), [1])
    assert nms_3d([], None, iou_threshold=0.5).shape == (0,)
    with pytest.raises(ShapeError, match=r'expected shape \(2,\)'):
        nms_3d(boxes, np.ones(3), iou_threshold=0.5)
    with pytest.raises(InputError, match=r'expected a value in \[0, 1\]'):
        nms_3d(boxes, iou_threshold=1.5)


# ---- AP -------------------------------------------------------------------------------------


def test_normalize_category_and_class_lists():
    assert normalize_category('Night Stand') == 'night_stand'
    assert normalize_category(' night_stand ') == 'night_stand'
    assert normalize_category('garbage  Bin') == 'garbage_bin'
    assert len(SUNRGBD_10_CLASSES) == 10 and len(SUNRGBD_19_CLASSES) == 19
    assert set(SUNRGBD_10_CLASSES) <= set(SUNRGBD_19_CLASSES)


def test_perfect_detections_give_ap_one():
    gt = [[box('chair'), box('Night Stand', x=3)], [box('chair', y=4), box('bed', x=-3)]]
    det = [[Cuboid(g.category.lower(), g.center_m, g.size_m, g.yaw_rad, 0.5) for g in image]
           for image in gt]  # fmt: skip
    result = average_precision(det, gt, category='chair')
    assert result.ap == pytest.approx(1.0) and result.num_gt == 2
    np.testing.assert_allclose(result.recall, [0.5, 1.0])
    maps = mean_average_precision(det, gt)
    assert maps['night_stand'] == pytest.approx(1.0) and maps['bed'] == pytest.approx(1.0)
    assert np.isnan(maps['sofa'])  # no GT: left out of the mean
    assert maps['mAP'] == pytest.approx(1.0)
    assert set(maps) == {*SUNRGBD_10_CLASSES, 'mAP'}


def test_hand_worked_ap_with_duplicate_and_image_without_gt():
    # 3 GT: g0, g1 in image 0, g2 in image 1; image 2 has none. By score the detections are
    #   0.9 = g0 exactly       TP
    #   0.8 = g0 again         FP (duplicate: g0 already taken)
    #   0.7 = g2 exactly       TP
    #   0.6 in image 2         FP (no GT there)
    #   0.5 g1 shifted 0.5 m   TP (IoU 1/3 >= 0.25)
    # recall    = 1/3, 1/3, 2/3, 2/3, 1;  precision = 1, 1/2, 2/3, 1/2, 3/5
    # envelope at the recall steps 1/3, 2/3, 1: 1, 2/3, 3/5
    # AP = 1/3 * 1 + 1/3 * 2/3 + 1/3 * 3/5 = 34/45
    gt = [[box(x=0), box(x=5)], [box(x=0)], []]
    det = [
        [box(x=5.5, score=0.5), box(x=0, score=0.9), box(x=0, score=0.8)],
        [box(x=0, score=0.7)],
        [box(x=0, score=0.6), box('table', x=0, score=0.95)],
    ]
    result = average_precision(det, gt, category='chair')
    assert result.ap == pytest.approx(34 / 45)
    np.testing.assert_array_equal(result.is_tp, [True, False, True, False, True])
    np.testing.assert_allclose(result.recall, [1 / 3, 1 / 3, 2 / 3, 2 / 3, 1])
    np.testing.assert_allclose(result.precision, [1, 1 / 2, 2 / 3, 1 / 2, 3 / 5])
    np.testing.assert_allclose(result.scores, [0.9, 0.8, 0.7, 0.6, 0.5])
    assert result.image_ids == (0, 0, 1, 2, 0)
    np.testing.assert_array_equal(result.box_indices, [1, 2, 0, 0, 0])
    # The same data keyed by image id; 'extra' exists only in the detections.
    as_maps = average_precision(
        {'a': det[0], 'b': det[1], 'extra': det[2]}, {'a': gt[0], 'b': gt[1]}, category='Chair'
    )
    assert as_maps.ap == pytest.approx(34 / 45)
    assert as_maps.image_ids == ('a', 'a', 'b', 'extra', 'a')


def test_best_match_already_taken_is_a_false_positive():
    # Toolbox rule: a detection goes to its max-IoU GT even if a higher-scored detection took
    # it; it does not fall back to another GT it also overlaps (here IoU 0.43 with g1).
    gt = [[box(x=0.0), box(x=0.6)]]
    det = [[box(x=0.0, score=0.9), box(x=0.2, score=0.8)]]
    assert cuboid_iou_3d(det[0][1], gt[0][1]) > 0.25
    result = average_precision(det, gt, category='chair')
    np.testing.assert_array_equal(result.is_tp, [True, False])
    assert result.ap == pytest.approx(0.5)  # recall 1/2 at precision 1, never more


def test_strict_threshold_excludes_iou_equal_to_threshold():
    gt, det = [[box(x=0.0)]], [[box(x=0.5, score=0.7)]]
    threshold = cuboid_iou_3d(det[0][0], gt[0][0])
    assert threshold == pytest.approx(1 / 3)
    loose = average_precision(det, gt, category='chair', iou_threshold=threshold)
    strict = average_precision(det, gt, category='chair', iou_threshold=threshold, strict=True)
    assert loose.ap == pytest.approx(1.0) and strict.ap == 0.0
    assert average_precision(det, gt, category='chair', iou_threshold=0.5).ap == 0.0


def test_ap_without_detections_or_without_gt():
    none = average_precision([[]], [[box()]], category='chair')
    assert none.ap == 0.0 and none.precision.shape == (0,) and none.num_gt == 1
    no_gt = average_precision([[box(score=0.3)]], [[]], category='chair')
    assert math.isnan(no_gt.ap) and no_gt.num_gt == 0 and not no_gt.is_tp.any()


def test_voc_average_precision_envelope():
    assert voc_average_precision([1.0, 0.5], [0.5, 0.5]) == pytest.approx(0.5)
    # Precision rising later lifts earlier recall steps: envelope 0.75 over [0, 0.75].
    assert voc_average_precision([0.5, 0.5, 0.75], [0.25, 0.5, 0.75]) == pytest.approx(0.5625)
    assert voc_average_precision([], []) == 0.0
    with pytest.raises(InputError, match='equal lengths'):
        voc_average_precision([1.0], [0.5, 1.0])


def test_ap_input_errors():
    with pytest.raises(InputError, match=r'one detection list per GT image \(2\), got 1'):
        average_precision([[]], [[], []], category='chair')
    with pytest.raises(InputError, match='both as sequences or both as mappings'):
        average_precision({'a': []}, [[]], category='chair')
    with pytest.raises(InputError, match=r'expected a value in \[0, 1\]'):
        average_precision([[]], [[]], category='chair', iou_threshold=-0.1)


# ---- total scene understanding ----------------------------------------------------------------


def test_greedy_matching_takes_global_maximum_first():
    # Row order would give (0, 1) and leave row 1 alone; the global max 0.9 goes first.
    pairs, ious = greedy_iou_matching(np.array([[0.6, 0.7], [0.0, 0.9]]))
    np.testing.assert_array_equal(pairs, [[1, 1], [0, 0]])
    np.testing.assert_allclose(ious, [0.9, 0.6])
    # Ties resolve in column-major order, as MATLAB's max over iou(:).
    pairs, _ = greedy_iou_matching(np.array([[0.0, 0.5], [0.5, 0.0]]))
    np.testing.assert_array_equal(pairs, [[1, 0], [0, 1]])
    assert greedy_iou_matching(np.zeros((0, 3)))[0].shape == (0, 2)


def test_scene_understanding_hand_example():
    gt = [box('chair', x=0), box('table', x=10), box('bed', x=20)]
    pred = [
        box('chair', x=0),  # IoU 1 with the chair
        box('sofa', x=10.5),  # IoU 1/3 with the table, wrong class
        box('Bed', x=20.8),  # IoU 0.2/1.8 with the bed
        box('lamp', x=40),  # nothing
        box('chair', x=0.5),  # IoU 1/3 with the chair, which p0 already holds
    ]
    m = scene_understanding_metrics(pred, gt)
    assert m['num_matched'] == 2 and m['num_same_class'] == 1
    assert m['Pg'] == pytest.approx(2 / 5) and m['Rg'] == pytest.approx(2 / 3)
    assert m['Rr'] == pytest.approx(1 / 3) and m['Pr'] == pytest.approx(1 / 5)
    low = scene_understanding_metrics(pred, gt, iou_threshold=0.1)
    assert low['num_matched'] == 3 and low['Rr'] == pytest.approx(2 / 3)
    third = 1 / 3
    assert scene_understanding_metrics(pred, gt, iou_threshold=third)['num_matched'] == 1
    loose = scene_understanding_metrics(pred, gt, iou_threshold=third, strict=False)
    assert loose['num_matched'] == 2
    # GT classes outside the list never count as correctly labelled (toolbox ismember).
    listed = scene_understanding_metrics(pred, gt, iou_threshold=0.1, categories=('bed',))
    assert listed['num_same_class'] == 1


def test_scene_understanding_empty_and_mean_over_images():
    empty = scene_understanding_metrics([], [box()])
    assert empty['Pg'] == 0.0 and empty['Rg'] == 0.0 and empty['num_gt'] == 1
    assert scene_understanding_metrics([box()], [])['Pg'] == 0.0
    mean = mean_scene_understanding_metrics([[box()], [box(x=5)]], [[box()], [box()]])
    assert mean['Rg'] == pytest.approx(0.5) and mean['Pg'] == pytest.approx(0.5)
    assert mean['num_matched'] == 1 and mean['num_gt'] == 2
    assert math.isnan(mean_scene_understanding_metrics([], [])['Rg'])


# ---- a real annotated frame -----------------------------------------------------------------


def test_real_frame_overlaps_match_point_sampling():
    # img_0063: 7 annotated boxes; the projector and one pile of books sit inside a bookshelf.
    boxes = read_sunrgbd_frame(FRAME).objects
    overlap = cuboid_overlap_volume_matrix(boxes, boxes)
    volumes = np.array([np.prod(b.size_m) for b in boxes])
    np.testing.assert_allclose(np.diag(overlap), volumes, rtol=1e-12)
    np.testing.assert_allclose(overlap, overlap.T, atol=1e-15)
    shelf, projector = boxes[1], boxes[3]
    assert (shelf.category, projector.category) == ('bookshelf', 'projector')
    assert overlap[1, 3] / volumes[3] == pytest.approx(1.0)  # O / V(projector)
    rng = np.random.default_rng(4)
    for i, j in zip(*np.nonzero(np.triu(overlap, 1))):
        a, b = boxes[i], boxes[j]
        points = rng.uniform(b.corners().min(axis=0), b.corners().max(axis=0), (40_000, 3))
        in_b = b.contains(points)
        share = np.count_nonzero(in_b & a.contains(points)) / np.count_nonzero(in_b)
        assert overlap[i, j] / volumes[j] == pytest.approx(share, abs=0.02)


def test_real_frame_ground_truth_scores_perfectly_against_itself():
    boxes = read_sunrgbd_frame(FRAME).objects
    maps = mean_average_precision([boxes], [boxes], categories=('bookshelf', 'chair', 'books'))
    assert maps == pytest.approx({'bookshelf': 1.0, 'chair': 1.0, 'books': 1.0, 'mAP': 1.0})
    m = scene_understanding_metrics(boxes, boxes)
    assert (m['Pg'], m['Rg'], m['Rr']) == (1.0, 1.0, 1.0)
