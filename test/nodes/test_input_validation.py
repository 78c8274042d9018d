"""Bad inputs over real DDS: each is rejected with one reason, counted in /diagnostics, and
the node goes on; big-endian depth gives the same results; far or byte-swapped depth is a
frame like any other."""

from __future__ import annotations

import math

import numpy as np
import pytest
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
from cog_ros.nodes.throttle import ReasonThrottle
from msg_adapters.camera_info import pinhole_to_camera_info
from msg_adapters.disparity import disparity_msg_to_array
from msg_adapters.header import make_header
from msg_adapters.image import array_to_image, image_to_array
from msg_adapters.imu import imu_to_r_world_camera
from msg_adapters.markers import marker_array_to_room

pytestmark = pytest.mark.ros
S = 1_000_000_000
FAST = [Parameter('diagnostics.period_s', value=0.2), Parameter('sync.exact_sync', value=True)]


def _big_endian(msg, dtype: str):
    """The same pixels with swapped bytes and is_bigendian = 1 (what a big-endian host sends)."""
    pixels = image_to_array(msg)
    msg.data = pixels.astype(np.dtype(dtype).newbyteorder('>')).tobytes()
    msg.is_bigendian = 1
    return msg


def _accounted(node, sent: int) -> None:
    """Every set or Imu sent was either processed or rejected, and /diagnostics says so."""
    assert sum(node.processed.values()) + sum(node.rejected.values()) == sent, (
        dict(node.processed),
        dict(node.rejected),
    )
    assert node.rejected['internal_error'] == 0


def _diagnostics_match(rig: NodeRig) -> None:
    node = rig.node

    def reported() -> bool:
        values = rig.diagnostics()
        dropped = {
            k[len('dropped ') :]: int(v) for k, v in values.items() if k.startswith('dropped ')
        }
        processed = {
            k[len('processed ') :]: int(v) for k, v in values.items() if k.startswith('processed ')
        }
        return dropped == {r: n for r, n in node.rejected.items() if n} and processed == {
            k: n for k, n in node.processed.items() if n
        }

    # The newest report, not merely an older one: both counters must have caught up.
    assert rig.wait_until(reported), (rig.diagnostics(), dict(node.rejected), dict(node.processed))


def _imu(base, stamp_ns: int, xyzw, covariance0: float = 0.0):
    msg = type(base)()
    msg.header = make_header(stamp_ns, base.header.frame_id)
    msg.orientation.x, msg.orientation.y, msg.orientation.z, msg.orientation.w = xyzw
    msg.orientation_covariance[0] = covariance0
    return msg


BAD_QUATERNIONS = [
    (0.0, 0.0, 0.0, 0.0),
    (math.nan, 0.0, 0.0, 1.0),
    (0.0, math.inf, 0.0, 0.0),
    (1e-310, 1e-310, 1e-310, 1e-310),  # denormal
    (0.0, 0.0, 0.0, 2.0),  # far from unit norm
]


def test_layout_node_counts_bad_depth_and_imu_with_reasons() -> None:
    arrays = indoor_arrays()
    with ros_context() as (context, executor):
        node = LayoutNode(context=context, namespace='/camera', parameter_overrides=FAST)
        rig = NodeRig(executor, node, '/camera', INDOOR_INPUTS, {'room': MarkerArray})
        sent = 0

        def send(messages) -> None:
            nonlocal sent
            rig.send(messages)
            sent += ('depth/image_raw' in messages) + ('imu' in messages)  # sets and imus

        send(indoor_messages(arrays, 1 * S))
        rig.wait_for('room', 1)
        # Big-endian 16UC1 and 32FC1 depth: the same metres, so the same room.
        messages = indoor_messages(arrays, 2 * S)
        messages['depth/image_raw'] = _big_endian(messages['depth/image_raw'], 'u2')
        send(messages)
        messages = indoor_messages(arrays, 3 * S)
        depth_m = np.where(arrays['depth_mm'] > 0, arrays['depth_mm'] / 1000.0, np.nan)
        float_depth = array_to_image(
            depth_m.astype(np.float32), '32FC1', header=messages['depth/image_raw'].header
        )
        messages['depth/image_raw'] = _big_endian(float_depth, 'f4')
        send(messages)
        rig.wait_for('room', 3)
        r_room = imu_to_r_world_camera(arrays['imu']).T
        first, *others = (
            marker_array_to_room(m, r_frame_room=r_room) for m in rig.received('room')
        )
        for other in others:
            np.testing.assert_allclose(
                other.floor_polygon_xy_m, first.floor_polygon_xy_m, atol=1e-4
            )
            assert other.floor_z_m == pytest.approx(first.floor_z_m, abs=1e-4)

        # Depth that cannot give a room: all zero, all NaN, a 4x3 image.
        messages = indoor_messages(arrays, 4 * S)
        messages['depth/image_raw'] = array_to_image(
            np.zeros_like(arrays['depth_mm']), '16UC1', header=messages['depth/image_raw'].header
        )
        send(messages)
        messages = indoor_messages(arrays, 5 * S)
        messages['depth/image_raw'] = array_to_image(
            np.full(depth_m.shape, np.nan, np.float32),
            '32FC1',
            header=messages['depth/image_raw'].header,
        )
        send(messages)
        messages = indoor_messages(arrays, 6 * S)
        header = messages['depth/image_raw'].header
        messages['depth/image_raw'] = array_to_image(
            np.full((3, 4), 2000, np.uint16), '16UC1', header=header
        )
        messages['depth/camera_info'] = pinhole_to_camera_info(
            scaled_camera(arrays['camera'], 4, 3), header=header
        )
        send(messages)
        # Far depth everywhere (65.535 m, the 16UC1 maximum): still a frame like any other.
        messages = indoor_messages(arrays, 7 * S)
        messages['depth/image_raw'] = array_to_image(
            np.full_like(arrays['depth_mm'], 65535),
            '16UC1',
            header=messages['depth/image_raw'].header,
        )
        send(messages)
        assert node.rejected['depth_no_valid_pixels'] == 2
        assert node.rejected['depth_too_few_points'] == 1

        # Bad orientations are rejected on receipt; the last good one stays in use.
        for k, xyzw in enumerate(BAD_QUATERNIONS):
            send({'imu': _imu(arrays['imu'], 7 * S + k, xyzw)})
        send({'imu': _imu(arrays['imu'], 7 * S + 9, (0.0, 0.0, 0.0, 1.0), covariance0=-1.0)})
        assert node.rejected['imu_bad_quaternion'] == len(BAD_QUATERNIONS)
        assert node.rejected['imu_no_orientation'] == 1
        messages = indoor_messages(arrays, 20 * S)
        del messages['imu']
        send(messages)  # the last good imu is 13 s older
        assert node.rejected['imu_too_old'] == 1
        count = len(rig.received('room'))
        send(indoor_messages(arrays, 21 * S))
        rig.wait_for('room', count + 1)
        again = marker_array_to_room(rig.received('room')[-1], r_frame_room=r_room)
        assert again.floor_z_m == pytest.approx(first.floor_z_m, abs=1e-4)
        _accounted(node, sent)
        _diagnostics_match(rig)
        assert rig.diagnostics()['processed /camera/imu'] == str(node.processed['/camera/imu'])


def test_scene_flow_node_rejects_tiny_and_overlong_images() -> None:
    arrays = stereo_arrays()
    with ros_context() as (context, executor):
        overrides = [*FAST, Parameter('algorithm.stereo.num_disparities_px', value=16)]
        node = SceneFlowNode(context=context, namespace='/stereo', parameter_overrides=overrides)
        outputs = {'disparity': DisparityImage, 'flow': Image}
        rig = NodeRig(executor, node, '/stereo', STEREO_INPUTS, outputs)
        # Two consecutive 10x8 frames: too small for DIS flow, rejected before any output.
        tiny = {
            'left': [a[:8, :10].copy() for a in arrays['left']],
            'right': [a[:8, :10].copy() for a in arrays['right']],
            'left_camera': scaled_camera(arrays['left_camera'], 10, 8),
            'right_camera': scaled_camera(arrays['right_camera'], 10, 8),
        }
        rig.send(stereo_messages(tiny, 0, 1 * S))
        rig.send(stereo_messages(tiny, 1, 1 * S + S // 10))
        assert node.rejected['image_too_small'] == 2
        # Image data one byte longer than step x height.
        messages = stereo_messages(arrays, 0, 2 * S)
        messages['left/image_rect'].data = bytes(messages['left/image_rect'].data) + b'\x00'
        rig.send(messages)
        assert node.rejected['image_data_too_long'] == 1
        assert rig.received('disparity') == []
        # Good frames are still processed, with flow.
        rig.send(stereo_messages(arrays, 0, 3 * S))
        rig.send(stereo_messages(arrays, 1, 3 * S + S // 10))
        rig.wait_for('disparity', 2)
        rig.wait_for('flow', 1)
        _accounted(node, 5)
        _diagnostics_match(rig)
        assert rig.diagnostics()['processed stereo'] == '2'
        assert (
            disparity_msg_to_array(rig.received('disparity')[0]).disparity_px.shape
            == (arrays['left'][0].shape[:2])
        )


def test_cog_detector_far_and_byte_swapped_depth_stay_bounded() -> None:
    arrays = indoor_arrays()
    overrides = [*FAST, Parameter('categories', value=['bed'])]
    with ros_context() as (context, executor):
        node = CogDetectorNode(context=context, namespace='/camera', parameter_overrides=overrides)
        rig = NodeRig(executor, node, '/camera', INDOOR_INPUTS, {'cuboids': MarkerArray})
        rig.send(indoor_messages(arrays, 1 * S))
        rig.wait_for('cuboids', 1)
        # Clamped at detection.max_depth_m and subsampled to max_points in the core, so these
        # take a normal frame's time (the issue saw minutes and GBs before): wait_for's timeout.
        for k, depth_mm in enumerate(
            (np.full_like(arrays['depth_mm'], 65535), arrays['depth_mm'].byteswap())
        ):
            messages = indoor_messages(arrays, (2 + k) * S)
            header = messages['depth/image_raw'].header
            messages['depth/image_raw'] = array_to_image(depth_mm, '16UC1', header=header)
            rig.send(messages)
            rig.wait_for('cuboids', 2 + k)
        # mono8 colour and a bad quaternion are rejected with their reasons.
        messages = indoor_messages(arrays, 4 * S)
        header = messages['color/image_raw'].header
        messages['color/image_raw'] = array_to_image(
            arrays['rgb'][..., 0].copy(), 'mono8', header=header
        )
        messages['imu'] = _imu(arrays['imu'], 4 * S, (math.nan, 0.0, 0.0, 1.0))
        rig.send(messages)
        assert node.rejected['unsupported_encoding'] == 1
        assert node.rejected['imu_bad_quaternion'] == 1
        _accounted(node, 4 + 4)  # four RGB-D sets, four imus
        _diagnostics_match(rig)


class _Logger:
    def __init__(self) -> None:
        self.lines: list[str] = []

    def warning(self, text: str, **_: object) -> None:
        self.lines.append(text)


def test_drop_warnings_are_throttled_per_reason_with_the_number_suppressed() -> None:
    now = [100.0]
    with ros_context() as (context, _):
        node = LayoutNode(context=context, namespace='/camera')
        logger = _Logger()
        node.get_logger = lambda: logger
        node._drop_log = ReasonThrottle(5.0, clock=lambda: now[0])
        for _ in range(3):
            node.reject('image_data_too_long', 'detail a')
        node.reject('no_imu', 'detail b')  # its own clock: logged although 'a' just was
        now[0] += 5.0
        node.reject('image_data_too_long', 'detail c')
        node.reject('image_data_too_long', 'detail d')
        node.destroy_node()
    assert logger.lines == [
        'dropped input (image_data_too_long, 1 so far): detail a',
        'dropped input (no_imu, 1 so far): detail b',
        'dropped input (image_data_too_long, 4 so far; 2 more not logged in the last 5 s): '
        'detail c',
    ]
    assert node.rejected == {'image_data_too_long': 5, 'no_imu': 1}
