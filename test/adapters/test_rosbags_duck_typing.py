"""The read side works on rosbags-deserialized messages exactly as on rclpy messages."""

from __future__ import annotations

import numpy as np
import pytest
from rclpy.serialization import serialize_message
from rosbags.typesys import Stores, get_typestore
from sensor_msgs.msg import Image, RegionOfInterest

from cog_ros.core.camera import PinholeCamera, StereoCamera
from cog_ros.core.scene3d import Cuboid, RoomLayout
from msg_adapters.camera_info import camera_info_to_pinhole, pinhole_to_camera_info
from msg_adapters.disparity import disparity_msg_to_array, disparity_to_msg
from msg_adapters.flow import flow_to_image, image_to_flow
from msg_adapters.header import header_stamp_ns
from msg_adapters.image import ENCODINGS, array_to_image, depth_image_to_metres, image_to_array
from msg_adapters.markers import (
    cuboids_to_marker_array,
    marker_array_to_cuboids,
    marker_array_to_room,
    room_to_marker_array,
)

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)


def through_rosbags(msg, msgtype: str):
    return TYPESTORE.deserialize_cdr(serialize_message(msg), msgtype)


@pytest.mark.parametrize(
    'encoding', ['rgb8', 'bgr8', 'mono8', 'mono16', '16UC1', '32FC1', '32FC2']
)
def test_image_from_rosbags_matches_rclpy(encoding):
    enc = ENCODINGS[encoding]
    rng = np.random.default_rng(len(encoding))
    pixels = (rng.random(enc.array_shape(4, 6)) * 200).astype(enc.dtype)
    msg = array_to_image(pixels, encoding, frame_id='cam', stamp_ns=3_000_000_004)
    bag_msg = through_rosbags(msg, 'sensor_msgs/msg/Image')
    assert isinstance(bag_msg.data, np.ndarray)
    out = image_to_array(bag_msg)
    np.testing.assert_array_equal(out, image_to_array(msg))
    assert not out.flags.writeable
    assert np.shares_memory(out, bag_msg.data)
    assert header_stamp_ns(bag_msg) == header_stamp_ns(msg)


def test_padded_big_endian_image_from_rosbags():
    pixels = np.arange(15, dtype=np.uint16).reshape(3, 5) * 1000
    msg = Image(height=3, width=5, encoding='16UC1', is_bigendian=1, step=12)
    msg.data = b''.join(row.astype('>u2').tobytes() + b'\x01\x02' for row in pixels)
    bag_msg = through_rosbags(msg, 'sensor_msgs/msg/Image')
    np.testing.assert_array_equal(image_to_array(bag_msg), pixels)
    np.testing.assert_allclose(
        depth_image_to_metres(bag_msg), np.where(pixels > 0, pixels / 1000, np.nan)
    )


def test_flow_from_rosbags():
    flow = np.random.default_rng(0).normal(size=(3, 4, 2)).astype(np.float32)
    bag_msg = through_rosbags(flow_to_image(flow), 'sensor_msgs/msg/Image')
    np.testing.assert_array_equal(image_to_flow(bag_msg), flow)


def test_camera_info_from_rosbags_with_binning_and_roi():
    k = np.array([[500.0, 0, 320], [0, 500, 240], [0, 0, 1]])
    msg = pinhole_to_camera_info(PinholeCamera.from_intrinsics(k, 640, 480), frame_id='cam')
    msg.binning_x = msg.binning_y = 2
    msg.roi = RegionOfInterest(x_offset=40, y_offset=20, width=400, height=300)
    a = camera_info_to_pinhole(msg)
    b = camera_info_to_pinhole(through_rosbags(msg, 'sensor_msgs/msg/CameraInfo'))
    assert (b.width_px, b.height_px) == (a.width_px, a.height_px) == (200, 150)
    np.testing.assert_array_equal(b.k, a.k)
    np.testing.assert_array_equal(b.p, a.p)


def test_disparity_from_rosbags():
    stereo = StereoCamera.from_focal_baseline(400.0, 0.1, 3.5, 2.5, 8, 6)
    disparity = np.full((6, 8), 12.5, np.float32)
    disparity[0] = np.nan
    msg = disparity_to_msg(disparity, stereo, min_disparity_px=0.0, max_disparity_px=32.0)
    data = disparity_msg_to_array(through_rosbags(msg, 'stereo_msgs/msg/DisparityImage'))
    np.testing.assert_array_equal(data.disparity_px, disparity)
    assert data.valid_window == (0, 1, 8, 5)
    assert data.focal_px == pytest.approx(400.0) and data.baseline_m == pytest.approx(0.1)


def test_markers_from_rosbags():
    cuboids = [
        Cuboid('chair', [1, 2, 0.4], [0.5, 0.6, 0.8], 2.5, score=0.87),
        Cuboid('table', [0, 3, 0.3], [1.2, 0.8, 0.6], -0.4, score=0.5),
    ]
    msg = cuboids_to_marker_array(cuboids, frame_id='upright')
    back = marker_array_to_cuboids(through_rosbags(msg, 'visualization_msgs/msg/MarkerArray'))
    assert [(c.category, c.score) for c in back] == [('chair', 0.87), ('table', 0.5)]
    for a, b in zip(cuboids, back):
        np.testing.assert_allclose(b.corners(), a.corners(), atol=1e-6)
    room = RoomLayout(np.array([[-2, 0.5], [2, 0.5], [2, 6], [-2, 6]]), -1.2, 1.5)
    bag_room = through_rosbags(
        room_to_marker_array(room, frame_id='upright'), 'visualization_msgs/msg/MarkerArray'
    )
    np.testing.assert_allclose(
        marker_array_to_room(bag_room).floor_polygon_xy_m, room.floor_polygon_xy_m
    )
