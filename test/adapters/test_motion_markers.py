"""Object motions as RViz markers, and the segmentation / travel helpers behind them."""

from __future__ import annotations

import numpy as np
import pytest
from visualization_msgs.msg import Marker

from cog_ros.core.errors import InputError
from cog_ros.core.scene_flow.ego_motion import EgoMotion
from cog_ros.core.scene_flow.object_motion import (
    ObjectMotion,
    object_travel,
    segmentation_image,
)
from msg_adapters.header import make_header
from msg_adapters.motion_markers import object_motions_to_marker_array


def _object(mask: np.ndarray, t: tuple[float, float, float], instance_id: int = 1) -> ObjectMotion:
    centre = np.array([1.0, 0.5, 12.0])
    return ObjectMotion(np.eye(3), np.array(t), mask, 10, 10, centre, instance_id)


def test_arrows_and_speeds() -> None:
    msg = object_motions_to_marker_array(
        [np.zeros(3)], [np.array([0.0, 0.0, 1.5])], 0.1, header=make_header(5, 'cam')
    )
    delete, arrow, label = msg.markers
    assert delete.action == Marker.DELETEALL and arrow.type == Marker.ARROW
    assert [(p.x, p.y, p.z) for p in arrow.points] == [(0, 0, 0), (0, 0, 1.5)]
    assert label.text == 'object 0  15.0 m/s' and arrow.header.frame_id == 'cam'
    with pytest.raises(InputError, match='dt_s'):
        object_motions_to_marker_array([], [], 0.0, header=make_header(5, 'cam'))


def test_a_static_object_does_not_travel_and_segments_are_numbered() -> None:
    ego = EgoMotion(np.eye(3), np.array([0.0, 0.0, -1.0]), 1, 1)
    mask = np.zeros((4, 5), dtype=bool)
    mask[1:3, 1:3] = True
    static = _object(mask, (0.0, 0.0, -1.0))  # moves with the background
    np.testing.assert_allclose(object_travel(static, ego), static.centre_m)
    moving = _object(np.roll(mask, 2, axis=1), (0.0, 0.0, 0.5), 2)  # 1.5 m further than static
    np.testing.assert_allclose(object_travel(moving, ego) - moving.centre_m, [0.0, 0.0, 1.5])
    ids = segmentation_image([static, moving], mask.shape)
    assert ids.dtype == np.uint16 and ids[1, 1] == 1 and ids[1, 3] == 2 and ids[0, 0] == 0
