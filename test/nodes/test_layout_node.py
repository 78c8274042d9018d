"""layout_node over real DDS on converted SUN RGB-D frames: output equals the in-process core."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.node import Node
from rclpy.parameter import Parameter
from ros_harness import Collector, ros_context, spin_until
from sensor_msgs.msg import CameraInfo, Image
from visualization_msgs.msg import MarkerArray

from cog_ros.core.datasets.sunrgbd import (
    r_world_camera_from_r_tilt,
    read_sunrgbd_frame,
    zero_based_camera,
)
from cog_ros.core.gravity import r_world_camera_from_angles
from cog_ros.core.layout.room_box import estimate_room_box_from_depth
from cog_ros.nodes.bagio import read_raw_messages
from cog_ros.nodes.layout_node import LayoutNode
from cog_ros.nodes.replay import replay_bag
from cog_ros.tools.convert import convert_sunrgbd
from msg_adapters.camera_info import pinhole_to_camera_info
from msg_adapters.header import make_header
from msg_adapters.image import array_to_image
from msg_adapters.markers import marker_array_to_room

pytestmark = pytest.mark.ros
SUN = Path(__file__).resolve().parents[2].parent / 'shared' / 'data' / 'sunrgbd' / 'SUNRGBD'
FRAME = SUN / 'kv1' / 'b3dodata' / 'img_0063'


def test_replayed_room_equals_core(tmp_path: Path) -> None:
    bag, results = tmp_path / 'sun.mcap', tmp_path / 'out.mcap'
    convert_sunrgbd(SUN, bag, progress=False)
    report = replay_bag(bag, results, ['layout_node'], progress=False)
    assert report.rejected == {'layout_node': {}}
    rooms = [m.decode() for m in read_raw_messages(results, ['/camera/room'])]
    assert len(rooms) == 2
    frame = read_sunrgbd_frame(FRAME)
    r_world_camera = r_world_camera_from_r_tilt(frame.r_tilt)
    depth_m = np.where(frame.depth_mm > 0, frame.depth_mm / 1000.0, np.nan)
    core = estimate_room_box_from_depth(depth_m, zero_based_camera(frame.camera), r_world_camera)
    names = [m.decode().data for m in read_raw_messages(results, ['/dataset/frame'])]
    room = marker_array_to_room(
        rooms[names.index('kv1/b3dodata/img_0063')], r_frame_room=r_world_camera.T
    )
    np.testing.assert_allclose(room.floor_polygon_xy_m, core.layout.floor_polygon_xy_m, atol=1e-4)
    assert room.floor_z_m == pytest.approx(core.layout.floor_z_m, abs=1e-4)
    # The real floor of this frame is annotated at -1.20 m: the baseline finds it.
    assert room.floor_z_m == pytest.approx(frame.layout.floor_z_m, abs=0.1)


def test_missing_gravity_is_logged_counted_and_parameters_work() -> None:
    frame = read_sunrgbd_frame(FRAME)
    header = make_header(1_000_000_000, 'camera_color_optical_frame')
    depth = array_to_image(frame.depth_mm, '16UC1', header=header)
    info = pinhole_to_camera_info(zero_based_camera(frame.camera), header=header)
    with ros_context() as (context, executor):
        node = LayoutNode(context=context, namespace='/camera')
        fixed = LayoutNode(
            context=context,
            namespace='/fixed',
            parameter_overrides=[
                Parameter('gravity.use_imu', value=False),
                Parameter('gravity.camera_pitch_deg', value=11.5),
            ],
        )
        tester = Node('tester', context=context)
        pubs = [
            tester.create_publisher(t, f'{ns}/{name}', 10)
            for ns in ('/camera', '/fixed')
            for t, name in ((Image, 'depth/image_raw'), (CameraInfo, 'depth/camera_info'))
        ]
        out = Collector(tester, {'/camera/room': MarkerArray, '/fixed/room': MarkerArray})
        for n in (node, fixed, tester):
            executor.add_node(n)
        assert spin_until(executor, lambda: all(p.get_subscription_count() for p in pubs))
        assert spin_until(
            executor,
            lambda: all(
                p.get_subscription_count()
                for p in (*node.output_publishers, *fixed.output_publishers)
            ),
        )
        for pub, msg in zip(pubs, (depth, info, depth, info)):
            pub.publish(msg)
        assert spin_until(executor, lambda: len(out.messages['/fixed/room']) == 1)
        assert spin_until(executor, lambda: node.rejected['no_imu'] == 1)
        assert out.messages['/camera/room'] == []
        r_world_camera = r_world_camera_from_angles(11.5, 0.0)
        room = marker_array_to_room(out.messages['/fixed/room'][0], r_frame_room=r_world_camera.T)
        depth_m = np.where(frame.depth_mm > 0, frame.depth_mm / 1000.0, np.nan)
        core = estimate_room_box_from_depth(
            depth_m, zero_based_camera(frame.camera), r_world_camera
        )
        assert room.floor_z_m == pytest.approx(core.layout.floor_z_m, abs=1e-4)


def test_diagnostics_report_dropped_inputs() -> None:
    frame = read_sunrgbd_frame(FRAME)
    header = make_header(1_000_000_000, 'camera_color_optical_frame')
    with ros_context() as (context, executor):
        node = LayoutNode(
            context=context,
            namespace='/camera',
            parameter_overrides=[Parameter('diagnostics.period_s', value=0.1)],
        )
        tester = Node('tester', context=context)
        depth_pub = tester.create_publisher(Image, '/camera/depth/image_raw', 10)
        info_pub = tester.create_publisher(CameraInfo, '/camera/depth/camera_info', 10)
        out = Collector(tester, {'/diagnostics': DiagnosticArray})
        executor.add_node(node)
        executor.add_node(tester)
        assert spin_until(
            executor,
            lambda: depth_pub.get_subscription_count() and info_pub.get_subscription_count(),
        )
        depth_pub.publish(array_to_image(frame.depth_mm, '16UC1', header=header))
        info_pub.publish(pinhole_to_camera_info(zero_based_camera(frame.camera), header=header))

        def warned() -> bool:
            return any(
                s.level == DiagnosticStatus.WARN
                for m in out.messages['/diagnostics']
                for s in m.status
            )

        assert spin_until(executor, warned)
        status = next(
            s
            for m in out.messages['/diagnostics']
            for s in m.status
            if s.level == DiagnosticStatus.WARN
        )
        assert status.name == '/camera/layout_node'
        values = {v.key: v.value for v in status.values}
        assert values['dropped no_imu'] == '1'
        assert values['handled /camera/depth/image_raw'] == '1'
        # The next report, with nothing new dropped, is OK again.
        count = len(out.messages['/diagnostics'])
        assert spin_until(executor, lambda: len(out.messages['/diagnostics']) > count + 1)
        assert out.messages['/diagnostics'][-1].status[0].level == DiagnosticStatus.OK
