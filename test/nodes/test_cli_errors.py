"""The command line on bad input: one line naming the problem, exit code 2, and no output file
that looks valid; Ctrl-C during a replay exits quietly."""

from __future__ import annotations

import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from rclpy.serialization import serialize_message

from cog_ros.nodes.bagio import McapWriter, read_raw_messages
from cog_ros.tools.cli import main

pytestmark = pytest.mark.ros
REPO = Path(__file__).resolve().parents[2]
STEREO_BAG = REPO / 'bags' / 'demo_stereo.mcap'
KITTI = REPO.parent / 'shared' / 'data' / 'kitti_scene_flow_2015' / 'training'
BIN = Path(sys.executable).parent


pytestmark = pytest.mark.usefixtures('restore_environment')


def _error_line(capsys) -> str:
    lines = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    err = [line for line in lines if not line.startswith(('replay: ', 'kitti: '))]  # tqdm
    assert len(err) == 1 and err[0].startswith('cog-ros: error: '), lines
    return err[0]


def _nothing_written(folder: Path, name: str) -> None:
    assert not (folder / name).exists()
    assert not list(folder.glob('.partial-*')), 'temporary bag left behind'


def _copy_bag(source: Path, out: Path, keep=lambda message: message) -> None:
    """``source`` rewritten through ``keep`` (None drops a message, else the message to write)."""
    with McapWriter(out) as writer:
        for message in read_raw_messages(source):
            kept = keep(message)
            if kept is not None:
                writer.write_raw(kept.topic, kept.msgtype, kept.log_time_ns, kept.raw)


def test_topic_filter_matching_nothing_reads_nothing() -> None:
    assert list(read_raw_messages(STEREO_BAG, ['/no/such/topic'])) == []
    assert list(read_raw_messages(STEREO_BAG, [])) == []
    assert len(list(read_raw_messages(STEREO_BAG, ['/dataset/frame']))) == 3


def test_eval_of_an_input_bag_is_a_one_line_error(tmp_path: Path, capsys) -> None:
    out = tmp_path / 'm.json'
    command = ['eval', 'sceneflow', '--results', str(STEREO_BAG), '--json', str(out)]
    assert main(command) == 2
    assert 'no /stereo/disparity messages' in _error_line(capsys)
    assert not out.exists()


def test_replay_of_a_bag_without_camera_info_fails_cleanly(tmp_path: Path, capsys) -> None:
    bag = tmp_path / 'no_info.mcap'
    _copy_bag(STEREO_BAG, bag, lambda m: None if 'camera_info' in m.topic else m)
    results = tmp_path / 'out'
    results.mkdir()
    command = ['replay', str(bag), '-o', str(results / 'r.mcap'), '--nodes', 'scene_flow_node']
    assert main(command) == 2
    line = _error_line(capsys)
    assert 'no /stereo/left/camera_info' in line and 'scene_flow_node needs' in line
    _nothing_written(results, 'r.mcap')


def test_replay_where_every_input_is_dropped_fails_cleanly(tmp_path: Path, capsys) -> None:
    def uncalibrated(message):
        if message.topic != '/stereo/left/camera_info':
            return message
        info = message.decode()
        info.k = [0.0] * 9
        return type(message)(message.topic, message.msgtype, message.log_time_ns,
                             serialize_message(info))  # fmt: skip

    bag = tmp_path / 'uncalibrated.mcap'
    _copy_bag(STEREO_BAG, bag, uncalibrated)
    results = tmp_path / 'out'
    results.mkdir()
    command = ['replay', str(bag), '-o', str(results / 'r.mcap'), '--nodes', 'scene_flow_node']
    assert main(command) == 2
    line = _error_line(capsys)
    assert 'scene_flow_node published nothing' in line and 'bad_camera_info 6' in line
    _nothing_written(results, 'r.mcap')


@pytest.mark.parametrize('missing', ['image_3/000002_10.png', 'image_2/000002_10.png'])
def test_convert_kitti_with_a_missing_image_names_it(tmp_path: Path, capsys, missing) -> None:
    root = tmp_path / 'kitti' / 'training'
    for folder in ('image_2', 'image_3', 'calib_cam_to_cam'):
        (root / folder).mkdir(parents=True)
        for path in sorted((KITTI / folder).glob('000002*')):
            shutil.copy(path, root / folder / path.name)
    (root / missing).unlink()
    out = tmp_path / 'k.mcap'
    assert main(['convert', 'kitti', str(tmp_path / 'kitti'), '-o', str(out)]) == 2
    assert f'{missing}: file not found' in _error_line(capsys)
    _nothing_written(tmp_path, 'k.mcap')


def test_ctrl_c_during_replay_exits_quietly(tmp_path: Path) -> None:
    results = tmp_path / 'r.mcap'
    process = subprocess.Popen(
        [str(BIN / 'cog-ros'), 'replay', str(REPO / 'bags' / 'demo_indoor.mcap'), '-o',
         str(results), '--nodes', 'cog_detector'],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        # As from a terminal: SIGINT at its default, whatever this test process inherited.
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 60
        while not list(tmp_path.glob('.partial-*')) and process.poll() is None:
            assert time.monotonic() < deadline, 'replay never started'
            time.sleep(0.05)
        time.sleep(1.0)  # into the replay (10 detectors: about a second per frame)
        process.send_signal(signal.SIGINT)
        output, _ = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            process.kill()
            process.communicate()
    assert process.returncode == 130, output
    assert 'Traceback' not in output, output
    assert output.rstrip().endswith('cog-ros: interrupted'), output
    _nothing_written(tmp_path, 'r.mcap')


def test_train_cog_refuses_small_and_large_categories_together(tmp_path: Path, capsys) -> None:
    command = ['train', 'cog', '--data', str(tmp_path), '--categories', 'bed,Pillow']
    assert main([*command, '-o', str(tmp_path / 'models')]) == 2
    assert 'small-object categories (pillow)' in _error_line(capsys)
    assert not (tmp_path / 'models').exists()


def test_train_cog_refuses_heading_cells_of_large_categories(tmp_path: Path, capsys) -> None:
    command = ['train', 'cog', '--data', str(tmp_path), '--categories', 'bed', '--heading-cells']
    assert main([*command, '1', '-o', str(tmp_path / 'models')]) == 2
    assert '--heading-cells is for small-object categories' in _error_line(capsys)
    assert not (tmp_path / 'models').exists()
