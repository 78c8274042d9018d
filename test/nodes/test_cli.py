"""The cog-ros command line end to end: convert -> replay -> eval/render, eval detection, and
the demo bag."""

from __future__ import annotations

import json
import math
from pathlib import Path

import cv2
import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore

from cog_ros.core.datasets.kitti import read_kitti_frame
from cog_ros.core.synthetic.indoor.generate import (
    synthesize_indoor_frame,
    write_synthetic_indoor_frame,
)
from cog_ros.core.synthetic.stereo_scenes import StereoSceneParams
from cog_ros.nodes.bagio import read_raw_messages
from cog_ros.tools.cli import main
from cog_ros.tools.convert import SEGMENTATION_TOPIC
from cog_ros.tools.synth import write_indoor_demo_bag, write_stereo_demo_bag
from cog_ros.tools.synth_road import write_road_dataset
from msg_adapters.image import image_to_array
from msg_adapters.imu import imu_to_r_world_camera
from msg_adapters.markers import marker_array_to_cuboids, marker_array_to_room

pytestmark = pytest.mark.ros
REPO = Path(__file__).resolve().parents[2]
KITTI = REPO.parent / 'shared' / 'data' / 'kitti_scene_flow_2015'
TYPESTORE = get_typestore(Stores.ROS2_JAZZY)


pytestmark = pytest.mark.usefixtures('restore_environment')


def test_eval_of_replayed_results_equals_in_process_cascade(tmp_path: Path) -> None:
    bag, results = tmp_path / 'k.mcap', tmp_path / 'r.mcap'
    assert main(['convert', 'kitti', str(KITTI), '-o', str(bag), '--frames', '000002']) == 0
    assert main(['replay', str(bag), '-o', str(results), '--nodes', 'scene_flow_node']) == 0

    def evaluate(*source: str) -> dict:
        out = tmp_path / f'{source[-1].replace("/", "_")}.json'
        command = ['eval', 'sceneflow', '--data', str(KITTI), '--frames', '000002']
        assert main([*command, *source, '--json', str(out)]) == 0
        return json.loads(out.read_text())

    # The node runs the cascade by default; in process, the same core with the same seeds.
    a, b = evaluate('--results', str(results)), evaluate('--method', 'cascade')
    assert set(a) == {'frames', 'mean', 'seconds_per_frame'}
    for key in ('D1-all', 'D2-all', 'Fl-all', 'SF-all', 'D1-all-noc'):
        assert a['mean'][key] == pytest.approx(b['mean'][key], abs=0.05), key
    assert a['frames'][0]['frame'] == '000002'
    assert 0 < a['mean']['D1-all'] < 40 and 0 < a['mean']['Fl-all'] < 60
    # In process, one row per stage: the last is the result, the first the baseline method's.
    stages = ['initializer', 'ego_motion', 'objects', 'iteration_2']  # the packaged 2 passes
    assert [row['stage'] for row in b['stages']] == stages
    assert b['stages'][-1]['mean'] == b['mean'] and b['segmentation'] == 'motion'
    baseline = evaluate('--method', 'baseline')
    assert [row['stage'] for row in baseline['stages']] == ['initializer']
    assert b['stages'][0]['mean'] == baseline['stages'][0]['mean'] == baseline['mean']
    assert all(row['seconds_per_frame'] > 0 for row in b['stages'])
    assert b['stages'][1]['mean']['SF-all'] < b['stages'][0]['mean']['SF-all']
    one_pass = evaluate('--method', 'cascade', '--iterations', '1')
    assert [row['stage'] for row in one_pass['stages']] == stages[:3]
    # Up to the objects both runs are the same; a single pass is the last, so it refines its masks.
    assert [r['mean'] for r in one_pass['stages'][:2]] == [r['mean'] for r in b['stages'][:2]]
    assert one_pass['stages'][-1]['mean'] == one_pass['mean'] != b['stages'][2]['mean']
    command = ['render', 'sceneflow', '--results', str(results), '-o', str(tmp_path / 'png')]
    assert main(command) == 0
    assert (tmp_path / 'png' / '000002.png').stat().st_size > 10_000
    # Image, disparity + error, flow + error, and the segmentation the node published.
    assert cv2.imread(str(tmp_path / 'png' / '000002.png')).shape[0] == 6 * 375
    # In process: the cascade's own segmentation, with its objects' motions.
    command = ['render', 'sceneflow', '--data', str(KITTI), '--method', 'cascade']
    assert main([*command, '--frames', '000002', '-o', str(tmp_path / 'own')]) == 0
    own = cv2.imread(str(tmp_path / 'own' / '000002.png'))
    assert own.shape[0] == 6 * 375


def test_segmentation_through_convert_and_replay_equals_the_in_process_run(
    tmp_path: Path,
) -> None:
    data, bag, results = tmp_path / 'road', tmp_path / 'road.mcap', tmp_path / 'r.mcap'
    write_road_dataset(data, n_frames=1, seed=5, params=StereoSceneParams(), progress=False)
    command = ['convert', 'kitti', str(data), '-o', str(bag), '--segmentation', 'gt']
    assert main(command) == 0
    maps = [image_to_array(m.decode()) for m in read_raw_messages(bag, [SEGMENTATION_TOPIC])]
    obj_map = read_kitti_frame(data, '000000').ground_truth['obj_map']
    assert len(maps) == 2 and maps[0].dtype == np.uint16  # one per stereo pair
    np.testing.assert_array_equal(maps[0], obj_map)
    assert not maps[1].any()  # no map for the second pair: empty (never the reference)
    params = tmp_path / 'segmentation.yaml'
    params.write_text('/**/scene_flow_node:\n  ros__parameters:\n    use_segmentation: true\n')
    replay = ['replay', str(bag), '-o', str(results), '--nodes', 'scene_flow_node']
    assert main([*replay, '--params', str(params)]) == 0
    published = [
        image_to_array(m.decode()) for m in read_raw_messages(results, ['/stereo/segmentation'])
    ]
    assert len(published) == 1 and set(np.unique(published[0])) <= set(np.unique(obj_map))

    def evaluate(*source: str) -> dict:
        out = tmp_path / f'{source[1]}.json'
        assert main(['eval', 'sceneflow', '--data', str(data), *source, '--json', str(out)]) == 0
        return json.loads(out.read_text())

    replayed = evaluate('--results', str(results))
    in_process = evaluate('--method', 'cascade', '--segmentation', 'gt')
    for key in ('D1-all', 'D2-fg', 'Fl-fg', 'SF-fg', 'SF-all'):
        assert replayed['mean'][key] == pytest.approx(in_process['mean'][key], abs=0.05), key
    assert (
        main(
            [
                'convert',
                'kitti',
                str(data),
                '-o',
                str(tmp_path / 'x.mcap'),
                '--segmentation',
                'motion',
            ]
        )
        == 2
    )
    assert not (tmp_path / 'x.mcap').exists()


def _packaged_categories() -> list[str]:
    """The categories of the packaged first-stage models (models/cog_<category>.npz; the
    context cascade models/cog_context is not one)."""
    files = (REPO / 'models').glob('cog_*.npz')
    return sorted(p.stem.removeprefix('cog_') for p in files if p.stem != 'cog_context')


def test_eval_detection_writes_the_report(tmp_path: Path, capsys) -> None:
    data, out = tmp_path / 'data', tmp_path / 'detection.json'
    for index in range(2):
        frame = synthesize_indoor_frame(5, index, room_type='bedroom', image_scale=0.3)
        write_synthetic_indoor_frame(data, frame)
    # --model defaults to the packaged models/, as the cog_detector node's model_dir ''.
    assert main(['eval', 'detection', '--data', str(data), '--json', str(out)]) == 0
    assert 'mAP' in capsys.readouterr().out
    report = json.loads(out.read_text())
    assert {'mAP', 'AP', 'frames', 'seconds_per_frame', 'categories', 'per_frame'} <= set(report)
    packaged = _packaged_categories()
    assert sorted(report['AP']) == sorted(report['categories']) == packaged
    assert report['model'] == str((REPO / 'models').resolve())
    assert report['stage'] == 'full'  # the node's default: first stage + context cascade
    scored = [ap for ap in report['AP'].values() if ap is not None]
    assert scored and all(0.0 <= ap <= 100.0 for ap in scored)
    assert report['mAP'] == pytest.approx(np.mean(scored))
    assert report['frames'] == len(report['per_frame']) == 2 and report['seconds_per_frame'] > 0
    for category, details in report['categories'].items():
        rows = [f['categories'][category] for f in report['per_frame']]
        assert details['num_gt'] == sum(r['num_gt'] for r in rows)
        assert details['detections'] == sum(r['detections'] for r in rows)
        assert (report['AP'][category] is None) == (details['num_gt'] == 0)
        for row in rows:
            assert len(row['best_iou']) == row['num_gt']
            hits = [iou >= report['iou_threshold'] for iou in row['best_iou']]
            assert row['detected'] == sum(hits)
    assert report['categories']['bed']['num_gt'] >= 1

    one = tmp_path / 'bed.json'
    model = REPO / 'models' / 'cog_bed.npz'
    command = ['eval', 'detection', '--data', str(data), '--model', str(model)]
    assert main([*command, '--max-frames', '1', '--json', str(one)]) == 2  # one file: no cascade
    assert "stage 'full' needs a model folder" in capsys.readouterr().err
    command += ['--stage', 'first']
    assert main([*command, '--max-frames', '1', '--json', str(one)]) == 0
    report = json.loads(one.read_text())
    assert list(report['AP']) == ['bed'] and report['frames'] == 1 and report['stage'] == 'first'
    assert [f['frame'] for f in report['per_frame']] == ['kv2/synthetic/synth_5_000000']
    assert report['detection_params']['max_detections'] == 5  # the node's default
    overrides = ['--min-confidence', '0', '--max-detections', '1', '--json', str(one)]
    assert main([*command, '--max-frames', '1', *overrides]) == 0
    report = json.loads(one.read_text())
    assert report['detection_params']['min_confidence'] == 0.0
    assert report['per_frame'][0]['categories']['bed']['detections'] == 1
    assert report['frames_over_time_budget'] == []
    # a budget no frame can meet: every frame is cut (and named); 0: no budget at all
    assert main([*command, '--max-frames', '1', '--time-budget-s', '1e-9', *overrides]) == 0
    report = json.loads(one.read_text())
    assert report['detection_params']['time_budget_s'] == 1e-9
    assert report['frames_over_time_budget'] == ['kv2/synthetic/synth_5_000000']
    assert main([*command, '--max-frames', '1', '--time-budget-s', '0', *overrides]) == 0
    assert json.loads(one.read_text())['detection_params']['time_budget_s'] == 0.0
    missing = ['eval', 'detection', '--data', str(tmp_path / 'nowhere'), '--json', str(one)]
    assert main(missing) == 2
    assert 'not found' in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(['detect-eval', '--data', str(data), '--model', str(model)])


def test_render_detection_writes_the_pictures(tmp_path: Path, capsys) -> None:
    data, out = tmp_path / 'data', tmp_path / 'png'
    frames = []
    for index in range(2):
        frame = synthesize_indoor_frame(5, index, room_type='bedroom', image_scale=0.3)
        write_synthetic_indoor_frame(data, frame)
        frames.append(frame.frame)
    assert main(['render', 'detection', '--data', str(data), '-o', str(out)]) == 0
    assert 'mAP' in capsys.readouterr().out
    packaged = _packaged_categories()
    expected = [f.name.replace('/', '__') + '.png' for f in frames]
    expected += [f'pr_{category}.png' for category in packaged]
    assert sorted(p.name for p in out.iterdir()) == sorted(expected)
    for frame in frames:
        # colour image scaled to 480 px high | 480 x 480 top-down view
        panel = cv2.imread(str(out / (frame.name.replace('/', '__') + '.png')))
        height, width = frame.rgb.shape[:2]
        assert panel.shape == (480, round(width * 480 / height) + 480, 3)
    assert cv2.imread(str(out / 'pr_bed.png')).shape == (400, 480, 3)

    bag = tmp_path / 'frames.mcap'
    with_model = ['--results', str(bag), '--model', str(REPO / 'models'), '-o', str(out)]
    assert main(['render', 'detection', *with_model]) == 2
    assert '--model and --max-frames go with --data' in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(['render', 'detection', '-o', str(out)])  # needs --data or --results


def test_errors_are_reported_not_raised(tmp_path: Path, capsys) -> None:
    assert main(['convert', 'kitti', str(tmp_path), '-o', str(tmp_path / 'x.mcap')]) == 2
    assert 'expected a KITTI 2015 folder' in capsys.readouterr().err
    bag = tmp_path / 'results.mcap'
    assert main(['eval', 'sceneflow', '--results', str(bag), '--segmentation', 'gt']) == 2
    assert '--segmentation, --iterations and --params apply to --method' in capsys.readouterr().err
    assert main(['eval', 'sceneflow', '--results', str(bag), '--iterations', '1']) == 2
    in_process = ['eval', 'sceneflow', '--data', str(KITTI), '--frames', '000002']
    assert main([*in_process, '--method', 'baseline', '--iterations', '2']) == 2
    assert '--iterations needs --method cascade' in capsys.readouterr().err
    assert main([*in_process, '--method', 'cascade', '--iterations', '4']) == 2
    assert 'iterations must be 1..3, got 4' in capsys.readouterr().err


def _assert_same_messages(shipped_bag: Path, made_bag: Path, *, ray_cast: bool = False) -> None:
    """The two bags hold the same messages up to rounding.

    Floating-point rounding may differ across CPUs, so pixels may differ by one grey level and
    geometry by a tiny amount (``ray_cast``: a few pixels at object edges may flip to another
    surface); anything more means the shipped bag is stale. Raw bytes may also differ where
    CDR padding is left uninitialised, so contents are compared.
    """
    shipped = list(read_raw_messages(shipped_bag))
    made = list(read_raw_messages(made_bag))
    assert [(m.topic, m.log_time_ns) for m in shipped] == [(m.topic, m.log_time_ns) for m in made]
    for old, new in zip(shipped, made):
        assert old.msgtype == new.msgtype, old.topic
        if old.raw == new.raw:
            continue
        if old.msgtype == 'tf2_msgs/msg/TFMessage':  # no rclpy type: compare with rosbags
            a, b = (TYPESTORE.deserialize_cdr(m.raw, m.msgtype).transforms for m in (old, new))
            for x, y in zip(a, b, strict=True):
                assert (x.header.frame_id, x.child_frame_id) == (
                    y.header.frame_id,
                    y.child_frame_id,
                )
                r, q = x.transform.rotation, y.transform.rotation
                np.testing.assert_allclose([r.x, r.y, r.z, r.w], [q.x, q.y, q.z, q.w], atol=1e-9)
            continue
        a, b = old.decode(), new.decode()
        if old.msgtype == 'sensor_msgs/msg/CameraInfo':  # e.g. -0.0 vs 0.0 after other imports
            for field in ('d', 'k', 'r', 'p'):
                np.testing.assert_allclose(getattr(a, field), getattr(b, field), atol=1e-12)
            assert (a.width, a.height, a.distortion_model) == (
                b.width,
                b.height,
                b.distortion_model,
            )
        elif old.msgtype == 'sensor_msgs/msg/Imu':
            np.testing.assert_allclose(
                imu_to_r_world_camera(a), imu_to_r_world_camera(b), atol=1e-9
            )
        elif old.msgtype == 'std_msgs/msg/String':
            assert a.data == b.data, old.topic
        elif old.topic == '/ground_truth/layout':
            x, y = marker_array_to_room(a), marker_array_to_room(b)
            np.testing.assert_allclose(x.floor_polygon_xy_m, y.floor_polygon_xy_m, atol=1e-6)
            assert (x.floor_z_m, x.ceiling_z_m) == pytest.approx((y.floor_z_m, y.ceiling_z_m))
        elif old.msgtype == 'visualization_msgs/msg/MarkerArray':
            x, y = marker_array_to_cuboids(a), marker_array_to_cuboids(b)
            assert [c.category for c in x] == [c.category for c in y], old.topic
            for c, d in zip(x, y):
                np.testing.assert_allclose(c.center_m, d.center_m, atol=1e-6)
                np.testing.assert_allclose(c.size_m, d.size_m, atol=1e-6)
                assert math.remainder(c.yaw_rad - d.yaw_rad, 2 * math.pi) == pytest.approx(
                    0, abs=1e-6
                )
        else:
            assert old.msgtype == 'sensor_msgs/msg/Image', old.topic
            x, y = image_to_array(a).astype(np.float64), image_to_array(b).astype(np.float64)
            assert x.shape == y.shape, old.topic
            if ray_cast and a.encoding in ('rgb8', '16UC1'):
                assert np.mean(np.abs(x - y) > 1) < 2e-3, old.topic
            elif a.encoding == 'rgb8':
                assert np.abs(x - y).max() <= 1 and np.mean(x != y) < 1e-3, old.topic
            else:
                np.testing.assert_allclose(x, y, atol=1e-3, equal_nan=True, err_msg=old.topic)


def test_shipped_demo_bag_is_what_the_generator_makes(tmp_path: Path) -> None:
    """bags/demo_stereo.mcap is regenerated by `make bags`; it must match the generator."""
    fresh = tmp_path / 'demo.mcap'
    write_stereo_demo_bag(fresh)
    _assert_same_messages(REPO / 'bags' / 'demo_stereo.mcap', fresh)


def test_shipped_indoor_demo_bag_is_what_the_generator_makes(tmp_path: Path) -> None:
    """bags/demo_indoor.mcap is regenerated by `make bags`; it must match the generator, hold
    every category of the packaged models and stay small."""
    fresh = tmp_path / 'demo_indoor.mcap'
    names = write_indoor_demo_bag(fresh)
    shipped = REPO / 'bags' / 'demo_indoor.mcap'
    assert shipped.stat().st_size < 3_000_000
    _assert_same_messages(shipped, fresh, ray_cast=True)
    frames = [m.decode().data for m in read_raw_messages(shipped, ['/dataset/frame'])]
    assert frames == names and len(frames) == 6
    truth = [
        box.category
        for m in read_raw_messages(shipped, ['/ground_truth/cuboids'])
        for box in marker_array_to_cuboids(m.decode())
    ]
    assert set(_packaged_categories()) <= set(truth)


def test_demo_runs_without_the_shared_data(tmp_path: Path, capsys) -> None:
    out = tmp_path / 'demo'
    assert main(['demo', '--out', str(out), '--data', str(tmp_path / 'nowhere')]) == 0
    printed = capsys.readouterr().out
    assert 'only the procedural bag was run' in printed and 'D1-all' in printed
    assert 'only the synthetic indoor bag was run' in printed and 'AP@0.25' in printed
    summary = json.loads((out / 'summary.json').read_text())
    assert set(summary) == {'procedural', 'indoor_synthetic'}
    # Exact ground truth and a textured scene: the baseline's disparities are nearly all right.
    assert summary['procedural']['D1-all'] < 5.0
    assert len(list((out / 'demo_stereo_png').glob('*.png'))) == 3

    # The indoor half: what cog_detector published, scored against the bag's ground truth.
    indoor = summary['indoor_synthetic']
    packaged = _packaged_categories()
    assert indoor['frames'] == 6 and sorted(indoor['AP']) == packaged
    assert all(ap is not None and 0.0 <= ap <= 100.0 for ap in indoor['AP'].values())
    pictures = out / 'indoor' / 'demo_indoor'
    assert len(list(pictures.glob('*__synthetic__synth_*.png'))) == 6
    assert sorted(p.name for p in pictures.glob('pr_*.png')) == [f'pr_{c}.png' for c in packaged]
    report = json.loads((out / 'indoor' / 'demo_indoor_metrics.json').read_text())
    assert report['AP'] == indoor['AP'] and report['seconds_per_frame'] > 0
    assert sum(c['true_positives'] for c in report['categories'].values()) > 0
    # layout_node ran too: its room box is drawn, so it was published for every frame.
    results = out / 'indoor' / 'demo_indoor_results.mcap'
    assert len(list(read_raw_messages(results, ['/camera/room']))) == 6
    # ... and its rooms are scored against the annotated ones, as eval layout --results does.
    layout = json.loads((out / 'indoor' / 'demo_indoor_layout.json').read_text())
    assert len(layout['frames']) == 6 and 'room layout [%] that layout_node published' in printed
    assert indoor['layout'] == {m: layout[m] for m in indoor['layout']}
    assert 50 < indoor['layout']['free_space_iou'] <= 100
