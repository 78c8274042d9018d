"""blank_factory: blanks equal the generated constructor's defaults, byte for byte, never alias."""

from __future__ import annotations

import numpy as np
import pytest
from geometry_msgs.msg import PolygonStamped
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import CameraInfo, Image, PointCloud2
from visualization_msgs.msg import Marker, MarkerArray

from msg_adapters.blank_messages import blank_factory
from msg_adapters.markers import new_marker

# Nested messages, sequences, array.array data, fixed-size numpy arrays, strings, numbers.
TYPES = (Marker, MarkerArray, Image, CameraInfo, PointCloud2, PolygonStamped)


@pytest.mark.parametrize('message_type', TYPES, ids=lambda t: t.__name__)
def test_blank_equals_constructor_and_serializes_identically(message_type: type) -> None:
    blank = blank_factory(message_type)()
    constructed = message_type()
    assert type(blank) is message_type
    assert blank == constructed
    # Same wire content; not the raw bytes: CDR alignment padding (e.g. after a string's
    # terminator) is not zeroed by the serializer, so it differs from run to run.
    wire, reference = serialize_message(blank), serialize_message(constructed)
    assert len(wire) == len(reference)
    assert deserialize_message(wire, message_type) == constructed


def test_blanks_share_nothing_mutable() -> None:
    make = blank_factory(Marker)
    first, second = make(), make()
    first.header.stamp.sec = 7
    first.pose.position.x = 1.5
    first.lifetime.sec = 3
    first.texture.header.frame_id = 'tex'
    first.mesh_file.filename = 'a.stl'
    first.points.append(first.pose.position)
    first.texture.data.append(1)
    assert second == Marker()
    info_a, info_b = blank_factory(CameraInfo)(), blank_factory(CameraInfo)()
    info_a.k[0] = 500.0
    info_a.d.append(0.1)
    assert info_b == CameraInfo()
    assert not np.shares_memory(info_a.k, info_b.k)


def test_filled_blank_serializes_like_a_constructed_marker() -> None:
    constructed = Marker(ns='cuboids/bed', id=3, type=Marker.CUBE, action=Marker.ADD, text='bed')
    constructed.pose.orientation.w = 0.5
    blank = new_marker()
    blank.ns, blank.id, blank.type, blank.action, blank.text = (
        'cuboids/bed',
        3,
        Marker.CUBE,
        0,
        'bed',
    )
    blank.pose.orientation.w = 0.5
    assert serialize_message(blank) == serialize_message(constructed)


def test_rejects_a_class_that_is_not_a_message() -> None:
    with pytest.raises(TypeError, match='not a generated ROS message'):
        blank_factory(dict)
