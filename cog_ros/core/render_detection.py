"""Pictures of 3D cuboid detections: the colour image with the boxes projected into it, a
top-down view of the floor plane, and precision-recall curves.

Boxes are gravity-aligned cuboids in the upright frame (x right, y forward, z up, camera centre
at the origin; :mod:`cog_ros.core.scene3d`). ``r_upright_optical`` (3, 3) rotates optical-frame
vectors into that frame: what ``cog_detector`` gets from its IMU, ``r_world_camera_from_r_tilt``
of a SUN RGB-D frame. Cameras use 0-based pixel centres (ROS CameraInfo, OpenCV), so a SUN RGB-D
frame's K goes through ``zero_based_camera`` first.

Detections are drawn in their category's colour (:func:`box_color`: distinct colours for the
ten SUN RGB-D benchmark classes, else the contact sheets' :func:`category_color`) with a
``category confidence`` label, ground truth as white dashed lines. Every
function returns an (H, W, 3) uint8 RGB array drawn with OpenCV (PR curves:
:mod:`cog_ros.core.render_pr`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import cv2
import numpy as np

from cog_ros.core.camera import PinholeCamera
from cog_ros.core.errors import InputError, check_dtype, check_shape
from cog_ros.core.scene3d import Cuboid, RoomLayout
from cog_ros.core.synthetic.contact_sheet import CUBOID_EDGES, category_color

GT_COLOR = (255, 255, 255)
ROOM_COLOR = (110, 170, 255)
ROOM_TRUTH_COLOR = (170, 170, 170)
_BACKGROUND = (24, 24, 24)
_GRID = (62, 62, 62)
_AXIS = (100, 100, 100)
_FRUSTUM = (210, 210, 210)
_POINTS = (150, 150, 120)
_FONT = cv2.FONT_HERSHEY_SIMPLEX
_SHIFT = 4  # sub-pixel end points for cv2.line / cv2.polylines
_EDGES = np.array(CUBOID_EDGES)
# Sasha Trubetskoy's "20 distinct colours", one per SUN RGB-D benchmark class.
BENCHMARK_COLORS: dict[str, tuple[int, int, int]] = {
    'bed': (230, 25, 75),
    'chair': (255, 225, 25),
    'bookshelf': (60, 180, 75),
    'dresser': (245, 130, 48),
    'night_stand': (67, 99, 216),
    'table': (145, 30, 180),
    'sofa': (70, 240, 240),
    'desk': (240, 50, 230),
    'toilet': (210, 245, 60),
    'bathtub': (250, 190, 212),
}
_FORWARD_FRACTION = 0.88  # share of the top-down view in front of the camera


def box_color(category: str) -> tuple[int, int, int]:
    """RGB colour of a category's boxes: :data:`BENCHMARK_COLORS`, else a hue from its name."""
    return BENCHMARK_COLORS.get(category) or category_color(category)


def clip_segments_to_image(segments: np.ndarray, width_px: int, height_px: int) -> np.ndarray:
    """The parts of 2D segments inside the image (Liang-Barsky clipping).

    Args:
        segments: (M, 2, 2) end points (u, v) in 0-based pixels.
        width_px, height_px: image size; its area is ``[-0.5, W - 0.5] x [-0.5, H - 0.5]``.

    Returns:
        (K, 2, 2) float64 clipped segments, K <= M (segments wholly outside are dropped).
    """
    seg = np.asarray(segments, dtype=np.float64)
    if seg.size == 0:
        return np.zeros((0, 2, 2))
    check_shape('segments', seg, (None, 2, 2))
    start, delta = seg[:, 0], seg[:, 1] - seg[:, 0]
    lower = np.array([-0.5, -0.5])
    upper = np.array([width_px - 0.5, height_px - 0.5])
    t_in, t_out = np.zeros(len(seg)), np.ones(len(seg))
    keep = np.ones(len(seg), dtype=bool)
    for axis in (0, 1):
        for p, q in (
            (-delta[:, axis], start[:, axis] - lower[axis]),
            (delta[:, axis], upper[axis] - start[:, axis]),
        ):
            parallel = p == 0
            keep &= ~(parallel & (q < 0))
            with np.errstate(divide='ignore', invalid='ignore'):
                ratio = q / p
            t_in = np.where(~parallel & (p < 0), np.maximum(t_in, ratio), t_in)
            t_out = np.where(~parallel & (p > 0), np.minimum(t_out, ratio), t_out)
    keep &= t_in <= t_out
    clipped = np.stack([start + t_in[:, None] * delta, start + t_out[:, None] * delta], axis=1)
    return clipped[keep]


def project_cuboid(
    box: Cuboid,
    camera: PinholeCamera,
    r_upright_optical: np.ndarray,
    *,
    near_m: float = 0.05,
    clip: bool = True,
) -> np.ndarray:
    """The box's 12 edges in the image, only the parts in front of the camera.

    Args:
        box: cuboid in the upright frame.
        camera: 0-based pinhole camera (its ``p`` projects).
        r_upright_optical: (3, 3) optical -> upright rotation.
        near_m: edges are cut at optical depth ``z = near_m``; parts nearer are dropped.
        clip: also clip the segments to the image (:func:`clip_segments_to_image`).

    Returns:
        (M, 2, 2) float64 segment end points (u, v) in 0-based pixels, M <= 12 (M = 0 when
        no part of the box is in front of the camera and, with ``clip``, inside the image).
    """
    corners = box.corners()
    return project_segments(
        corners[_EDGES[:, 0]], corners[_EDGES[:, 1]], camera, r_upright_optical,
        near_m=near_m, clip=clip,
    )  # fmt: skip


def project_segments(
    start_m: np.ndarray,
    end_m: np.ndarray,
    camera: PinholeCamera,
    r_upright_optical: np.ndarray,
    *,
    near_m: float = 0.05,
    clip: bool = True,
) -> np.ndarray:
    """(M, 2, 2) image segments of the (N, 3) upright-frame 3D segments ``start_m -> end_m``:
    cut at optical depth ``near_m`` (parts nearer dropped), with ``clip`` clipped to the image."""
    if not near_m > 0:
        raise InputError(f'near_m: expected > 0, got {near_m}')
    rotation = np.asarray(r_upright_optical, dtype=np.float64)
    check_shape('r_upright_optical', rotation, (3, 3))
    a = np.asarray(start_m, np.float64).reshape(-1, 3) @ rotation  # rows: R^T p
    b = np.asarray(end_m, np.float64).reshape(-1, 3) @ rotation
    za, zb = a[:, 2:], b[:, 2:]
    front = ~((za < near_m) & (zb < near_m))[:, 0]
    with np.errstate(divide='ignore', invalid='ignore'):
        t = np.where(za != zb, (near_m - za) / (zb - za), 0.0)
    cut = a + t * (b - a)
    a = np.where(za < near_m, cut, a)[front]
    b = np.where(zb < near_m, cut, b)[front]
    ends = np.stack([a, b], axis=1)  # (M, 2, 3)
    u = camera.fx * ends[..., 0] / ends[..., 2] + camera.cx
    v = camera.fy * ends[..., 1] / ends[..., 2] + camera.cy
    segments = np.stack([u, v], axis=-1)
    return (
        clip_segments_to_image(segments, camera.width_px, camera.height_px) if clip else segments
    )


def _dashes(segments: np.ndarray, dash_px: float) -> np.ndarray:
    """Split (M, 2, 2) segments into dashes of ``dash_px`` on, ``dash_px`` off."""
    pieces = []
    for a, b in segments:
        length = float(np.hypot(*(b - a)))
        if length <= dash_px:
            pieces.append((a, b))
            continue
        for start in np.arange(0.0, length, 2 * dash_px):
            t0, t1 = start / length, min(start + dash_px, length) / length
            pieces.append((a + t0 * (b - a), a + t1 * (b - a)))
    return np.array(pieces, dtype=np.float64).reshape(-1, 2, 2)


def draw_segments(
    image: np.ndarray,
    segments: np.ndarray,
    color: tuple[int, int, int],
    thickness_px: int,
    *,
    dash_px: float | None = None,
) -> None:
    if dash_px is not None:
        segments = _dashes(segments, dash_px)
    fixed = np.rint(np.asarray(segments) * (1 << _SHIFT)).astype(np.int64)
    for (ax, ay), (bx, by) in fixed:
        cv2.line(
            image, (int(ax), int(ay)), (int(bx), int(by)), color, thickness_px, cv2.LINE_AA, _SHIFT
        )


def put_text(
    image: np.ndarray,
    text: str,
    origin: tuple[int, int],
    color: tuple[int, int, int],
    scale: float = 0.42,
) -> None:
    """Text with a dark outline, readable on any background (the outline is the text drawn
    shifted by one pixel: thicker Hershey strokes would also widen the glyph advance)."""
    x, y = origin
    for dx, dy in ((-1, -1), (-1, 1), (1, -1), (1, 1), (0, -1), (0, 1), (-1, 0), (1, 0)):
        cv2.putText(image, text, (x + dx, y + dy), _FONT, scale, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.putText(image, text, origin, _FONT, scale, color, 1, cv2.LINE_AA)


def _check_image(rgb: np.ndarray, camera: PinholeCamera) -> None:
    check_shape('rgb', rgb, (camera.height_px, camera.width_px, 3))
    check_dtype('rgb', rgb, [np.uint8])


def _by_score(boxes: Sequence[Cuboid]) -> list[Cuboid]:
    """Lowest score first, so the most confident boxes are drawn on top."""
    return sorted(boxes, key=lambda b: b.score)


def resized_image(
    rgb: np.ndarray, camera: PinholeCamera, height_px: int | None
) -> tuple[np.ndarray, np.ndarray]:
    """A drawable copy of ``camera``'s image at ``height_px`` (aspect kept; None = as is) and
    the (2,) pixel scale from the camera's image to it."""
    _check_image(rgb, camera)
    h = camera.height_px if height_px is None else int(height_px)
    if h < 16:
        raise InputError(f'height_px: expected >= 16, got {h}')
    w = max(round(camera.width_px * h / camera.height_px), 1)
    interpolation = cv2.INTER_AREA if h < camera.height_px else cv2.INTER_LINEAR
    out = np.ascontiguousarray(cv2.resize(rgb, (w, h), interpolation=interpolation))
    return out, np.array([w / camera.width_px, h / camera.height_px])


def image_with_boxes(
    rgb: np.ndarray,
    camera: PinholeCamera,
    r_upright_optical: np.ndarray,
    *,
    detections: Sequence[Cuboid] = (),
    ground_truth: Sequence[Cuboid] = (),
    height_px: int | None = None,
    thickness_px: int = 2,
) -> np.ndarray:
    """The colour image with detections (category colour, ``category confidence`` label) and
    ground truth (white, dashed) projected into it.

    Args:
        rgb: (H, W, 3) uint8 image of ``camera``.
        camera: 0-based camera of the image.
        r_upright_optical: (3, 3) optical -> upright rotation.
        detections, ground_truth: upright-frame cuboids (``score`` = confidence).
        height_px: draw on the image resized to this height (aspect kept); None = as is.
        thickness_px: line width.

    Returns:
        (h, w, 3) uint8, ``h = height_px`` (or H) and ``w = round(W h / H)``.
    """
    out, scale = resized_image(rgb, camera, height_px)
    h, w = out.shape[:2]

    def in_output(box: Cuboid) -> np.ndarray:
        return (project_cuboid(box, camera, r_upright_optical) + 0.5) * scale - 0.5

    for box in _by_score(detections):
        draw_segments(out, in_output(box), box_color(box.category), thickness_px)
    for box in ground_truth:
        segments = in_output(box)
        draw_segments(out, segments, (0, 0, 0), thickness_px + 2, dash_px=7)
        draw_segments(out, segments, GT_COLOR, thickness_px, dash_px=7)
    for box in _by_score(detections):
        points = in_output(box).reshape(-1, 2)
        if len(points):
            top = points[np.argmin(points[:, 1])]
            x = int(np.clip(top[0], 0, max(w - 70, 0)))
            y = int(np.clip(top[1] - 4, 12, h - 3))
            put_text(out, f'{box.category} {box.score:.2f}', (x, y), box_color(box.category))
    return out


def _frustum_angles(camera: PinholeCamera, rotation: np.ndarray) -> tuple[float, float, float]:
    """Azimuths (radians, from +y towards +x) of the camera's forward axis and of the rays
    through the left and right image borders at the principal point's row, seen from above."""
    rays = (
        np.array(
            [
                [(-0.5 - camera.cx) / camera.fx, 0.0, 1.0],
                [(camera.width_px - 0.5 - camera.cx) / camera.fx, 0.0, 1.0],
                [0.0, 0.0, 1.0],
            ]
        )
        @ rotation.T
    )
    left, right, heading = np.arctan2(rays[:, 0], rays[:, 1])
    return float(heading), float(left), float(right)


def _auto_range_m(boxes: Sequence[Cuboid], rooms: Sequence[RoomLayout]) -> float:
    points = [b.corners_bev() for b in boxes] + [r.floor_polygon_xy_m for r in rooms]
    if not points:
        return 5.0
    xy = np.concatenate(points)
    needed = max(2.0 * float(np.abs(xy[:, 0]).max()), float(xy[:, 1].max()) / _FORWARD_FRACTION)
    return float(min(max(math.ceil(needed + 0.5), 4), 15))


def top_down_view(
    camera: PinholeCamera,
    r_upright_optical: np.ndarray,
    *,
    detections: Sequence[Cuboid] = (),
    ground_truth: Sequence[Cuboid] = (),
    room: RoomLayout | None = None,
    room_truth: RoomLayout | None = None,
    points_xy_m: np.ndarray | None = None,
    size_px: int = 480,
    range_m: float | None = None,
) -> np.ndarray:
    """The floor plane seen from above: x right, y forward (up in the picture), the camera at
    the origin with its view frustum, a metre grid, ground-truth boxes (white, dashed) and
    detections (category colour, a tick towards the heading) as rotated rectangles.

    Args:
        camera: 0-based camera (its field of view gives the frustum).
        r_upright_optical: (3, 3) optical -> upright rotation.
        detections, ground_truth: upright-frame cuboids.
        room: an estimated room (e.g. ``layout_node``'s), drawn blue; ``room_truth`` grey dashed.
        points_xy_m: (N, 2) upright points seen from above (e.g. the depth map's), grey dots.
        size_px: the view is ``size_px`` x ``size_px``.
        range_m: metres across the view; None = fit the boxes and rooms (4 to 15 m).

    Returns:
        (size_px, size_px, 3) uint8.
    """
    if size_px < 64:
        raise InputError(f'size_px: expected >= 64, got {size_px}')
    rotation = np.asarray(r_upright_optical, dtype=np.float64)
    check_shape('r_upright_optical', rotation, (3, 3))
    rooms = [r for r in (room, room_truth) if r is not None]
    if range_m is None:
        range_m = _auto_range_m([*detections, *ground_truth], rooms)
    if not range_m > 0:
        raise InputError(f'range_m: expected > 0, got {range_m}')
    ppm = size_px / range_m
    forward_m = _FORWARD_FRACTION * range_m

    def to_px(xy: np.ndarray) -> np.ndarray:
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        return np.column_stack([(xy[:, 0] + range_m / 2) * ppm, (forward_m - xy[:, 1]) * ppm])

    def polygon(xy: np.ndarray) -> np.ndarray:
        px = to_px(xy)
        return np.stack([px, np.roll(px, -1, axis=0)], axis=1)

    view = np.full((size_px, size_px, 3), _BACKGROUND, dtype=np.uint8)
    half = math.floor(range_m / 2)
    for x in range(-half, half + 1):
        line = to_px([[x, forward_m - range_m], [x, forward_m]])
        draw_segments(view, line[None], _AXIS if x == 0 else _GRID, 1)
    for y in range(math.ceil(forward_m - range_m), math.floor(forward_m) + 1):
        line = to_px([[-range_m / 2, y], [range_m / 2, y]])
        draw_segments(view, line[None], _AXIS if y == 0 else _GRID, 1)
        if y > 0:
            put_text(view, f'{y} m', (3, int(line[0, 1]) - 3), (150, 150, 150), 0.35)

    heading, left, right = _frustum_angles(camera, rotation)
    far = 2.0 * range_m
    wedge = to_px(
        [
            [0.0, 0.0],
            [far * math.sin(left), far * math.cos(left)],
            [far * math.sin(right), far * math.cos(right)],
        ]
    )
    overlay = view.copy()
    cv2.fillPoly(overlay, [np.rint(wedge).astype(np.int32)], (70, 70, 70), cv2.LINE_AA)
    view = cv2.addWeighted(overlay, 0.35, view, 0.65, 0.0)
    draw_segments(view, np.stack([wedge[[0, 0]], wedge[[1, 2]]], axis=1), _FRUSTUM, 1)
    if points_xy_m is not None and len(points_xy_m):
        px = np.rint(to_px(points_xy_m)).astype(np.int64)
        inside = np.all((px >= 0) & (px < size_px), axis=1)
        view[px[inside, 1], px[inside, 0]] = _POINTS
    if room_truth is not None:
        draw_segments(view, polygon(room_truth.floor_polygon_xy_m), ROOM_TRUTH_COLOR, 1, dash_px=6)
    if room is not None:
        draw_segments(view, polygon(room.floor_polygon_xy_m), ROOM_COLOR, 2)
    for box in _by_score(detections):
        color = box_color(box.category)
        draw_segments(view, polygon(box.corners_bev()), color, 2)
        front = box.center_m[:2] + box.axes_xy()[0] * box.size_m[0] / 2
        draw_segments(view, to_px([box.center_m[:2], front])[None], color, 1)
    for box in ground_truth:
        draw_segments(view, polygon(box.corners_bev()), GT_COLOR, 2, dash_px=5)
    camera_px = to_px([0.0, 0.0])[0]
    tip = to_px([0.35 * math.sin(heading), 0.35 * math.cos(heading)])[0]
    draw_segments(view, np.array([[camera_px, tip]]), (255, 255, 0), 2)
    cv2.circle(view, (round(camera_px[0]), round(camera_px[1])), 4, (255, 255, 0), -1, cv2.LINE_AA)

    legend = [(c, box_color(c)) for c in sorted({b.category for b in detections})]
    legend += [('ground truth (dashed)', GT_COLOR)] if ground_truth else []
    legend += [('room estimate', ROOM_COLOR)] if room is not None else []
    legend += [('room truth (dashed)', ROOM_TRUTH_COLOR)] if room_truth is not None else []
    for row, (name, color) in enumerate(legend):
        y = 16 + 15 * row
        cv2.rectangle(view, (size_px - 150, y - 8), (size_px - 140, y), color, -1)
        put_text(view, name, (size_px - 134, y), (230, 230, 230), 0.38)
    put_text(view, 'top view (x right, y forward)', (6, size_px - 8), (200, 200, 200), 0.38)
    return view


def detection_panel(
    rgb: np.ndarray,
    camera: PinholeCamera,
    r_upright_optical: np.ndarray,
    *,
    detections: Sequence[Cuboid] = (),
    ground_truth: Sequence[Cuboid] = (),
    room: RoomLayout | None = None,
    room_truth: RoomLayout | None = None,
    title: str = '',
    height_px: int = 480,
) -> np.ndarray:
    """:func:`image_with_boxes` (resized to ``height_px``) | :func:`top_down_view`
    (``height_px`` square), with ``title`` and the box counts at the top left.

    Returns:
        (height_px, round(W height_px / H) + height_px, 3) uint8.
    """
    left = image_with_boxes(
        rgb,
        camera,
        r_upright_optical,
        detections=detections,
        ground_truth=ground_truth,
        height_px=height_px,
    )
    right = top_down_view(
        camera,
        r_upright_optical,
        detections=detections,
        ground_truth=ground_truth,
        room=room,
        room_truth=room_truth,
        size_px=height_px,
    )
    caption = f'{len(detections)} detections, {len(ground_truth)} GT boxes (dashed)'
    lines = [t for t in (title, caption) if t]
    width = max(cv2.getTextSize(t, _FONT, 0.45, 1)[0][0] for t in lines) + 10
    cv2.rectangle(left, (0, 0), (min(width, left.shape[1]), 8 + 17 * len(lines)), (0, 0, 0), -1)
    for row, text in enumerate(lines):
        cv2.putText(left, text, (5, 18 + 17 * row), _FONT, 0.45, (255, 255, 255), 1, cv2.LINE_AA)
    return np.concatenate([left, right], axis=1)
