"""Object motions as RViz markers: per object an ARROW from where its points' centre is at t
to where it is at t+1 (both in the reference camera frame at t) and a TEXT label with the
speed. The array starts with a DELETEALL, like every cog_ros marker array."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from geometry_msgs.msg import Point, Vector3
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from cog_ros.core.errors import InputError
from msg_adapters.header import resolve_header
from msg_adapters.markers import PALETTE

MOTION_NS = 'object_motions'
LABEL_NS = 'object_motion_labels'


def _point(xyz: np.ndarray) -> Point:
    return Point(x=float(xyz[0]), y=float(xyz[1]), z=float(xyz[2]))


def object_motions_to_marker_array(
    starts_m: Sequence[np.ndarray],
    ends_m: Sequence[np.ndarray],
    dt_s: float,
    *,
    header: Any,
) -> MarkerArray:
    """Arrows start -> end (metres, in ``header.frame_id``), labelled ``object k  v m/s``."""
    if len(starts_m) != len(ends_m):
        raise InputError(f'{len(starts_m)} starts but {len(ends_m)} ends')
    if not dt_s > 0:
        raise InputError(f'dt_s must be > 0, got {dt_s}')
    head = resolve_header(header)
    markers = [Marker(header=head, ns='', id=0, type=Marker.ARROW, action=Marker.DELETEALL)]
    for index, (start, end) in enumerate(zip(starts_m, ends_m, strict=True)):
        start, end = np.asarray(start, float), np.asarray(end, float)
        if not (np.isfinite(start).all() and np.isfinite(end).all()):
            raise InputError(f'object {index}: non-finite motion {start} -> {end}')
        r, g, b = PALETTE[index % len(PALETTE)]
        colour = ColorRGBA(r=r, g=g, b=b, a=1.0)
        arrow = Marker(header=head, ns=MOTION_NS, id=index, type=Marker.ARROW, action=Marker.ADD)
        arrow.points = [_point(start), _point(end)]
        arrow.scale = Vector3(x=0.1, y=0.25, z=0.3)  # shaft and head diameters, head length
        arrow.color = colour
        arrow.pose.orientation.w = 1.0
        speed = float(np.linalg.norm(end - start)) / dt_s
        label = Marker(
            header=head, ns=LABEL_NS, id=index, type=Marker.TEXT_VIEW_FACING, action=Marker.ADD
        )
        label.pose.position = _point(start - np.array([0.0, 0.5, 0.0]))  # above (optical y down)
        label.pose.orientation.w = 1.0
        label.scale.z = 0.5
        label.color = colour
        label.text = f'object {index}  {speed:.1f} m/s'
        markers += [arrow, label]
    return MarkerArray(markers=markers)
