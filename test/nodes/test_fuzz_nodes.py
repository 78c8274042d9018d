"""Seeded fuzzing of every node over real DDS: a few hundred malformed messages each.

Each trial publishes one complete input set (one stamp, exact sync) with one to three random
mutations (``fuzz_mutations``) or, now and then, images too small for the algorithms. Checked:
no crash and no internal error; every set and Imu is accounted for (processed + rejected ==
sent, in the node and on /diagnostics); the node still answers, and a valid frame afterwards
gives the same output as before the fuzzing.

The soak (``make soak``, not in CI) runs the same tests with COG_ROS_FUZZ_MESSAGES=10000: at
least that many malformed messages per node.
"""

from __future__ import annotations

import os
import resource
from collections import Counter
from typing import Any

import numpy as np
import pytest
from fuzz_mutations import mutate
from node_inputs import (
    INDOOR_INPUTS,
    STEREO_INPUTS,
    NodeRig,
    indoor_arrays,
    indoor_messages,
    scaled_camera,
    stereo_arrays,
    stereo_messages,
)
from rclpy.parameter import Parameter
from ros_harness import ros_context
from sensor_msgs.msg import Image
from stereo_msgs.msg import DisparityImage
from visualization_msgs.msg import MarkerArray

from cog_ros.nodes.cog_detector import CogDetectorNode
from cog_ros.nodes.layout_node import LayoutNode
from cog_ros.nodes.scene_flow_node import SceneFlowNode
from msg_adapters.disparity import disparity_msg_to_array
from msg_adapters.imu import imu_to_r_world_camera
from msg_adapters.markers import marker_array_to_cuboids, marker_array_to_room

pytestmark = pytest.mark.ros
SEED = 20181205
S = 1_000_000_000
MIN_MESSAGES = int(os.environ.get('COG_ROS_FUZZ_MESSAGES', '0'))  # per node (make soak)
COMMON = [Parameter('diagnostics.period_s', value=0.2), Parameter('sync.exact_sync', value=True)]


def _tiny(arrays: dict[str, Any], rng: np.random.Generator) -> dict[str, Any]:
    """The same frame cropped to at most 11 x 11 px (cameras rescaled to match)."""
    width, height = (int(v) for v in rng.integers(1, 12, size=2))
    out = {}
    for key, value in arrays.items():
        if isinstance(value, list):
            out[key] = [np.ascontiguousarray(v[:height, :width]) for v in value]
        elif isinstance(value, np.ndarray):
            out[key] = np.ascontiguousarray(value[:height, :width])
        elif key.endswith('camera'):
            out[key] = scaled_camera(value, width, height)
        else:
            out[key] = value
    return out


def _fuzz(rig: NodeRig, make, arrays, trials: int, rng) -> dict[str, Any]:
    """``trials`` mutated sets (stamps from 10 s, 0.1 s apart), then a valid frame at a fresh
    stamp; returns the counts for the assertions and the summary."""
    units = messages_sent = trial = 0
    mutations: Counter[str] = Counter()
    while trial < trials or messages_sent < MIN_MESSAGES:
        stamp = 10 * S + trial * (S // 10)
        source = _tiny(arrays, rng) if rng.random() < 0.08 else arrays
        messages = {t: m for t, m in make(source, trial % 2, stamp).items() if t in rig.pubs}
        mutations.update(mutate(rng, messages) or ['none'])
        rig.send(messages)
        units += 1 + ('imu' in messages)  # one synchronized set, plus its Imu
        messages_sent += len(messages)
        trial += 1
    before = len(rig.received(reference_topic(rig)))
    after_s = 10 + trial // 10 + 10  # newer than every fuzzed set
    good = {t: m for t, m in make(arrays, 0, after_s * S).items() if t in rig.pubs}
    rig.send(good)
    rig.wait_for(reference_topic(rig), before + 1, timeout_s=30.0)
    units += 1 + ('imu' in good)
    return {'units': units, 'messages': messages_sent, 'mutations': mutations}


def reference_topic(rig: NodeRig) -> str:
    return next(t.rsplit('/', 1)[-1] for t in rig.out.messages if t != '/diagnostics')


def _check_accounting(rig: NodeRig, result: dict[str, Any]) -> None:
    node = rig.node
    assert node.rejected['internal_error'] == 0, dict(node.rejected)
    processed, rejected = sum(node.processed.values()), sum(node.rejected.values())
    assert processed + rejected == result['units'], (dict(node.processed), dict(node.rejected))
    assert not [r for r in node.rejected if r.startswith('unsynchronized')]
    assert rejected > result['units'] // 3  # the fuzzing did reach the checks

    def reported() -> bool:
        values = rig.diagnostics()
        counts = {
            k: int(v) for k, v in values.items() if k.split(' ')[0] in ('dropped', 'processed')
        }
        expected = {f'dropped {r}': n for r, n in node.rejected.items() if n}
        expected.update({f'processed {k}': n for k, n in node.processed.items() if n})
        return counts == expected

    assert rig.wait_until(reported), (rig.diagnostics(), dict(node.rejected))
    peak_rss_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss >> 10
    print(
        f'{node.get_name()}: {result["messages"]} messages in {result["units"]} units '
        f'({len(result["mutations"])} kinds of mutation), '
        f'processed {dict(node.processed)}, rejected {dict(sorted(node.rejected.items()))}; '
        f'peak RSS of the test process {peak_rss_mb} MB'
    )


def test_fuzz_scene_flow_node() -> None:
    rng = np.random.default_rng(SEED)
    arrays = stereo_arrays()
    overrides = [*COMMON, Parameter('algorithm.stereo.num_disparities_px', value=16)]
    with ros_context() as (context, executor):
        node = SceneFlowNode(context=context, namespace='/stereo', parameter_overrides=overrides)
        outputs = {'disparity': DisparityImage, 'flow': Image}
        rig = NodeRig(executor, node, '/stereo', STEREO_INPUTS, outputs)
        rig.send(stereo_messages(arrays, 0, 1 * S))
        rig.wait_for('disparity', 1)
        result = _fuzz(rig, stereo_messages, arrays, 200, rng)
        result['units'] += 1
        _check_accounting(rig, result)
        first, last = (disparity_msg_to_array(rig.received('disparity')[i]) for i in (0, -1))
        np.testing.assert_array_equal(first.disparity_px, last.disparity_px)
        assert rig.received('flow')  # consecutive valid frames got flow during the fuzzing


def _indoor(arrays, which: int, stamp_ns: int) -> dict[str, Any]:
    return indoor_messages(arrays, stamp_ns)


def test_fuzz_layout_node() -> None:
    rng = np.random.default_rng(SEED + 1)
    arrays = indoor_arrays()
    with ros_context() as (context, executor):
        node = LayoutNode(context=context, namespace='/camera', parameter_overrides=COMMON)
        rig = NodeRig(executor, node, '/camera', INDOOR_INPUTS, {'room': MarkerArray})
        rig.send(_indoor(arrays, 0, 1 * S))
        rig.wait_for('room', 1)
        result = _fuzz(rig, _indoor, arrays, 200, rng)
        result['units'] += 2
        _check_accounting(rig, result)
        r_room = imu_to_r_world_camera(arrays['imu']).T
        first, last = (
            marker_array_to_room(rig.received('room')[i], r_frame_room=r_room) for i in (0, -1)
        )
        np.testing.assert_array_equal(first.floor_polygon_xy_m, last.floor_polygon_xy_m)
        assert (first.floor_z_m, first.ceiling_z_m) == (last.floor_z_m, last.ceiling_z_m)


def test_fuzz_cog_detector() -> None:
    rng = np.random.default_rng(SEED + 2)
    arrays = indoor_arrays(width_px=120)
    overrides = [
        *COMMON,
        Parameter('categories', value=['bed', 'chair']),
        Parameter('detection.min_confidence', value=0.0),
    ]
    with ros_context() as (context, executor):
        node = CogDetectorNode(context=context, namespace='/camera', parameter_overrides=overrides)
        rig = NodeRig(executor, node, '/camera', INDOOR_INPUTS, {'cuboids': MarkerArray})
        rig.send(_indoor(arrays, 0, 1 * S))
        rig.wait_for('cuboids', 1)
        result = _fuzz(rig, _indoor, arrays, 100, rng)
        result['units'] += 2
        _check_accounting(rig, result)
        r_box = imu_to_r_world_camera(arrays['imu']).T
        first, last = (
            marker_array_to_cuboids(rig.received('cuboids')[i], r_frame_box=r_box) for i in (0, -1)
        )
        assert first and [(b.category, b.score) for b in first] == [
            (b.category, b.score) for b in last
        ]
        for a, b in zip(first, last, strict=True):
            np.testing.assert_array_equal(a.center_m, b.center_m)
