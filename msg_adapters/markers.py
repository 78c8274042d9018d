"""Cuboids and room layouts <-> visualization_msgs/MarkerArray for RViz.

Frames: the geometry is written as given, in the frame the caller names in ``frame_id`` (or
``header.frame_id``); converting into that frame (e.g. the upright SUN RGB-D frame) is the
caller's job. Every array starts with a DELETEALL so that boxes from the previous message
disappear; markers live until superseded (lifetime 0).

Layout of a cuboid array: DELETEALL (ns ''), then per box a CUBE in ns ``cuboids/<category>``
and, optionally, a TEXT_VIEW_FACING label ``"<category> <score>"`` in ns ``labels/<category>``
with the same id; ids count 0..n-1 per namespace in the order given. Support surfaces (flat
boxes inside the objects that hold them) follow as faded CUBEs in ns
``supports/<category of the supporting box>``; they are not read back as cuboids.
"""

from __future__ import annotations

import math
import zlib
from collections import defaultdict
from collections.abc import Sequence
from typing import Any

import numpy as np
from geometry_msgs.msg import Point, Vector3
from scipy.spatial.transform import Rotation
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from cog_ros.core.errors import InputError, ShapeError
from cog_ros.core.scene3d import Cuboid, RoomLayout
from msg_adapters.blank_messages import blank_factory
from msg_adapters.errors import MessageContentError
from msg_adapters.header import resolve_header

CUBOID_NS_PREFIX = 'cuboids/'
LABEL_NS_PREFIX = 'labels/'
SUPPORT_NS_PREFIX = 'supports/'
ROOM_NS = 'room'
# Tableau 10: distinct, colour-blind-friendlier hues.
PALETTE: tuple[tuple[float, float, float], ...] = tuple(
    ((c >> 16) / 255, ((c >> 8) & 0xFF) / 255, (c & 0xFF) / 255)
    for c in (
        0x1F77B4,
        0xFF7F0E,
        0x2CA02C,
        0xD62728,
        0x9467BD,
        0x8C564B,
        0xE377C2,
        0x7F7F7F,
        0xBCBD22,
        0x17BECF,
    )
)
_TILT_TOLERANCE = 1e-6
# Marker() costs ~17 µs, most of a 50-box array; blanks are equal and about twice as fast.
new_marker = blank_factory(Marker)


def category_colour(category: str) -> tuple[float, float, float]:
    """A stable RGB colour in [0, 1] for a category (crc32 of its UTF-8 name, not ``hash()``)."""
    return PALETTE[zlib.crc32(category.encode('utf-8')) % len(PALETTE)]


def _marker(header: Any, ns: str, marker_id: int, marker_type: int, action: int) -> Marker:
    return Marker(
        header=resolve_header(header), ns=ns, id=marker_id, type=marker_type, action=action
    )


def _delete_all(header: Any, ns: str) -> Marker:
    return _marker(header, ns, 0, Marker.CUBE, Marker.DELETEALL)


def _header_with_frame(header: Any | None, frame_id: str, stamp_ns: int) -> Any:
    hdr = resolve_header(header, frame_id, stamp_ns)
    if not hdr.frame_id:
        raise InputError('markers need a frame_id (pass frame_id= or a header with one)')
    return hdr


def _check_alpha(name: str, alpha: float) -> None:
    if not 0 < alpha <= 1:
        raise InputError(f'{name} must be in (0, 1], got {alpha}')


def cuboids_to_marker_array(
    cuboids: Sequence[Cuboid],
    *,
    header: Any | None = None,
    frame_id: str = '',
    stamp_ns: int = 0,
    text: bool = True,
    alpha: float = 0.5,
    text_height_m: float = 0.15,
    r_frame_box: np.ndarray | None = None,
    supports: Sequence[Cuboid] = (),
    support_alpha: float = 0.25,
) -> MarkerArray:
    """A MarkerArray drawing each cuboid as a translucent CUBE (plus a label if ``text``).

    Pose: position = ``center_m``, orientation = yaw about +z; scale = ``size_m``, so the
    marker's x axis is the box's heading axis. Colours come from ``category_colour``.
    ``r_frame_box`` (3, 3) rotates the boxes' z-up frame into the header's frame (e.g. a camera
    optical frame, so RViz needs no extra TF); identity when None. ``supports``: flat boxes
    (support surfaces, category = the supporting box's) drawn after the boxes, ``support_alpha``
    opaque, without labels.

    Positions and orientations of all boxes are computed in one batch (``_cuboid_quaternions``);
    the per-box work left is filling in the messages (blank markers from ``new_marker``).
    """
    _check_alpha('alpha', alpha)
    _check_alpha('support_alpha', support_alpha)
    if not text_height_m > 0:
        raise InputError(f'text_height_m must be positive, got {text_height_m}')
    hdr = _header_with_frame(header, frame_id, stamp_ns)
    rotation = optional_rotation('r_frame_box', r_frame_box)
    markers = [_delete_all(hdr, '')]
    _append_cubes(markers, cuboids, hdr, rotation, r_frame_box is not None, alpha,
                  CUBOID_NS_PREFIX, text_height_m if text else None)  # fmt: skip
    _append_cubes(markers, supports, hdr, rotation, r_frame_box is not None, support_alpha,
                  SUPPORT_NS_PREFIX, None)  # fmt: skip
    return MarkerArray(markers=markers)


def _append_cubes(
    markers: list[Marker],
    cuboids: Sequence[Cuboid],
    hdr: Any,
    rotation: np.ndarray,
    rotated: bool,
    alpha: float,
    ns_prefix: str,
    text_height_m: float | None,
) -> None:
    """Append a CUBE per box in ns ``<ns_prefix><category>`` (and its label when
    ``text_height_m`` is not None) to ``markers``, positions and orientations batched."""
    if not cuboids:
        return
    text = text_height_m is not None
    centers = np.array([c.center_m for c in cuboids])  # (N, 3), boxes' z-up frame
    sizes = np.array([c.size_m for c in cuboids])  # (N, 3)
    yaws = np.array([c.yaw_rad for c in cuboids], dtype=np.float64)
    quats = _cuboid_quaternions(yaws, rotation if rotated else None).tolist()
    positions = (centers @ rotation.T).tolist()
    label_height = float(text_height_m) if text else 0.0
    above = centers.copy()
    above[:, 2] += sizes[:, 2] / 2 + label_height
    label_positions = (above @ rotation.T).tolist()
    stamp = (int(hdr.stamp.sec), int(hdr.stamp.nanosec), str(hdr.frame_id))
    cube_alpha = float(alpha)
    next_id: defaultdict[str, int] = defaultdict(int)
    colours: dict[str, tuple[float, float, float]] = {}
    for cuboid, position, quat, size, label_position in zip(
        cuboids, positions, quats, sizes.tolist(), label_positions
    ):
        category = cuboid.category
        marker_id = next_id[category]
        next_id[category] += 1
        colour = colours.get(category)
        if colour is None:
            colour = colours[category] = category_colour(category)
        # Fill in the sub-messages every blank marker already has instead of building new ones.
        cube = new_marker()
        cube.ns, cube.id, cube.type = ns_prefix + category, marker_id, Marker.CUBE
        cube.action = Marker.ADD
        stamp_msg, pose, scale, color = cube.header.stamp, cube.pose, cube.scale, cube.color
        stamp_msg.sec, stamp_msg.nanosec, cube.header.frame_id = stamp
        point, orientation = pose.position, pose.orientation
        point.x, point.y, point.z = position
        orientation.x, orientation.y, orientation.z, orientation.w = quat
        scale.x, scale.y, scale.z = size
        color.r, color.g, color.b = colour
        color.a = cube_alpha
        markers.append(cube)
        if text:
            label = new_marker()
            label.ns, label.id = LABEL_NS_PREFIX + category, marker_id
            label.type, label.action = Marker.TEXT_VIEW_FACING, Marker.ADD
            stamp_msg, point, color = label.header.stamp, label.pose.position, label.color
            stamp_msg.sec, stamp_msg.nanosec, label.header.frame_id = stamp
            point.x, point.y, point.z = label_position
            label.scale.z = label_height
            color.r, color.g, color.b = colour
            color.a = 1.0
            label.text = f'{category} {cuboid.score:.2f}'
            markers.append(label)


def _cuboid_quaternions(yaw_rad: np.ndarray, r_frame_box: np.ndarray | None) -> np.ndarray:
    """(N, 4) quaternions (x, y, z, w): ``r_frame_box`` composed with a yaw about +z, batched.

    ``yaw_rad`` (N,) are yaws about the boxes' z (up) axis; ``r_frame_box`` (3, 3) rotates that
    z-up frame into the target frame (identity when None). The result is the Hamilton product
    ``q_frame ⊗ q_yaw`` per box: the quaternion, sign included, that
    ``(Rotation.from_matrix(r_frame_box) * Rotation.from_euler('z', yaw)).as_quat()`` gives.
    """
    half = np.asarray(yaw_rad, dtype=np.float64) / 2
    sz, cz = np.sin(half), np.cos(half)  # q_yaw = (0, 0, sz, cz)
    if r_frame_box is None:
        zeros = np.zeros_like(half)
        return np.column_stack([zeros, zeros, sz, cz])
    fx, fy, fz, fw = Rotation.from_matrix(r_frame_box).as_quat().tolist()  # one scipy call
    return np.column_stack(
        [fx * cz + fy * sz, fy * cz - fx * sz, fz * cz + fw * sz, fw * cz - fz * sz]
    )


def _current_markers(msg: Any) -> list[Any]:
    """The markers RViz would show after applying ``msg`` to an empty display, in order."""
    shown: dict[tuple[str, int], Any] = {}
    for marker in msg.markers:
        key = (marker.ns, int(marker.id))
        if marker.action == Marker.DELETEALL:
            shown = {k: m for k, m in shown.items() if marker.ns and k[0] != marker.ns}
        elif marker.action == Marker.DELETE:
            shown.pop(key, None)
        elif marker.action == Marker.ADD:
            shown[key] = marker
    return list(shown.values())


def optional_rotation(name: str, matrix: np.ndarray | None) -> np.ndarray:
    """``matrix`` as a (3, 3) float rotation, identity when None."""
    rotation = np.eye(3) if matrix is None else np.asarray(matrix, dtype=np.float64)
    if rotation.shape != (3, 3):
        raise ShapeError(f'{name}: expected shape (3, 3), got {rotation.shape}')
    return rotation


def _yaw_of(marker: Any, rotation: np.ndarray) -> float:
    o = marker.pose.orientation
    if math.sqrt(o.x**2 + o.y**2 + o.z**2 + o.w**2) == 0:
        raise MessageContentError(f'marker {marker.ns}/{marker.id}: zero quaternion')
    # Back in the boxes' z-up frame only a rotation about z may remain.
    x, y, z, w = (
        Rotation.from_matrix(rotation).inv() * Rotation.from_quat([o.x, o.y, o.z, o.w])
    ).as_quat()
    if abs(x) > _TILT_TOLERANCE or abs(y) > _TILT_TOLERANCE:
        raise MessageContentError(
            f'marker {marker.ns}/{marker.id}: expected a rotation about z only (a gravity-'
            f'aligned cuboid), got quaternion ({o.x}, {o.y}, {o.z}, {o.w})'
        )
    return math.remainder(2 * math.atan2(z, w), 2 * math.pi)


def marker_array_to_cuboids(msg: Any, *, r_frame_box: np.ndarray | None = None) -> list[Cuboid]:
    """Cuboids from the CUBE markers of a MarkerArray (the inverse of ``cuboids_to_marker_array``,
    given the same ``r_frame_box``).

    The category is the ns without ``cuboids/``; the score is read from the label with the same
    id in ``labels/<category>`` (1.0 when there is none). DELETE/DELETEALL are applied in order.
    """
    rotation = optional_rotation('r_frame_box', r_frame_box)
    shown = _current_markers(msg)
    scores: dict[tuple[str, int], float] = {}
    for marker in shown:
        if marker.type == Marker.TEXT_VIEW_FACING and marker.ns.startswith(LABEL_NS_PREFIX):
            try:
                score = float(marker.text.rsplit(' ', 1)[-1])
            except ValueError:
                continue
            scores[(marker.ns.removeprefix(LABEL_NS_PREFIX), int(marker.id))] = score
    cuboids = []
    for marker in shown:
        if marker.type != Marker.CUBE or marker.ns.startswith(SUPPORT_NS_PREFIX):
            continue
        category = marker.ns.removeprefix(CUBOID_NS_PREFIX)
        p, s = marker.pose.position, marker.scale
        try:
            cuboids.append(
                Cuboid(
                    category=category,
                    center_m=rotation.T @ np.array([p.x, p.y, p.z]),
                    size_m=np.array([s.x, s.y, s.z]),
                    yaw_rad=_yaw_of(marker, rotation),
                    score=scores.get((category, int(marker.id)), 1.0),
                )
            )
        except InputError as error:
            raise MessageContentError(f'marker {marker.ns}/{marker.id}: {error}') from error
    return cuboids


def _signed_area(poly: np.ndarray) -> float:
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def _cross(o: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    return float((a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]))


def triangulate_polygon(poly: np.ndarray) -> list[tuple[int, int, int]]:
    """Counter-clockwise triangles (vertex indices) of a simple (N, 2) polygon, by ear clipping.

    Collinear vertices add no triangle. A polygon that is not simple falls back to a fan.
    """
    n = len(poly)
    order = list(range(n)) if _signed_area(poly) >= 0 else list(range(n))[::-1]
    eps = 1e-12 * max(1.0, float(np.abs(poly).max())) ** 2
    triangles: list[tuple[int, int, int]] = []
    while len(order) > 3:
        for k in range(len(order)):
            a, b, c = order[k - 1], order[k], order[(k + 1) % len(order)]
            turn = _cross(poly[a], poly[b], poly[c])
            if abs(turn) <= eps:
                del order[k]  # collinear: drop without a triangle
                break
            if turn < 0:
                continue  # reflex vertex
            others = (j for j in order if j not in (a, b, c))
            if any(
                min(
                    _cross(poly[a], poly[b], poly[j]),
                    _cross(poly[b], poly[c], poly[j]),
                    _cross(poly[c], poly[a], poly[j]),
                )
                >= -eps
                for j in others
            ):
                continue  # another vertex inside or on this ear
            triangles.append((a, b, c))
            del order[k]
            break
        else:
            fan = [(order[0], order[i], order[i + 1]) for i in range(1, len(order) - 1)]
            return triangles + fan
    if len(order) == 3 and abs(_cross(*(poly[i] for i in order))) > eps:
        triangles.append((order[0], order[1], order[2]))
    return triangles


def room_to_marker_array(
    layout: RoomLayout,
    *,
    header: Any | None = None,
    frame_id: str = '',
    stamp_ns: int = 0,
    colour: tuple[float, float, float] = (0.85, 0.85, 0.85),
    line_width_m: float = 0.03,
    floor_alpha: float = 0.3,
    r_frame_room: np.ndarray | None = None,
) -> MarkerArray:
    """A MarkerArray in ns ``room``: DELETEALL (of that ns), a wireframe, a translucent floor.

    The LINE_LIST (id 0) holds the floor edges, then the ceiling edges, then the vertical edges
    (2 points each, so 6 N points for N corners); the TRIANGLE_LIST (id 1) tiles the floor.
    ``r_frame_room`` (3, 3) rotates the layout's z-up frame into the header's frame (e.g. a
    camera optical frame, so RViz needs no extra TF); identity when None.
    """
    _check_alpha('floor_alpha', floor_alpha)
    if not line_width_m > 0:
        raise InputError(f'line_width_m must be positive, got {line_width_m}')
    hdr = _header_with_frame(header, frame_id, stamp_ns)
    poly = layout.floor_polygon_xy_m
    n = len(poly)
    r, g, b = (float(c) for c in colour)

    rotation = optional_rotation('r_frame_room', r_frame_room)

    def point(i: int, z: float) -> Point:
        x, y, zz = rotation @ np.array([poly[i % n, 0], poly[i % n, 1], z])
        return Point(x=float(x), y=float(y), z=float(zz))

    floor_z, ceiling_z = float(layout.floor_z_m), float(layout.ceiling_z_m)
    lines = _marker(hdr, ROOM_NS, 0, Marker.LINE_LIST, Marker.ADD)
    lines.scale.x = float(line_width_m)
    lines.color = ColorRGBA(r=r, g=g, b=b, a=1.0)
    lines.points = (
        [p for i in range(n) for p in (point(i, floor_z), point(i + 1, floor_z))]
        + [p for i in range(n) for p in (point(i, ceiling_z), point(i + 1, ceiling_z))]
        + [p for i in range(n) for p in (point(i, floor_z), point(i, ceiling_z))]
    )
    floor = _marker(hdr, ROOM_NS, 1, Marker.TRIANGLE_LIST, Marker.ADD)
    floor.scale = Vector3(x=1.0, y=1.0, z=1.0)
    floor.color = ColorRGBA(r=r, g=g, b=b, a=float(floor_alpha))
    floor.points = [point(i, floor_z) for tri in triangulate_polygon(poly) for i in tri]
    return MarkerArray(markers=[_delete_all(hdr, ROOM_NS), lines, floor])


def marker_array_to_room(msg: Any, *, r_frame_room: np.ndarray | None = None) -> RoomLayout:
    """The RoomLayout drawn by ``room_to_marker_array`` (read from its LINE_LIST); pass the same
    ``r_frame_room`` it was drawn with."""
    lines = [m for m in _current_markers(msg) if m.ns == ROOM_NS and m.type == Marker.LINE_LIST]
    if not lines:
        raise MessageContentError(f'no LINE_LIST marker in ns {ROOM_NS!r}')
    points = lines[-1].points
    if len(points) < 18 or len(points) % 6:
        raise MessageContentError(
            f'room LINE_LIST: expected 6 N points (N >= 3 corners), got {len(points)}'
        )
    n = len(points) // 6
    xyz = np.array([[p.x, p.y, p.z] for p in points])
    if r_frame_room is not None:
        xyz = xyz @ np.asarray(r_frame_room, dtype=np.float64)  # rows: R^T p
    try:
        return RoomLayout(
            floor_polygon_xy_m=xyz[0 : 2 * n : 2, :2],
            floor_z_m=float(xyz[0, 2]),
            ceiling_z_m=float(xyz[2 * n, 2]),
        )
    except InputError as error:
        raise MessageContentError(f'room LINE_LIST: {error}') from error
