"""``layout_node``: a Manhattan room box from a depth camera and gravity.

Subscribes (relative, remappable; sensor-data QoS): ``depth/image_raw`` (REP 118: 16UC1 mm or
32FC1 m) and ``depth/camera_info`` (synchronized), and ``imu`` (sensor_msgs/Imu; its
orientation, camera frame -> a z-up world frame, gives gravity; the latest one within
``gravity.max_imu_age_s`` is used). With ``gravity.use_imu: false`` gravity comes from
``gravity.camera_pitch_deg`` / ``gravity.camera_roll_deg`` instead.

Publishes ``room`` (visualization_msgs/MarkerArray, ns ``room``: DELETEALL, LINE_LIST wireframe,
translucent floor) and ``room_floor`` (geometry_msgs/PolygonStamped: the floor corners at floor
height), both in the depth image's frame, so RViz needs no extra transform.

``method`` picks the estimator (:mod:`cog_ros.core.layout.estimate`): ``manhattan`` (default;
the learned Manhattan-voxel S-SVM, ``model_file``, by default the packaged
``models/layout_manhattan``), ``heuristic`` (floor / ceiling quantiles, best-supported Manhattan
orientation; ``room.*``) or ``planefit`` (floor, ceiling and wall planes; ``planefit.*``). With
``detections.use`` it also subscribes ``cuboids`` (visualization_msgs/MarkerArray, what
``cog_detector`` publishes): a second-stage model (``cog-ros train layout --context``, e.g.
``models/layout_context``) then takes the latest boxes stamped within ``detections.max_age_s``
of the depth frame as context (thesis §3.5.2), and runs its first stage without them.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from geometry_msgs.msg import PolygonStamped
from sensor_msgs.msg import CameraInfo, Image, Imu
from visualization_msgs.msg import MarkerArray

from cog_ros.core.layout.estimate import estimate_layout
from cog_ros.core.layout.node_params import LayoutNodeParams
from cog_ros.core.scene3d import Cuboid
from cog_ros.nodes.console import run_node
from cog_ros.nodes.framework import CogNode
from cog_ros.nodes.gravity import GravityTracker
from cog_ros.nodes.layout_estimator import layout_estimator
from msg_adapters.camera_info import camera_info_to_pinhole
from msg_adapters.errors import MessageContentError
from msg_adapters.header import header_stamp_ns
from msg_adapters.image import depth_image_to_metres
from msg_adapters.markers import marker_array_to_cuboids, room_to_marker_array
from msg_adapters.polygon import floor_to_polygon_stamped

NODE_NAME = 'layout_node'
REPLAY_NAMESPACE = '/camera'


class LayoutNode(CogNode):
    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, LayoutNodeParams, **kwargs)
        params: LayoutNodeParams = self.params
        self._gravity = GravityTracker(params.gravity)
        self._estimator = layout_estimator(params)
        self._pub_room = self.advertise(MarkerArray, 'room')
        self._pub_floor = self.advertise(PolygonStamped, 'room_floor')
        self.subscribe_synchronized(
            params.sync,
            [(Image, 'depth/image_raw'), (CameraInfo, 'depth/camera_info')],
            self._on_depth,
            name='depth',
        )
        if params.gravity.use_imu:
            self.subscribe(
                Imu, 'imu', self._gravity.on_imu, self.input_qos(params.sync), processed='imu'
            )
        self._detections: tuple[int, MarkerArray] | None = None  # replaced whole: no lock
        if params.detections.use:
            self.subscribe(
                MarkerArray, 'cuboids', self._on_detections, self.input_qos(params.sync),
                processed='cuboids',
            )  # fmt: skip

    def _on_detections(self, msg: MarkerArray) -> None:
        if msg.markers:
            self._detections = (header_stamp_ns(msg.markers[0]), msg)

    def _detected_boxes(self, stamp_ns: int, r_world_camera: np.ndarray) -> list[Cuboid] | None:
        """The latest detected boxes (upright frame) stamped within ``detections.max_age_s``
        of ``stamp_ns``, or None (no context: a second-stage model runs its first stage)."""
        params: LayoutNodeParams = self.params
        latest = self._detections
        if latest is None or abs(latest[0] - stamp_ns) > params.detections.max_age_s * 1e9:
            return None
        return marker_array_to_cuboids(latest[1], r_frame_box=r_world_camera.T)

    def _on_depth(self, depth_msg: Image, info: CameraInfo) -> None:
        params: LayoutNodeParams = self.params
        camera = camera_info_to_pinhole(info)
        depth_m = depth_image_to_metres(depth_msg)
        if depth_m.shape != (camera.height_px, camera.width_px):
            raise MessageContentError(
                f'depth image is {depth_m.shape[1]}x{depth_m.shape[0]} but '
                f'camera_info says {camera.width_px}x{camera.height_px}',
                reason='image_size_mismatch',
            )
        valid = int(np.count_nonzero(np.isfinite(depth_m)))
        if valid == 0:
            raise MessageContentError(
                f'depth image {depth_m.shape[1]}x{depth_m.shape[0]} ({depth_msg.encoding}) has '
                'no valid pixel (all 0 / NaN / inf / <= 0)',
                reason='depth_no_valid_pixels',
            )
        if valid < params.room.min_points:
            raise MessageContentError(
                f'depth image has {valid} valid pixels < room.min_points {params.room.min_points}',
                reason='depth_too_few_points',
            )
        stamp_ns = header_stamp_ns(depth_msg)
        r_world_camera = self._gravity.r_world_camera(stamp_ns)
        objects = self._detected_boxes(stamp_ns, r_world_camera) if params.detections.use else None
        result = estimate_layout(depth_m, camera, r_world_camera, self._estimator, objects)
        if result.layout is None:
            raise MessageContentError(f'no room box: {result.reason}', reason='no_room_box')
        header, r_frame_room = depth_msg.header, r_world_camera.T
        self._pub_room.publish(
            room_to_marker_array(result.layout, header=header, r_frame_room=r_frame_room)
        )
        self._pub_floor.publish(
            floor_to_polygon_stamped(result.layout, header=header, r_frame_room=r_frame_room)
        )


def main(args: list[str] | None = None) -> None:
    run_node(LayoutNode, NODE_NAME, args)
