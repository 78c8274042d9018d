"""Contact sheets of SUN RGB-D-format frames: RGB with projected 3D boxes next to coloured depth.

Boxes are drawn from the upright frame: corners -> optical frame (``upright_to_optical``) ->
pinhole projection with the frame's K, whose principal point uses MATLAB's 1-based pixel
centres (1 is subtracted to get 0-based array positions). Edges are clipped at a near plane in
front of the camera, so boxes partly behind it are drawn correctly.
"""

from __future__ import annotations

import colorsys
import math
import zlib
from collections.abc import Sequence

import cv2
import numpy as np

from cog_ros.core.camera import PinholeCamera
from cog_ros.core.datasets.sunrgbd import SunRgbdFrame, upright_to_optical
from cog_ros.core.errors import InputError, check_dtype, check_shape
from cog_ros.core.scene3d import Cuboid

# Corner indices of Cuboid.corners() (bottom 0-3, top 4-7) joined by the 12 box edges.
CUBOID_EDGES = (
    (0, 1),
    (1, 2),
    (2, 3),
    (3, 0),
    (4, 5),
    (5, 6),
    (6, 7),
    (7, 4),
    (0, 4),
    (1, 5),
    (2, 6),
    (3, 7),
)
_BACKGROUND = 48
_GAP_PX = 4
_CAPTION_PX = 20
_FONT = cv2.FONT_HERSHEY_SIMPLEX


def category_color(category: str) -> tuple[int, int, int]:
    """Deterministic bright RGB colour of a category name (hue from its CRC-32)."""
    hue = (zlib.crc32(category.encode('utf-8')) % 360) / 360.0
    r, g, b = colorsys.hsv_to_rgb(hue, 0.85, 1.0)
    return round(r * 255), round(g * 255), round(b * 255)


def project_cuboid_edges(
    box: Cuboid,
    camera: PinholeCamera,
    r_tilt: np.ndarray,
    *,
    near_m: float = 0.05,
) -> np.ndarray:
    """(M, 2, 2) float64 0-based pixel (u, v) end points of the box edges in front of the camera.

    Edges are clipped to optical depth ``z >= near_m``; edges wholly behind it are dropped, so
    M <= 12. Points are not clipped to the image.
    """
    if not near_m > 0:
        raise InputError(f'near_m: expected > 0, got {near_m}')
    optical = upright_to_optical(box.corners(), r_tilt)
    segments = []
    for i, j in CUBOID_EDGES:
        a, b = optical[i], optical[j]
        if a[2] < near_m and b[2] < near_m:
            continue
        if a[2] < near_m or b[2] < near_m:
            t = (near_m - a[2]) / (b[2] - a[2])
            cut = a + t * (b - a)
            a, b = (cut, b) if a[2] < near_m else (a, cut)
        segments.append((a, b))
    if not segments:
        return np.zeros((0, 2, 2))
    ends = np.array(segments).reshape(-1, 3)
    u = camera.fx * ends[:, 0] / ends[:, 2] + camera.cx - 1.0
    v = camera.fy * ends[:, 1] / ends[:, 2] + camera.cy - 1.0
    return np.column_stack([u, v]).reshape(-1, 2, 2)


def _put_label(
    image: np.ndarray,
    text: str,
    origin: tuple[int, int],
    color: tuple[int, ...],
    scale: float = 0.4,
) -> None:
    cv2.putText(image, text, origin, _FONT, scale, (0, 0, 0), 3, cv2.LINE_AA)
    cv2.putText(image, text, origin, _FONT, scale, color, 1, cv2.LINE_AA)


def draw_cuboids(
    rgb: np.ndarray,
    objects: Sequence[Cuboid],
    camera: PinholeCamera,
    r_tilt: np.ndarray,
    *,
    thickness_px: int = 2,
    label: bool = True,
) -> np.ndarray:
    """Copy of an (h, w, 3) uint8 image with the boxes' 12 edges drawn in category colours.

    The image may be a resized version of the camera's W x H image: projections are scaled by
    ``w / W`` and ``h / H`` (pixel centres kept aligned). Each box is labelled with its category
    at its highest visible projected corner.
    """
    check_shape('rgb', rgb, (None, None, 3))
    check_dtype('rgb', rgb, [np.uint8])
    out = np.ascontiguousarray(rgb).copy()
    h, w = out.shape[:2]
    scale = np.array([w / camera.width_px, h / camera.height_px])
    shift = 4  # sub-pixel end points for cv2.line
    for box in objects:
        ends = project_cuboid_edges(box, camera, r_tilt)
        if len(ends) == 0:
            continue
        ends = (ends + 0.5) * scale - 0.5
        color = category_color(box.category)
        for a, b in np.rint(ends * (1 << shift)).astype(np.int64):
            cv2.line(
                out,
                (int(a[0]), int(a[1])),
                (int(b[0]), int(b[1])),
                color,
                thickness_px,
                cv2.LINE_8,
                shift,
            )
        points = ends.reshape(-1, 2)
        inside = points[
            (points[:, 0] >= 0) & (points[:, 0] < w) & (points[:, 1] >= 0) & (points[:, 1] < h)
        ]
        if label and len(inside):
            top = inside[np.argmin(inside[:, 1])]
            x = int(np.clip(top[0], 0, max(w - 40, 0)))
            y = int(np.clip(top[1] - 4, 10, h - 2))
            _put_label(out, box.category, (x, y), color)
    return out


def colorize_depth(
    depth_mm: np.ndarray,
    *,
    min_depth_m: float = 0.5,
    max_depth_m: float = 6.0,
) -> np.ndarray:
    """(H, W) uint16 depth in mm -> (H, W, 3) uint8 RGB (turbo: near blue, far red; 0 = black).

    The fixed range makes tiles of different frames comparable; depths outside it saturate.
    """
    check_shape('depth_mm', depth_mm, (None, None))
    check_dtype('depth_mm', depth_mm, [np.uint16])
    if not max_depth_m > min_depth_m:
        raise InputError(f'expected max_depth_m > min_depth_m, got {min_depth_m}, {max_depth_m}')
    metres = depth_mm.astype(np.float64) / 1000.0
    level = np.clip((metres - min_depth_m) / (max_depth_m - min_depth_m), 0.0, 1.0)
    bgr = cv2.applyColorMap(np.rint(level * 255).astype(np.uint8), cv2.COLORMAP_TURBO)
    rgb = bgr[..., ::-1].copy()
    rgb[depth_mm == 0] = 0
    return rgb


def frame_tile(frame: SunRgbdFrame, *, tile_width_px: int = 320) -> np.ndarray:
    """(h + caption, 2 * tile_width_px, 3) uint8: RGB with boxes | coloured depth, name below.

    Both panels are the frame scaled to ``tile_width_px`` wide (aspect ratio kept).
    """
    if tile_width_px < 16:
        raise InputError(f'tile_width_px: expected >= 16, got {tile_width_px}')
    cam = frame.camera
    height = max(round(cam.height_px * tile_width_px / cam.width_px), 1)
    size = (tile_width_px, height)
    rgb = cv2.resize(frame.rgb, size, interpolation=cv2.INTER_AREA)
    rgb = draw_cuboids(rgb, frame.objects, cam, frame.r_tilt)
    depth = cv2.resize(frame.depth_mm, size, interpolation=cv2.INTER_NEAREST)
    tile = np.zeros((height + _CAPTION_PX, 2 * tile_width_px, 3), dtype=np.uint8)
    tile[:height, :tile_width_px] = rgb
    tile[:height, tile_width_px:] = colorize_depth(depth)
    caption = f'{frame.name}  ({len(frame.objects)} boxes)'
    while len(caption) > 4 and cv2.getTextSize(caption, _FONT, 0.45, 1)[0][0] > tile.shape[1] - 8:
        caption = '...' + caption[4:]
    cv2.putText(
        tile, caption, (4, height + _CAPTION_PX - 6), _FONT, 0.45, (255, 255, 255), 1, cv2.LINE_AA
    )
    return tile


def contact_sheet(
    frames: Sequence[SunRgbdFrame],
    *,
    columns: int = 4,
    tile_width_px: int = 320,
) -> np.ndarray:
    """(H, W, 3) uint8 grid of :func:`frame_tile` tiles, row by row, ``columns`` per row.

    Tiles of frames with different aspect ratios are top-aligned in cells of the tallest tile.
    """
    if not frames:
        raise InputError('frames: expected at least one frame, got none')
    if columns < 1:
        raise InputError(f'columns: expected >= 1, got {columns}')
    tiles = [frame_tile(f, tile_width_px=tile_width_px) for f in frames]
    cols = min(columns, len(tiles))
    rows = math.ceil(len(tiles) / cols)
    cell_h = max(t.shape[0] for t in tiles) + _GAP_PX
    cell_w = tiles[0].shape[1] + _GAP_PX
    sheet = np.full((rows * cell_h + _GAP_PX, cols * cell_w + _GAP_PX, 3), _BACKGROUND, np.uint8)
    for index, tile in enumerate(tiles):
        top = _GAP_PX + (index // cols) * cell_h
        left = _GAP_PX + (index % cols) * cell_w
        sheet[top : top + tile.shape[0], left : left + tile.shape[1]] = tile
    return sheet
