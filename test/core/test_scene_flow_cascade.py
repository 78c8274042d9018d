"""The scene-flow cascade's first stages: ego-motion, rigid flow, motion segmentation, fusion.

Synthetic ground truth (an exact rigid motion, procedural road-like scenes with moving boxes),
invariants (a static camera gives zero flow), and the real KITTI dev frames, where the cascade
must beat its own initializer on every scene-flow metric.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from cog_ros.core.camera import StereoCamera
from cog_ros.core.config import from_flat, to_flat
from cog_ros.core.errors import InputError
from cog_ros.core.metrics.kitti import (
    SceneFlowEstimate,
    SceneFlowGroundTruth,
    evaluate_scene_flow,
)
from cog_ros.core.scene_flow.cascade import SceneFlowParams, estimate_scene_flow, method_stages
from cog_ros.core.scene_flow.ego_motion import EgoMotion, estimate_ego_motion, rigid_flow
from cog_ros.core.scene_flow.fusion import FusionParams, forward_backward_error, moving_mask
from cog_ros.core.synthetic.stereo_scenes import StereoSceneParams, render_stereo_scene
from cog_ros.tools.evaluate import in_process_frames, node_algorithm_params

DATA = Path(__file__).resolve().parents[3] / 'shared' / 'data'
STEREO = StereoCamera.from_focal_baseline(720.0, 0.54, 310.0, 95.0, 620, 190)
# The procedural frames are a tenth of KITTI's area; the packaged pixel thresholds are sized for
# KITTI: a small search range, a smaller motion residual, opening and minimum object.
SMALL = from_flat(
    SceneFlowParams,
    {
        **to_flat(SceneFlowParams()),
        'stereo.num_disparities_px': 64,
        'fusion.moving_residual_px': 2.0,
        'fusion.moving_open_px': 5,
        'objects.min_object_px': 400,
    },
)


def _road_disparity(rng: np.random.Generator) -> np.ndarray:
    """A ground plane below the horizon and fronto-parallel walls above it, plus noise-free
    gaps (NaN) like stereo holes."""
    h, w = STEREO.left.height_px, STEREO.left.width_px
    rows = np.arange(h, dtype=np.float64)[:, None]
    ground = np.maximum(rows - STEREO.left.cy, 0.0) * 0.54 / 1.65  # camera 1.65 m up
    walls = np.repeat(rng.uniform(4.0, 40.0, size=(1, w // 62 + 1)), 62, axis=1)[:, :w]
    disparity = np.where(ground > 4.0, ground, walls).astype(np.float32)
    disparity[rng.random((h, w)) < 0.1] = np.nan
    return disparity


def _motion(yaw_deg: float, t: tuple[float, float, float]) -> EgoMotion:
    return EgoMotion(
        r=Rotation.from_euler('y', yaw_deg, degrees=True).as_matrix(),
        t=np.array(t),
        inliers=0,
        matches=0,
    )


def test_ego_motion_recovers_a_known_camera_motion_despite_moving_pixels() -> None:
    rng = np.random.default_rng(4)
    disparity = _road_disparity(rng)
    truth = _motion(1.5, (0.05, -0.01, -0.9))
    flow = rigid_flow(disparity, STEREO, truth).flow.copy()
    movers = np.zeros(disparity.shape, dtype=bool)
    movers[60:140, 100:260] = True  # a 'car' with its own motion: 30 % of the matches
    flow[movers] += np.array([12.0, -3.0], dtype=np.float32)
    found = estimate_ego_motion(disparity, flow, STEREO, rng=np.random.default_rng(0))
    assert found is not None and 0.5 < found.inlier_fraction < 0.95
    angle = Rotation.from_matrix(found.r @ truth.r.T).magnitude()
    assert np.degrees(angle) < 0.05
    np.testing.assert_allclose(found.t, truth.t, atol=0.01)
    again = estimate_ego_motion(disparity, flow, STEREO, rng=np.random.default_rng(0))
    np.testing.assert_array_equal(found.t, again.t)  # seeded: the same frames, the same fit


def test_too_few_points_give_no_ego_motion() -> None:
    disparity = np.full((STEREO.left.height_px, STEREO.left.width_px), np.nan, np.float32)
    disparity[:5, :5] = 10.0
    flow = np.zeros((*disparity.shape, 2), np.float32)
    assert estimate_ego_motion(disparity, flow, STEREO, rng=np.random.default_rng(0)) is None


def test_a_static_camera_gives_zero_rigid_flow_and_the_same_disparity() -> None:
    disparity = _road_disparity(np.random.default_rng(1))
    rigid = rigid_flow(disparity, STEREO, _motion(0.0, (0.0, 0.0, 0.0)))
    valid = np.isfinite(disparity)
    np.testing.assert_allclose(rigid.flow[valid], 0.0, atol=1e-4)
    np.testing.assert_allclose(rigid.disparity_1_ref[valid], disparity[valid], rtol=1e-5)
    assert np.isnan(rigid.flow[~valid]).all() and np.isnan(rigid.disparity_1_ref[~valid]).all()


def test_driving_forward_makes_the_road_flow_down_and_disparities_grow() -> None:
    disparity = _road_disparity(np.random.default_rng(2))
    rigid = rigid_flow(disparity, STEREO, _motion(0.0, (0.0, 0.0, -1.0)))  # points 1 m closer
    ground = np.isfinite(disparity[150:, :])
    assert (rigid.flow[150:, :, 1][ground] > 0).all()
    assert (rigid.disparity_1_ref[150:, :][ground] > disparity[150:, :][ground]).all()


def test_moving_mask_keeps_trusted_flow_that_the_ego_motion_does_not_explain() -> None:
    h, w = 60, 80
    rigid = np.zeros((h, w, 2), np.float32)
    flow = rigid.copy()
    flow[10:30, 10:40] = (6.0, 0.0)  # an object
    flow[50, 70] = (9.0, 0.0)  # a one-pixel speck
    fb_error = np.zeros((h, w), np.float32)
    fb_error[10:30, 30:40] = 5.0  # part of the object is occluded in frame 2: not trusted
    mask = moving_mask(flow, rigid, fb_error, FusionParams())
    assert mask[10:30, 10:30].all()
    assert not mask[10:30, 30:40].any() and not mask[50, 70]
    assert mask.sum() == 20 * 20


def test_forward_backward_error_is_zero_for_consistent_flow() -> None:
    forward = np.full((20, 30, 2), (2.0, 1.0), np.float32)
    backward = -forward
    error = forward_backward_error(forward, backward)
    assert np.nanmax(error) < 1e-5 and np.isnan(error[:, -2:]).all()  # leaves the image


def test_static_stereo_pair_gives_zero_flow_everywhere() -> None:
    scene = render_stereo_scene(StereoSceneParams(), rng=np.random.default_rng(5))
    result = estimate_scene_flow(
        scene.left_0, scene.right_0, scene.left_0, scene.right_0, scene.stereo,
        params=SMALL, rng=np.random.default_rng(0),
    )  # fmt: skip
    assert result.ego_motion is not None
    np.testing.assert_allclose(result.ego_motion.t, 0.0, atol=1e-3)
    assert not result.moving.any()
    assert np.nanmax(np.abs(result.flow)) < 1e-3
    valid = np.isfinite(result.disparity_0)
    np.testing.assert_allclose(
        result.disparity_1_ref[valid], result.disparity_0[valid], rtol=1e-4, atol=1e-4
    )


def _evaluate(method: str, scenes, iterations: int = SMALL.iterations) -> dict[str, float]:
    rows = []
    params = replace(SMALL, method=method, iterations=iterations)
    for index, scene in enumerate(scenes):
        result = estimate_scene_flow(
            scene.left_0, scene.right_0, scene.left_1, scene.right_1, scene.stereo,
            params=params, rng=np.random.default_rng(index),
        )  # fmt: skip
        estimate = SceneFlowEstimate(result.disparity_0, result.disparity_1_ref, result.flow)
        rows.append((str(index), SceneFlowGroundTruth(**scene.ground_truth), estimate))
    return evaluate_scene_flow(rows).mean


def test_each_method_reports_its_stages_and_the_last_is_the_result() -> None:
    scene = render_stereo_scene(StereoSceneParams(), rng=np.random.default_rng(7))
    pairs = (scene.left_0, scene.right_0, scene.left_1, scene.right_1, scene.stereo)
    results = {
        method: estimate_scene_flow(
            *pairs, params=replace(SMALL, method=method), rng=np.random.default_rng(0)
        )
        for method in ('baseline', 'ego_motion', 'cascade')
    }
    for method, result in results.items():
        assert tuple(s.name for s in result.stages) == method_stages(method, SMALL.iterations)
        last = result.stages[-1]
        assert last.flow is result.flow and last.disparity_1_ref is result.disparity_1_ref
        assert all(s.seconds > 0 for s in result.stages)
    cascade, baseline = results['cascade'], results['baseline']
    first, ego = cascade.stages[0], cascade.stages[1]
    np.testing.assert_array_equal(first.flow, baseline.flow)  # same initializer
    np.testing.assert_array_equal(ego.flow, results['ego_motion'].flow)
    # Outside the objects (whose disparities their own stereo re-estimates) measured
    # disparities are never lowered: the ground floor only raises what lies below the road, the
    # holes are filled (from the second pair through the first pass, then above the ground).
    # Without the ground and the per-segment stereo the measurements are kept as they are.
    measured = np.isfinite(first.disparity_0)
    second = cascade.stages[-1].disparity_0
    in_objects = np.zeros(measured.shape, bool)
    for obj in cascade.objects:
        in_objects |= obj.mask
    kept = measured & ~in_objects
    assert (second[kept] >= first.disparity_0[kept]).all()
    assert np.isfinite(second).all()
    assert not np.array_equal(second[in_objects], first.disparity_0[in_objects])
    flat = replace(
        SMALL,
        ground=replace(SMALL.ground, enabled=False),
        segment_stereo=replace(SMALL.segment_stereo, enabled=False),
    )
    plain = estimate_scene_flow(*pairs, params=flat, rng=np.random.default_rng(0))
    np.testing.assert_array_equal(plain.disparity_0[measured], first.disparity_0[measured])
    moved = cascade.objects[0].mask
    assert not np.allclose(ego.flow[moved], cascade.flow[moved])  # objects changed their flow
    with pytest.raises(InputError, match='method must be one of'):
        method_stages('fancy')


def test_cascade_beats_the_initializer_on_procedural_road_scenes() -> None:
    scenes = [
        render_stereo_scene(StereoSceneParams(), rng=np.random.default_rng(s)) for s in (7, 8)
    ]
    baseline, cascade = _evaluate('baseline', scenes), _evaluate('cascade', scenes)
    single = _evaluate('cascade', scenes, iterations=1)
    # One pass: the same stereo, with the ground floor under it (no second-pair filling yet).
    assert single['D1-all'] < baseline['D1-all']
    for key in ('D2-bg', 'Fl-bg', 'SF-bg', 'SF-all'):
        assert cascade[key] < 0.5 * baseline[key], (key, baseline[key], cascade[key])


@pytest.mark.skipif(not (DATA / 'kitti_scene_flow_2015').is_dir(), reason='no KITTI samples')
def test_cascade_beats_the_initializer_on_real_kitti_frames() -> None:
    root = DATA / 'kitti_scene_flow_2015'
    frames = {}
    for method in ('baseline', 'cascade'):
        run = in_process_frames(root, None, params=node_algorithm_params(method))
        frames[method] = [f for f, _ in run]
    scores = {
        method: evaluate_scene_flow([(f.name, f.ground_truth, f.estimate) for f in found])
        for method, found in frames.items()
    }
    for base_row, row in zip(scores['baseline'].frames, scores['cascade'].frames, strict=True):
        # The same stereo, raised to the ground and its holes filled in pass 2.
        for key in ('D1-all', 'D2-all', 'Fl-all', 'SF-all'):
            assert row[key] < base_row[key], (row['frame'], key, base_row[key], row[key])
    assert scores['cascade'].mean['SF-all'] < 0.8 * scores['baseline'].mean['SF-all']
    assert scores['cascade'].mean['D1-all'] < scores['baseline'].mean['D1-all']


def test_object_motion_recovers_a_moving_block_and_its_second_frame_disparity() -> None:
    from cog_ros.core.scene_flow.object_motion import (
        ObjectMotionParams,
        apply_object_motions,
        estimate_object_motions,
    )

    disparity = _road_disparity(np.random.default_rng(6))
    disparity[np.isnan(disparity)] = 20.0
    block = np.zeros(disparity.shape, dtype=bool)
    block[40:120, 200:330] = True
    disparity[block] = 30.0  # a car 13 m ahead
    ego, car = _motion(0.5, (0.0, 0.0, -1.0)), _motion(-3.0, (0.4, 0.0, 1.2))
    truth_flow = rigid_flow(disparity, STEREO, ego).flow.copy()
    car_rigid = rigid_flow(disparity, STEREO, car)
    truth_flow[block] = car_rigid.flow[block]
    trusted = np.ones(disparity.shape, dtype=bool)
    trusted[40:120, 324:330] = False  # the car's leading edge: optical flow failed there
    moving = block & trusted
    objects = estimate_object_motions(
        moving, ~block, disparity, disparity, truth_flow, trusted, STEREO,
        params=ObjectMotionParams(grow_px=8), rng=np.random.default_rng(0),
    )  # fmt: skip
    assert len(objects) == 1
    (found,) = objects
    np.testing.assert_allclose(found.t, car.t, atol=0.02)
    assert np.degrees(Rotation.from_matrix(found.r @ car.r.T).magnitude()) < 0.1
    assert found.mask[40:120, 324:330].all() and not found.mask[~block].any()  # grown to the edge
    broken = truth_flow.copy()
    broken[~trusted] = 0.0
    flow, d1 = apply_object_motions(objects, disparity, STEREO, broken, np.zeros_like(disparity))
    np.testing.assert_allclose(flow[block], truth_flow[block], atol=0.05)
    np.testing.assert_allclose(d1[block], car_rigid.disparity_1_ref[block], rtol=1e-3)


def test_instance_map_gives_one_motion_per_moving_instance_and_leaves_parked_ones() -> None:
    from cog_ros.core.scene_flow.object_motion import (
        ObjectMotionParams,
        estimate_instance_motions,
        object_arrows_px,
        object_travel,
        segmentation_image,
    )

    disparity = _road_disparity(np.random.default_rng(6))
    disparity[np.isnan(disparity)] = 20.0
    car, parked = np.zeros(disparity.shape, dtype=bool), np.zeros(disparity.shape, dtype=bool)
    car[40:120, 200:330] = True
    parked[60:110, 20:120] = True
    disparity[car], disparity[parked] = 30.0, 25.0
    ego, car_motion = _motion(0.5, (0.0, 0.0, -1.0)), _motion(-3.0, (0.4, 0.0, 1.2))
    flow = rigid_flow(disparity, STEREO, ego).flow.copy()  # the parked car moves like the road
    flow[car] = rigid_flow(disparity, STEREO, car_motion).flow[car]
    instances = np.zeros(disparity.shape, dtype=np.int32)
    instances[car], instances[parked] = 7, 3
    trusted = np.ones(disparity.shape, dtype=bool)
    moving = car.copy()  # what the motion test finds
    objects = estimate_instance_motions(
        instances, moving, disparity, flow, trusted, STEREO,
        params=ObjectMotionParams(), rng=np.random.default_rng(0),
    )  # fmt: skip
    assert [o.instance_id for o in objects] == [7]
    np.testing.assert_allclose(objects[0].t, car_motion.t, atol=0.02)
    np.testing.assert_array_equal(objects[0].mask, car)  # the segmenter's mask, not grown
    ids = segmentation_image(objects, disparity.shape)
    assert (ids[car] == 7).all() and not ids[~car].any()
    everything = estimate_instance_motions(
        instances, moving, disparity, flow, trusted, STEREO,
        params=ObjectMotionParams(instance_moving_fraction=0.0), rng=np.random.default_rng(0),
    )  # fmt: skip
    assert [o.instance_id for o in everything] == [3, 7]
    np.testing.assert_allclose(everything[0].t, ego.t, atol=0.02)  # parked: the ego-motion
    # Pictures: the parked car's own motion is nil; the moving car's arrow starts at its centre.
    (parked_arrow, car_arrow) = object_arrows_px(everything, ego, STEREO)
    assert parked_arrow[2].startswith('3: 0.0') and car_arrow[2].startswith('7: ')
    travelled = float(np.linalg.norm(object_travel(everything[1], ego) - everything[1].centre_m))
    assert car_arrow[2] == f'7: {travelled:.2f} m' and travelled > 0.5
    ys, xs = np.nonzero(car)
    assert abs(car_arrow[0][0] - xs.mean()) < 10 and abs(car_arrow[0][1] - ys.mean()) < 10


def test_a_wrong_instance_map_is_refused() -> None:
    scene = render_stereo_scene(StereoSceneParams(), rng=np.random.default_rng(5))
    pairs = (scene.left_0, scene.right_0, scene.left_1, scene.right_1, scene.stereo)
    h, w = scene.left_0.shape[:2]
    for bad, why in (
        (np.zeros((h, w - 1), np.int32), 'expected shape'),
        (np.zeros((h, w), np.float32), 'integer id map'),
    ):
        with pytest.raises(InputError, match=why):
            estimate_scene_flow(*pairs, params=SMALL, rng=np.random.default_rng(0), instances=bad)


def test_refining_a_segmenters_instances_recovers_their_true_extent() -> None:
    """A segmenter whose masks stop 3 px short of every object border: with
    ``refine.instances`` the objects' masks come back close to the true instances."""
    scene = render_stereo_scene(StereoSceneParams(), rng=np.random.default_rng(7))
    truth = scene.ground_truth['obj_map'].astype(np.int32)
    eroded = np.zeros_like(truth)
    for i in np.unique(truth[truth > 0]):
        inner = cv2.erode((truth == i).astype(np.uint8), np.ones((7, 7), np.uint8))
        eroded[inner.astype(bool)] = i
    pairs = (scene.left_0, scene.right_0, scene.left_1, scene.right_1, scene.stereo)

    def ious(refine: bool) -> list[float]:
        objects = replace(SMALL.objects, refine=replace(SMALL.objects.refine, instances=refine))
        result = estimate_scene_flow(
            *pairs, params=replace(SMALL, objects=objects), rng=np.random.default_rng(0),
            instances=eroded,
        )  # fmt: skip
        return [
            ((o.mask & (truth == o.instance_id)).sum() / (o.mask | (truth == o.instance_id)).sum())
            for o in result.objects
        ]

    given, refined = ious(False), ious(True)
    assert len(given) == len(refined) == 2
    assert all(r > g + 0.05 for r, g in zip(refined, given, strict=True)) and min(refined) > 0.8
