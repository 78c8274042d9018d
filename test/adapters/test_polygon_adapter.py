"""Room floor <-> geometry_msgs/PolygonStamped."""

from __future__ import annotations

import numpy as np
import pytest

from cog_ros.core.errors import InputError
from cog_ros.core.gravity import LEVEL_FROM_OPTICAL
from cog_ros.core.scene3d import RoomLayout
from msg_adapters.errors import MessageContentError
from msg_adapters.header import make_header
from msg_adapters.polygon import floor_to_polygon_stamped, polygon_stamped_to_floor

ROOM = RoomLayout(np.array([[-1.5, 0.0], [2.0, 0.0], [2.0, 4.0], [-1.5, 4.0]]), -1.2, 1.4)


def test_round_trip_in_the_optical_frame() -> None:
    header = make_header(7_000_000_123, 'camera_color_optical_frame')
    msg = floor_to_polygon_stamped(ROOM, header=header, r_frame_room=LEVEL_FROM_OPTICAL.T)
    assert msg.header == header and len(msg.polygon.points) == 4
    # Upright (x right, y forward, z up) -> optical (x right, y down, z forward).
    first = msg.polygon.points[0]
    assert (first.x, first.y, first.z) == pytest.approx((-1.5, 1.2, 0.0), abs=1e-6)
    corners, floor_z = polygon_stamped_to_floor(msg, r_frame_room=LEVEL_FROM_OPTICAL.T)
    np.testing.assert_allclose(corners, ROOM.floor_polygon_xy_m, atol=1e-6)
    assert floor_z == pytest.approx(-1.2, abs=1e-6)


def test_bad_inputs_are_named() -> None:
    with pytest.raises(InputError, match='frame_id'):
        floor_to_polygon_stamped(ROOM)
    msg = floor_to_polygon_stamped(ROOM, frame_id='map')
    msg.polygon.points[1].z = 0.5
    with pytest.raises(MessageContentError, match='one height'):
        polygon_stamped_to_floor(msg)
    msg.polygon.points = msg.polygon.points[:2]
    with pytest.raises(MessageContentError, match='>= 3 points'):
        polygon_stamped_to_floor(msg)
