"""Conversions between ROS messages and the numpy / value types of ``cog_ros.core``.

Read-side functions are duck-typed on message field names, so they accept rclpy messages and
rosbags-deserialized dataclasses alike; build-side functions return real rclpy message
classes. This package imports message packages but never ``rclpy``. Float maps use NaN for
invalid pixels; stamps are int nanoseconds.
"""

from __future__ import annotations

from msg_adapters.camera_info import (
    camera_info_to_pinhole,
    camera_infos_to_stereo,
    pinhole_to_camera_info,
)
from msg_adapters.disparity import DisparityData, disparity_msg_to_array, disparity_to_msg
from msg_adapters.errors import (
    AdapterError,
    MessageContentError,
    MessageSizeError,
    UnsupportedEncodingError,
    reason_of,
)
from msg_adapters.flow import flow_color_image, flow_to_color, flow_to_image, image_to_flow
from msg_adapters.header import (
    header_stamp_ns,
    make_header,
    ns_to_stamp,
    resolve_header,
    stamp_to_ns,
)
from msg_adapters.image import (
    DEPTH_ENCODINGS,
    ENCODINGS,
    SUPPORTED_ENCODINGS,
    ImageEncoding,
    array_to_image,
    depth_image_to_metres,
    image_to_array,
    lookup_encoding,
    metres_to_depth_image,
)
from msg_adapters.markers import (
    category_colour,
    cuboids_to_marker_array,
    marker_array_to_cuboids,
    marker_array_to_room,
    room_to_marker_array,
)
from msg_adapters.sync import ApproximateTimeSynchronizer, DropReason, TimeSynchronizer

__all__ = [
    'DEPTH_ENCODINGS',
    'ENCODINGS',
    'SUPPORTED_ENCODINGS',
    'AdapterError',
    'ApproximateTimeSynchronizer',
    'DisparityData',
    'DropReason',
    'ImageEncoding',
    'MessageContentError',
    'MessageSizeError',
    'TimeSynchronizer',
    'UnsupportedEncodingError',
    'array_to_image',
    'camera_info_to_pinhole',
    'camera_infos_to_stereo',
    'category_colour',
    'cuboids_to_marker_array',
    'depth_image_to_metres',
    'disparity_msg_to_array',
    'disparity_to_msg',
    'flow_color_image',
    'flow_to_color',
    'flow_to_image',
    'header_stamp_ns',
    'image_to_array',
    'image_to_flow',
    'lookup_encoding',
    'make_header',
    'marker_array_to_cuboids',
    'marker_array_to_room',
    'metres_to_depth_image',
    'ns_to_stamp',
    'pinhole_to_camera_info',
    'reason_of',
    'resolve_header',
    'room_to_marker_array',
    'stamp_to_ns',
]
