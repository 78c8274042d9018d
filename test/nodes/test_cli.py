"""The cog-ros command line end to end: convert -> replay -> eval/render, eval detection, and
the demo bag."""

from __future__ import annotations

import json
import os
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from cog_ros.core.synthetic.indoor.generate import (
    synthesize_indoor_frame,
    write_synthetic_indoor_frame,
)
from cog_ros.nodes.bagio import read_raw_messages
from cog_ros.tools.cli import main
from cog_ros.tools.synth import write_stereo_demo_bag
from msg_adapters.image import image_to_array

pytestmark = pytest.mark.ros
REPO = Path(__file__).resolve().parents[2]
KITTI = REPO.parent / 'shared' / 'data' / 'kitti_scene_flow_2015'


@pytest.fixture(autouse=True)
def _restore_environment() -> Iterator[None]:
    """The CLI switches this process to in-process-only discovery for replay; undo it after."""
    saved = dict(os.environ)
    yield
    os.environ.clear()
    os.environ.update(saved)


def test_eval_of_replayed_results_equals_in_process_baseline(tmp_path: Path) -> None:
    bag, results = tmp_path / 'k.mcap', tmp_path / 'r.mcap'
    assert main(['convert', 'kitti', str(KITTI), '-o', str(bag), '--frames', '000002']) == 0
    assert main(['replay', str(bag), '-o', str(results), '--nodes', 'scene_flow_node']) == 0

    def evaluate(*source: str) -> dict:
        out = tmp_path / f'{source[-1].replace("/", "_")}.json'
        command = ['eval', 'sceneflow', '--data', str(KITTI), '--frames', '000002']
        assert main([*command, *source, '--json', str(out)]) == 0
        return json.loads(out.read_text())

    a, b = evaluate('--results', str(results)), evaluate('--method', 'baseline')
    assert set(a) == {'frames', 'mean', 'seconds_per_frame'}
    for key in ('D1-all', 'D2-all', 'Fl-all', 'SF-all', 'D1-all-noc'):
        assert a['mean'][key] == pytest.approx(b['mean'][key], abs=0.05), key
    assert a['frames'][0]['frame'] == '000002'
    assert 0 < a['mean']['D1-all'] < 40 and 0 < a['mean']['Fl-all'] < 60
    assert main(['render', '--results', str(results), '-o', str(tmp_path / 'png')]) == 0
    assert (tmp_path / 'png' / '000002.png').stat().st_size > 10_000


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
    packaged = sorted(p.stem.removeprefix('cog_') for p in (REPO / 'models').glob('cog_*.npz'))
    assert sorted(report['AP']) == sorted(report['categories']) == packaged
    assert report['model'] == str((REPO / 'models').resolve())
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
    assert main([*command, '--max-frames', '1', '--json', str(one)]) == 0
    report = json.loads(one.read_text())
    assert list(report['AP']) == ['bed'] and report['frames'] == 1
    assert [f['frame'] for f in report['per_frame']] == ['kv2/synthetic/synth_5_000000']
    missing = ['eval', 'detection', '--data', str(tmp_path / 'nowhere'), '--json', str(one)]
    assert main(missing) == 2
    assert 'not found' in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(['detect-eval', '--data', str(data), '--model', str(model)])


def test_errors_are_reported_not_raised(tmp_path: Path, capsys) -> None:
    assert main(['convert', 'kitti', str(tmp_path), '-o', str(tmp_path / 'x.mcap')]) == 2
    assert 'expected a KITTI 2015 folder' in capsys.readouterr().err


def test_shipped_demo_bag_is_what_the_generator_makes(tmp_path: Path) -> None:
    """bags/demo_stereo.mcap is regenerated by `make bags`; it must match the generator.

    Floating-point rounding may differ across CPUs, so pixels may differ by one grey level and
    ground truth by a tiny amount; anything more means the shipped bag is stale.
    """
    fresh = tmp_path / 'demo.mcap'
    write_stereo_demo_bag(fresh)
    shipped = list(read_raw_messages(REPO / 'bags' / 'demo_stereo.mcap'))
    made = list(read_raw_messages(fresh))
    assert [(m.topic, m.log_time_ns) for m in shipped] == [(m.topic, m.log_time_ns) for m in made]
    for old, new in zip(shipped, made):
        if old.raw == new.raw:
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
            continue
        assert old.msgtype == 'sensor_msgs/msg/Image', old.topic
        x, y = image_to_array(a).astype(np.float64), image_to_array(b).astype(np.float64)
        if a.encoding == 'rgb8':
            assert np.abs(x - y).max() <= 1 and np.mean(x != y) < 1e-3, old.topic
        else:
            np.testing.assert_allclose(x, y, atol=1e-3, equal_nan=True, err_msg=old.topic)


def test_demo_runs_without_the_shared_data(tmp_path: Path, capsys) -> None:
    out = tmp_path / 'demo'
    assert main(['demo', '--out', str(out), '--data', str(tmp_path / 'nowhere')]) == 0
    printed = capsys.readouterr().out
    assert 'only the procedural bag was run' in printed and 'D1-all' in printed
    summary = json.loads((out / 'summary.json').read_text())
    assert set(summary) == {'procedural'}
    # Exact ground truth and a textured scene: the baseline's disparities are nearly all right.
    assert summary['procedural']['D1-all'] < 5.0
    assert len(list((out / 'demo_stereo_png').glob('*.png'))) == 3
