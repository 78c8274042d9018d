"""Pictures of room layouts: the room's edges projected into the colour image, and a top-down
view of the depth points with the estimated (blue) and annotated (grey, dashed) floor plans.

Rooms are :class:`~cog_ros.core.scene3d.RoomLayout` in the upright frame; cameras, rotations
and colours as in :mod:`cog_ros.core.render_detection`, whose drawing helpers this reuses.
"""

from __future__ import annotations

import numpy as np

from cog_ros.core.camera import PinholeCamera
from cog_ros.core.render_detection import (
    ROOM_COLOR,
    ROOM_TRUTH_COLOR,
    draw_segments,
    project_segments,
    put_text,
    resized_image,
    top_down_view,
)
from cog_ros.core.scene3d import RoomLayout


def room_edges(room: RoomLayout) -> tuple[np.ndarray, np.ndarray]:
    """(3N, 3) start and end points of a room's floor, ceiling and vertical edges."""
    corners = room.floor_polygon_xy_m
    nxt = np.roll(corners, -1, axis=0)

    def at(xy: np.ndarray, z: float) -> np.ndarray:
        return np.column_stack([xy, np.full(len(xy), z)])

    floor, ceiling = room.floor_z_m, room.ceiling_z_m
    start = np.concatenate([at(corners, floor), at(corners, ceiling), at(corners, floor)])
    end = np.concatenate([at(nxt, floor), at(nxt, ceiling), at(corners, ceiling)])
    return start, end


def image_with_rooms(
    rgb: np.ndarray,
    camera: PinholeCamera,
    r_upright_optical: np.ndarray,
    *,
    room: RoomLayout | None = None,
    room_truth: RoomLayout | None = None,
    height_px: int | None = None,
) -> np.ndarray:
    """The colour image with the room edges (estimate blue, annotation grey dashed) drawn in."""
    out, scale = resized_image(rgb, camera, height_px)
    for layout, color, dash in ((room_truth, ROOM_TRUTH_COLOR, 7.0), (room, ROOM_COLOR, None)):
        if layout is None:
            continue
        segments = project_segments(*room_edges(layout), camera, r_upright_optical)
        segments = (segments + 0.5) * scale - 0.5
        draw_segments(out, segments, (0, 0, 0), 4, dash_px=dash)
        draw_segments(out, segments, color, 2, dash_px=dash)
    return out


def layout_panel(
    rgb: np.ndarray,
    points_upright_m: np.ndarray,
    camera: PinholeCamera,
    r_upright_optical: np.ndarray,
    *,
    room: RoomLayout | None = None,
    room_truth: RoomLayout | None = None,
    title: str = '',
    height_px: int = 480,
) -> np.ndarray:
    """:func:`image_with_rooms` | the top-down view with the (N, 3) points, ``title`` on top.

    Returns:
        (height_px, round(W height_px / H) + height_px, 3) uint8.
    """
    left = image_with_rooms(
        rgb, camera, r_upright_optical, room=room, room_truth=room_truth, height_px=height_px
    )
    right = top_down_view(
        camera, r_upright_optical, room=room, room_truth=room_truth,
        points_xy_m=np.asarray(points_upright_m)[:, :2], size_px=height_px,
    )  # fmt: skip
    panel = np.concatenate([left, right], axis=1)
    if title:
        put_text(panel, title, (6, 16), (255, 255, 255), 0.45)
    return panel
