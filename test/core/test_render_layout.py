"""Layout pictures: the room's edges land where the camera sees them; panel sizes."""

from __future__ import annotations

import numpy as np

from cog_ros.core.camera import PinholeCamera
from cog_ros.core.gravity import LEVEL_FROM_OPTICAL
from cog_ros.core.render_layout import image_with_rooms, layout_panel, room_edges
from cog_ros.core.scene3d import RoomLayout

ROOM = RoomLayout(np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 3.0], [-1.0, 3.0]]), -1.0, 1.5)


def _camera() -> PinholeCamera:
    k = np.array([[100.0, 0.0, 79.5], [0.0, 100.0, 59.5], [0, 0, 1]])
    return PinholeCamera.from_intrinsics(k, 160, 120)


def test_room_edges_are_floor_ceiling_and_verticals() -> None:
    start, end = room_edges(ROOM)
    assert start.shape == end.shape == (12, 3)
    assert np.all(start[:4, 2] == -1.0) and np.all(end[:4, 2] == -1.0)  # floor
    assert np.all(start[4:8, 2] == 1.5) and np.all(end[4:8, 2] == 1.5)  # ceiling
    np.testing.assert_array_equal(start[8:, :2], end[8:, :2])  # verticals
    np.testing.assert_array_equal(start[8:, 2], -1.0)


def test_front_corners_are_drawn_where_they_project() -> None:
    camera = _camera()
    rgb = np.zeros((120, 160, 3), np.uint8)
    drawn = image_with_rooms(rgb, camera, LEVEL_FROM_OPTICAL, room=ROOM)
    # Row 50 crosses only the two vertical edges in front, at x = -+1 m, 3 m ahead:
    # u = 79.5 -+ 100 / 3 (the edges behind the camera are cut off, floor/ceiling edges are
    # below row 92 / above row 10).
    lit = np.flatnonzero(drawn[50].max(axis=1) > 60)
    assert len(lit) > 0
    assert np.all(np.minimum(np.abs(lit - 46.2), np.abs(lit - 112.8)) <= 3)
    assert (np.abs(lit - 46.2) <= 3).any() and (np.abs(lit - 112.8) <= 3).any()
    assert not drawn[30:90, 60:100].any()  # nothing drawn inside the front wall


def test_panel_size_and_points_change_the_view() -> None:
    camera = _camera()
    rgb = np.full((120, 160, 3), 90, np.uint8)
    points = np.column_stack([np.linspace(-1, 1, 50), np.full(50, 2.9), np.zeros(50)])
    panel = layout_panel(rgb, points, camera, LEVEL_FROM_OPTICAL, room=ROOM, room_truth=ROOM)
    assert panel.shape == (480, 640 + 480, 3) and panel.dtype == np.uint8
    empty = layout_panel(rgb, points[:0], camera, LEVEL_FROM_OPTICAL, room=ROOM, room_truth=ROOM)
    assert (panel != empty).any()
