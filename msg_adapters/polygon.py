"""Room floor polygon <-> geometry_msgs/PolygonStamped.

The polygon holds the floor corners of a :class:`~cog_ros.core.scene3d.RoomLayout` in order,
at floor height, rotated into the header's frame by ``r_frame_room`` (the layout's z-up frame
-> e.g. the camera optical frame, as for the room markers), so RViz shows it without a TF.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from geometry_msgs.msg import Point32, Polygon, PolygonStamped

from cog_ros.core.errors import InputError
from cog_ros.core.scene3d import RoomLayout
from msg_adapters.errors import MessageContentError
from msg_adapters.header import resolve_header
from msg_adapters.markers import optional_rotation


def floor_to_polygon_stamped(
    layout: RoomLayout,
    *,
    header: Any | None = None,
    frame_id: str = '',
    stamp_ns: int = 0,
    r_frame_room: np.ndarray | None = None,
) -> PolygonStamped:
    """The floor polygon of ``layout`` (see the module docstring)."""
    hdr = resolve_header(header, frame_id, stamp_ns)
    if not hdr.frame_id:
        raise InputError('a floor polygon needs a frame_id (pass frame_id= or a header with one)')
    corners = np.column_stack([
        layout.floor_polygon_xy_m, np.full(len(layout.floor_polygon_xy_m), layout.floor_z_m)
    ])  # fmt: skip
    xyz = corners @ optional_rotation('r_frame_room', r_frame_room).T
    points = [Point32(x=float(x), y=float(y), z=float(z)) for x, y, z in xyz]
    return PolygonStamped(header=hdr, polygon=Polygon(points=points))


def polygon_stamped_to_floor(
    msg: Any, *, r_frame_room: np.ndarray | None = None
) -> tuple[np.ndarray, float]:
    """(N, 2) floor corners and the floor height of a polygon written by
    :func:`floor_to_polygon_stamped` with the same ``r_frame_room``."""
    points = msg.polygon.points
    if len(points) < 3:
        raise MessageContentError(f'floor polygon: expected >= 3 points, got {len(points)}')
    rotation = optional_rotation('r_frame_room', r_frame_room)
    xyz = np.array([[p.x, p.y, p.z] for p in points], np.float64) @ rotation
    low, high = float(xyz[:, 2].min()), float(xyz[:, 2].max())
    if high - low > 1e-3:
        raise MessageContentError(
            f'floor polygon: expected one height, got {low:.3f}..{high:.3f} m'
        )
    return xyz[:, :2], float(np.mean(xyz[:, 2]))
