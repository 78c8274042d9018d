"""Replay real KITTI frames (converted to MCAP at test time) through the real node."""

from __future__ import annotations

import json
import os
import signal
import time
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from ros_harness import ros_context

from cog_ros.core.config import to_flat
from cog_ros.core.datasets.kitti import read_kitti_frame
from cog_ros.core.scene_flow.cascade import estimate_scene_flow
from cog_ros.core.scene_flow.node_params import SceneFlowNodeParams
from cog_ros.nodes.bagio import read_raw_messages
from cog_ros.nodes.console import default_params_file
from cog_ros.nodes.replay import _interrupts_between_steps, replay_bag
from cog_ros.nodes.scene_flow_node import SceneFlowNode
from cog_ros.tools.convert import convert_kitti, frame_stamp_ns
from cog_ros.tools.evaluate import estimates_from_results_bag

pytestmark = pytest.mark.ros
STATS = '/replay/stats'
KITTI = Path(__file__).resolve().parents[2].parent / 'shared' / 'data' / 'kitti_scene_flow_2015'


@pytest.fixture(scope='module')
def kitti_bag(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp('kitti') / 'kitti.mcap'
    convert_kitti(KITTI, out, frames=['000002'], progress=False)
    return out


def _deterministic_part(bag: Path) -> list[tuple[str, int, bytes]]:
    """Every message of a results bag but /replay/stats (measured times): the README's claim."""
    return [(m.topic, m.log_time_ns, m.raw) for m in read_raw_messages(bag) if m.topic != STATS]


def test_replay_matches_core_and_is_deterministic(kitti_bag: Path, tmp_path: Path) -> None:
    first, second = tmp_path / 'a.mcap', tmp_path / 'b.mcap'
    report = replay_bag(kitti_bag, first, ['scene_flow_node'], progress=False)
    replay_bag(kitti_bag, second, ['scene_flow_node'], progress=False)
    assert report.rejected == {'scene_flow_node': {}}
    assert report.messages_out['/stereo/disparity'] == 2
    assert report.messages_out['/stereo/flow'] == 1
    a, b = _deterministic_part(first), _deterministic_part(second)
    assert a == b  # byte-identical: inputs, ground truth and every output
    assert {t for t, _, _ in a} >= {'/stereo/disparity', '/stereo/flow', '/stereo/left/image_rect'}
    (stats,) = (json.loads(m.decode().data) for m in read_raw_messages(first, [STATS]))
    assert stats['nodes']['scene_flow_node']['processed'] == {'stereo': 2}

    frame = read_kitti_frame(KITTI, '000002')
    core = estimate_scene_flow(
        frame.left_0,
        frame.right_0,
        frame.left_1,
        frame.right_1,
        frame.stereo,
        params=SceneFlowNodeParams().algorithm,
        rng=np.random.default_rng(frame_stamp_ns(0)),  # the node seeds with the pair's stamp
    )
    estimates, seconds = estimates_from_results_bag(first)
    estimate = estimates['000002']
    np.testing.assert_allclose(estimate.disparity_0, core.disparity_0, equal_nan=True)
    np.testing.assert_allclose(estimate.flow, core.flow, atol=1e-4)
    np.testing.assert_allclose(
        estimate.disparity_1, core.disparity_1_ref, atol=1e-3, equal_nan=True
    )
    assert seconds is not None and seconds > 0

    # The results bag opens with the mcap reader too, and keeps the inputs and ground truth.
    with first.open('rb') as handle:
        topics = {
            channel.topic
            for _, channel, _, _ in make_reader(
                handle, decoder_factories=[DecoderFactory()]
            ).iter_decoded_messages()
        }
    assert {
        '/stereo/disparity',
        '/stereo/flow',
        '/ground_truth/disparity',
        '/dataset/frame',
        '/replay/stats',
    } <= topics


def test_unknown_node_name_is_a_clear_error(kitti_bag: Path, tmp_path: Path) -> None:
    with pytest.raises(Exception, match="unknown node 'nope'"):
        replay_bag(kitti_bag, tmp_path / 'x.mcap', ['nope'], progress=False)
    assert not (tmp_path / 'x.mcap').exists()


def test_node_declares_the_packaged_parameters() -> None:
    with ros_context() as (context, _):
        node = SceneFlowNode(
            context=context,
            cli_args=['--ros-args', '--params-file', str(default_params_file('scene_flow_node'))],
        )
        expected = to_flat(SceneFlowNodeParams())
        declared = {name: node.get_parameter(name).value for name in expected}
        assert declared == {k: list(v) if isinstance(v, tuple) else v for k, v in expected.items()}
        descriptor = node.describe_parameter('algorithm.stereo.block_size_px')
        assert descriptor.integer_range[0].to_value == 31 and descriptor.description
        node.destroy_node()


def test_ctrl_c_is_raised_between_steps_only() -> None:
    """SIGINT during the replay is held until the replay checks for it: raised inside rclpy's
    message conversion it would come out as a RuntimeError and a traceback."""
    inherited = signal.getsignal(signal.SIGINT)  # a background job (CI) may ignore SIGINT
    try:
        signal.signal(signal.SIGINT, signal.default_int_handler)  # as from a terminal
        with _interrupts_between_steps() as interrupted:
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.01)  # the handler has run: nothing was raised here
            with pytest.raises(KeyboardInterrupt):
                interrupted()
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # restored
        signal.signal(signal.SIGINT, signal.SIG_IGN)  # ignored stays ignored
        with _interrupts_between_steps() as interrupted:
            assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.01)
            interrupted()
    finally:
        signal.signal(signal.SIGINT, inherited)
