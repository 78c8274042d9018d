"""The cog-ros command line end to end: convert -> replay -> eval/render, and the demo bag."""

from __future__ import annotations

import json
import os
from collections.abc import Iterator
from pathlib import Path

import pytest

from cog_ros.nodes.bagio import read_raw_messages
from cog_ros.tools.cli import main
from cog_ros.tools.synth import write_stereo_demo_bag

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
    from_bag, in_process = tmp_path / 'bag.json', tmp_path / 'core.json'
    assert (
        main(
            [
                'eval',
                'sceneflow',
                '--data',
                str(KITTI),
                '--frames',
                '000002',
                '--results',
                str(results),
                '--json',
                str(from_bag),
            ]
        )
        == 0
    )
    assert (
        main(
            [
                'eval',
                'sceneflow',
                '--data',
                str(KITTI),
                '--frames',
                '000002',
                '--method',
                'baseline',
                '--json',
                str(in_process),
            ]
        )
        == 0
    )
    a, b = json.loads(from_bag.read_text()), json.loads(in_process.read_text())
    assert set(a) == {'frames', 'mean', 'seconds_per_frame'}
    for key in ('D1-all', 'D2-all', 'Fl-all', 'SF-all', 'D1-all-noc'):
        assert a['mean'][key] == pytest.approx(b['mean'][key], abs=0.05), key
    assert a['frames'][0]['frame'] == '000002'
    assert 0 < a['mean']['D1-all'] < 40 and 0 < a['mean']['Fl-all'] < 60
    assert main(['render', '--results', str(results), '-o', str(tmp_path / 'png')]) == 0
    assert (tmp_path / 'png' / '000002.png').stat().st_size > 10_000


def test_errors_are_reported_not_raised(tmp_path: Path, capsys) -> None:
    assert main(['convert', 'kitti', str(tmp_path), '-o', str(tmp_path / 'x.mcap')]) == 2
    assert 'expected a KITTI 2015 folder' in capsys.readouterr().err


def test_shipped_demo_bag_is_what_the_generator_makes(tmp_path: Path) -> None:
    fresh = tmp_path / 'demo.mcap'
    write_stereo_demo_bag(fresh)
    shipped = [
        (m.topic, m.log_time_ns, m.raw)
        for m in read_raw_messages(REPO / 'bags' / 'demo_stereo.mcap')
    ]
    assert shipped == [(m.topic, m.log_time_ns, m.raw) for m in read_raw_messages(fresh)]
