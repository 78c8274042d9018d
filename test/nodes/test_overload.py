"""Sensor mode under overload, over real DDS: a burst of real KITTI stereo sets into
scene_flow_node, and a cog_detector whose /diagnostics must keep coming while it computes.

Checked: the newest set is always computed and the skipped ones are counted as superseded; the
samples DDS dropped (the burst overflows the sensor-data queue) are counted from sequence gaps,
so handled + lost == sent per topic; flow still joins consecutive camera frames; /diagnostics
goes WARN naming the superseded sets and reports while a compute is running.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from node_inputs import INDOOR_INPUTS, STEREO_INPUTS, NodeRig, indoor_arrays, indoor_messages
from rclpy.parameter import Parameter
from ros_harness import ros_context
from sensor_msgs.msg import Image
from stereo_msgs.msg import DisparityImage
from visualization_msgs.msg import MarkerArray

from cog_ros.core.datasets.kitti import read_kitti_frame
from cog_ros.nodes.cog_detector import CogDetectorNode
from cog_ros.nodes.scene_flow_node import SceneFlowNode
from msg_adapters.camera_info import pinhole_to_camera_info
from msg_adapters.header import header_stamp_ns, make_header
from msg_adapters.image import array_to_image

pytestmark = pytest.mark.ros
KITTI = Path(__file__).resolve().parents[3] / 'shared' / 'data' / 'kitti_scene_flow_2015'
S = 1_000_000_000
PERIOD_NS = S // 10  # KITTI's 10 Hz
BURST = 8


def _kitti_messages(frame, which: int, stamp_ns: int) -> dict:
    header = make_header(stamp_ns, 'camera_left_optical_frame')
    left, right = (frame.left_0, frame.right_0) if which == 0 else (frame.left_1, frame.right_1)
    return {
        'left/image_rect': array_to_image(left, 'rgb8', header=header),
        'right/image_rect': array_to_image(right, 'rgb8', header=header),
        'left/camera_info': pinhole_to_camera_info(frame.stereo.left, header=header),
        'right/camera_info': pinhole_to_camera_info(frame.stereo.right, header=header),
    }


def _statuses(rig: NodeRig) -> list:
    name = rig.node.get_fully_qualified_name()
    return [s for m in rig.out.messages['/diagnostics'] for s in m.status if s.name == name]


def test_scene_flow_burst_keeps_the_newest_sets_and_counts_every_loss() -> None:
    frame = read_kitti_frame(KITTI, '000002')
    overrides = [
        Parameter('diagnostics.period_s', value=0.05),
        Parameter('sync.exact_sync', value=True),
        Parameter('max_frame_gap_s', value=0.15),
    ]
    with ros_context() as (context, executor):
        node = SceneFlowNode(context=context, namespace='/stereo', parameter_overrides=overrides)
        outputs = {'disparity': DisparityImage, 'flow': Image}
        rig = NodeRig(executor, node, '/stereo', STEREO_INPUTS, outputs)
        sent = 0
        rig.send(_kitti_messages(frame, 0, 1 * S))
        stamps = [10 * S + i * PERIOD_NS for i in range(BURST + 1)]
        for i, stamp in enumerate(stamps[:-1]):  # published without spinning: DDS must drop
            for topic, msg in _kitti_messages(frame, i % 2, stamp).items():
                rig.pubs[topic].publish(msg)
        assert rig.wait_until(lambda: node.idle() and node.sets_completed > 1, 60.0)
        rig.send(_kitti_messages(frame, BURST % 2, stamps[-1]))  # reveals losses at the tail
        sent = BURST + 2

        assert node.rejected['internal_error'] == 0, dict(node.rejected)
        for topic in rig.pubs:
            full = f'/stereo/{topic}'
            assert node.handled[full] + node.lost.lost[full] == sent, (topic, node.lost.lost)
        assert sum(node.lost.lost.values()) > 0  # the burst overflowed the sensor-data queue
        completed = node.sets_completed
        superseded = node.rejected['superseded']
        assert node.processed['stereo'] + superseded == completed, dict(node.rejected)
        assert superseded >= 1  # sets arrived while the worker was busy
        disparity_stamps = [header_stamp_ns(m) for m in rig.received('disparity')]
        assert disparity_stamps[-2:] == stamps[-2:]  # the newest burst set, then the last one
        assert disparity_stamps == sorted(disparity_stamps)
        # Each flow joins a computed set with the set just before it, computed or not.
        flow_stamps = [header_stamp_ns(m) for m in rig.received('flow')]
        assert flow_stamps and all(s + PERIOD_NS in disparity_stamps for s in flow_stamps)
        assert any(s not in disparity_stamps for s in flow_stamps)  # partner was superseded

        assert rig.wait_until(lambda: any('superseded' in s.message for s in _statuses(rig)))
        warned = next(s for s in _statuses(rig) if 'superseded' in s.message)
        values = {v.key: v.value for v in warned.values}
        assert values['overload_policy'] == 'latest_set'
        assert int(values['dropped superseded']) >= 1
        assert any(int(values[f'lost_in_dds /stereo/{t}']) > 0 for t in rig.pubs)


def test_cog_detector_diagnostics_keep_coming_while_it_computes() -> None:
    arrays = indoor_arrays(width_px=365)  # full size: about a second of compute
    overrides = [Parameter('diagnostics.period_s', value=0.1)]
    with ros_context() as (context, executor):
        node = CogDetectorNode(context=context, namespace='/camera', parameter_overrides=overrides)
        rig = NodeRig(executor, node, '/camera', INDOOR_INPUTS, {'cuboids': MarkerArray})
        messages = indoor_messages(arrays, 1 * S)
        for topic in ('imu', 'color/image_raw', 'depth/image_raw', 'color/camera_info'):
            rig.pubs[topic].publish(messages[topic])
        rig.wait_for('cuboids', 1, timeout_s=60.0)
        during = [
            s for s in _statuses(rig) if {v.key: v.value for v in s.values}['in_flight'] == '1'
        ]
        assert len(during) >= 2, [(s.message, len(s.values)) for s in _statuses(rig)]
        assert node.processed['rgbd'] == 1
