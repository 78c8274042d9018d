"""layout_node over real DDS on converted SUN RGB-D frames: output equals the in-process core."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PolygonStamped
from node_inputs import INDOOR_INPUTS, NodeRig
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
from cog_ros.core.errors import DatasetError, InputError
from cog_ros.core.gravity import r_world_camera_from_angles
from cog_ros.core.layout.estimate import estimate_layout
from cog_ros.core.layout.learned import LayoutModel, layout_feature_dim
from cog_ros.core.layout.manhattan_voxels import ManhattanVoxelParams
from cog_ros.core.layout.model_io import load_layout_model, save_layout_model
from cog_ros.core.layout.object_layout import object_feature_dim
from cog_ros.core.metrics.sunrgbd import SUNRGBD_10_CLASSES
from cog_ros.nodes.bagio import read_raw_messages
from cog_ros.nodes.layout_node import LayoutNode, layout_estimator
from cog_ros.nodes.replay import replay_bag
from cog_ros.tools.convert import convert_sunrgbd
from cog_ros.tools.eval_layout import eval_layout_command, node_layout_params
from cog_ros.tools.eval_layout_results import eval_layout_results
from msg_adapters.camera_info import pinhole_to_camera_info
from msg_adapters.header import make_header
from msg_adapters.image import array_to_image
from msg_adapters.markers import (
    cuboids_to_marker_array,
    marker_array_to_cuboids,
    marker_array_to_room,
)
from msg_adapters.polygon import polygon_stamped_to_floor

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
    default = layout_estimator(node_layout_params())  # the packaged config's method: manhattan
    assert isinstance(default, LayoutModel)
    core = estimate_layout(depth_m, zero_based_camera(frame.camera), r_world_camera, default)
    names = [m.decode().data for m in read_raw_messages(results, ['/dataset/frame'])]
    room = marker_array_to_room(
        rooms[names.index('kv1/b3dodata/img_0063')], r_frame_room=r_world_camera.T
    )
    np.testing.assert_allclose(room.floor_polygon_xy_m, core.layout.floor_polygon_xy_m, atol=1e-4)
    assert room.floor_z_m == pytest.approx(core.layout.floor_z_m, abs=1e-4)
    # The same floor as a PolygonStamped, in the same frame and stamp.
    floors = [m.decode() for m in read_raw_messages(results, ['/camera/room_floor'])]
    assert len(floors) == 2
    floor = floors[names.index('kv1/b3dodata/img_0063')]
    assert floor.header == rooms[names.index('kv1/b3dodata/img_0063')].markers[0].header
    corners, floor_z = polygon_stamped_to_floor(floor, r_frame_room=r_world_camera.T)
    np.testing.assert_allclose(corners, core.layout.floor_polygon_xy_m, atol=1e-4)
    assert floor_z == pytest.approx(core.layout.floor_z_m, abs=1e-4)
    # The real floor of this frame is annotated at -1.20 m: the default method finds it.
    assert room.floor_z_m == pytest.approx(frame.layout.floor_z_m, abs=0.1)
    # Scoring what the node published gives the in-process evaluation's numbers.
    published = eval_layout_results(results)
    in_process = eval_layout_command(SUN)
    assert published['skipped_unannotated'] == ['kv2/align_kv2/2014-12-18_11-31-54_260595134347']
    assert [f['frame'] for f in published['frames']] == ['kv1/b3dodata/img_0063']
    for metric in ('free_space_iou', 'room_iou_3d', 'floor_iou_2d'):
        assert published[metric] == pytest.approx(in_process[metric], abs=0.01), metric
    assert published['seconds_per_frame'] > 0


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
        out = Collector(
            tester,
            {
                f'/{ns}/{topic}': kind
                for ns in ('camera', 'fixed')
                for topic, kind in (('room', MarkerArray), ('room_floor', PolygonStamped))
            },
        )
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
        core = estimate_layout(
            depth_m, zero_based_camera(frame.camera), r_world_camera, layout_estimator(node.params)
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


@pytest.mark.parametrize('method', ['heuristic', 'planefit', 'manhattan', 'packaged manhattan'])
def test_each_method_publishes_what_its_core_computes(method: str, tmp_path: Path) -> None:
    frame = read_sunrgbd_frame(FRAME)
    header = make_header(1_000_000_000, 'camera_color_optical_frame')
    camera = zero_based_camera(frame.camera)
    r_world_camera = r_world_camera_from_angles(11.5, 0.0)
    overrides = [
        Parameter('method', value=method.split()[-1]),
        Parameter('gravity.use_imu', value=False),
        Parameter('gravity.camera_pitch_deg', value=11.5),
    ]
    if method == 'manhattan':  # any weights: this checks the wiring, not the model
        weights = np.random.default_rng(5).normal(size=layout_feature_dim(ManhattanVoxelParams()))
        save_layout_model(tmp_path / 'layout', LayoutModel(weights))
        overrides.append(Parameter('model_file', value=str(tmp_path / 'layout.npz')))
    with ros_context() as (context, executor):
        node = LayoutNode(context=context, namespace='/camera', parameter_overrides=overrides)
        rig = NodeRig(executor, node, '/camera', INDOOR_INPUTS, {'room_floor': PolygonStamped})
        rig.send({
            'depth/image_raw': array_to_image(frame.depth_mm, '16UC1', header=header),
            'depth/camera_info': pinhole_to_camera_info(camera, header=header),
        })  # fmt: skip
        rig.wait_for('room_floor', 1)
        corners, floor_z = polygon_stamped_to_floor(
            rig.received('room_floor')[0], r_frame_room=r_world_camera.T
        )
    depth_m = np.where(frame.depth_mm > 0, frame.depth_mm / 1000.0, np.nan)
    estimator = layout_estimator(node.params)
    if method == 'packaged manhattan':  # model_file '' = the model in models/
        packaged = load_layout_model(
            Path(__file__).resolve().parents[2] / 'models' / 'layout_manhattan'
        )
        assert np.array_equal(estimator.w, packaged.w)
    core = estimate_layout(depth_m, camera, r_world_camera, estimator)
    np.testing.assert_allclose(corners, core.layout.floor_polygon_xy_m, atol=1e-4)
    assert floor_z == pytest.approx(core.layout.floor_z_m, abs=1e-4)


def test_bad_method_or_model_is_named(tmp_path: Path) -> None:
    with ros_context() as (context, _):
        with pytest.raises(InputError, match='method: expected one of heuristic, planefit'):
            LayoutNode(context=context, parameter_overrides=[Parameter('method', value='cnn')])
        missing = str(tmp_path / 'nope.npz')
        with pytest.raises(DatasetError, match='nope'):
            LayoutNode(
                context=context,
                parameter_overrides=[
                    Parameter('method', value='manhattan'),
                    Parameter('model_file', value=missing),
                ],
            )


def test_a_second_stage_model_takes_cog_detectors_boxes_as_context(tmp_path: Path) -> None:
    """detections.use: the latest cuboids MarkerArray (as cog_detector publishes it) is the
    context of a second-stage model; the room equals the core's with those boxes, and differs
    from its first stage without them."""
    frame = read_sunrgbd_frame(FRAME)
    camera = zero_based_camera(frame.camera)
    r_world_camera = r_world_camera_from_angles(11.5, 0.0)
    first = load_layout_model(Path(__file__).resolve().parents[2] / 'models' / 'layout_manhattan')
    extra = object_feature_dim(SUNRGBD_10_CLASSES)
    w_objects = np.random.default_rng(9).normal(scale=5.0, size=extra)
    model = LayoutModel(
        np.r_[first.w, w_objects], context_categories=SUNRGBD_10_CLASSES, first_w=first.w
    )
    save_layout_model(tmp_path / 'second', model)
    boxes = [replace(b, score=0.9) for b in frame.objects]  # as if detected
    overrides = [
        Parameter('method', value='manhattan'),
        Parameter('model_file', value=str(tmp_path / 'second.npz')),
        Parameter('detections.use', value=True),
        Parameter('gravity.use_imu', value=False),
        Parameter('gravity.camera_pitch_deg', value=11.5),
    ]
    header = make_header(1_000_000_000, 'camera_color_optical_frame')
    detections = cuboids_to_marker_array(boxes, header=header, r_frame_box=r_world_camera.T)
    inputs = {**INDOOR_INPUTS, 'cuboids': MarkerArray}
    with ros_context() as (context, executor):
        node = LayoutNode(context=context, namespace='/camera', parameter_overrides=overrides)
        rig = NodeRig(executor, node, '/camera', inputs, {'room_floor': PolygonStamped})
        assert '/camera/cuboids' in node.input_topics
        rig.send({
            'cuboids': detections,
            'depth/image_raw': array_to_image(frame.depth_mm, '16UC1', header=header),
            'depth/camera_info': pinhole_to_camera_info(camera, header=header),
        })  # fmt: skip
        rig.wait_for('room_floor', 1)
        corners, _ = polygon_stamped_to_floor(
            rig.received('room_floor')[0], r_frame_room=r_world_camera.T
        )
    depth_m = np.where(frame.depth_mm > 0, frame.depth_mm / 1000.0, np.nan)
    read_back = marker_array_to_cuboids(detections, r_frame_box=r_world_camera.T)
    core = estimate_layout(depth_m, camera, r_world_camera, model, read_back)
    alone = estimate_layout(depth_m, camera, r_world_camera, model)
    np.testing.assert_allclose(corners, core.layout.floor_polygon_xy_m, atol=1e-4)
    assert not np.allclose(corners, alone.layout.floor_polygon_xy_m, atol=1e-2)
