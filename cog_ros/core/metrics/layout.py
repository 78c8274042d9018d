"""Room-layout metrics: free-space IoU (SUN RGB-D style), 3D room IoU and 2D floor-plan IoU.

All three compare two :class:`~cog_ros.core.scene3d.RoomLayout` s (floor polygon extruded from
floor to ceiling, upright frame: x right, y forward, z up, camera at the origin), in percent.

- **Free-space IoU** (SUN RGB-D [118], Song et al. CVPR 2015, "room layout": the IoU of the
  free space the two layouts imply, as seen by the camera; no toolbox script for it exists, so
  the exact rules are ours and stated here): the space is cut into cubes of ``voxel_m`` (0.1 m)
  aligned with the upright frame at the camera. A voxel counts when its centre lies in the
  camera's view frustum (projects inside the image, depth along the optical axis in
  (0, ``max_depth_m``], default 5.6 m: the depth range of Deep Sliding Shapes' SUN RGB-D
  search space) and not behind an observed surface (its depth is at most the observed depth of
  its pixel + half a voxel; pixels without depth hide nothing). Free space of a layout = the
  counted voxels whose centre is inside it; IoU = |A ∩ B| / |A ∪ B| over them. Clipping to what
  the camera sees hides a room predicted too large behind the walls (those voxels are never
  counted), which is why the two metrics below are reported next to it.
- **3D room IoU**: volume IoU of the two prisms: area(A ∩ B) of the floor polygons times the
  overlap of their [floor, ceiling] intervals, over the union volume.
- **2D floor-plan IoU**: area(A ∩ B) / area(A ∪ B) of the floor polygons.

Polygon areas are measured on a ``grid_m`` (1 cm) raster of cell centres (even-odd rule), exact
to about grid_m × perimeter; a polygon may be non-convex (L-shaped rooms).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cog_ros.core.camera import PinholeCamera
from cog_ros.core.config import param
from cog_ros.core.errors import check_shape
from cog_ros.core.scene3d import RoomLayout


@dataclass(frozen=True, slots=True)
class FreeSpaceParams:
    voxel_m: float = param(0.1, 'edge of the free-space voxels', (0.005, 1.0))
    max_depth_m: float = param(
        5.6, 'voxels deeper than this (optical axis) are not counted', (0.1, 100)
    )


@dataclass(frozen=True, slots=True)
class LayoutScores:
    """The three metrics of one frame, in percent (0-100)."""

    free_space_iou: float
    room_iou_3d: float
    floor_iou_2d: float


def points_in_polygon(xy: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """(N,) bool: which (N, 2) points lie inside the (M, 2) polygon (even-odd rule)."""
    check_shape('xy', xy, (None, 2))
    check_shape('polygon', polygon, (None, 2))
    x, y = xy[:, 0], xy[:, 1]
    inside = np.zeros(len(xy), bool)
    for (x0, y0), (x1, y1) in zip(polygon, np.roll(polygon, -1, axis=0), strict=True):
        if y0 == y1:
            continue
        crosses = (y0 > y) != (y1 > y)
        x_cross = x0 + (y - y0) * (x1 - x0) / (y1 - y0)
        inside ^= crosses & (x < x_cross)
    return inside


def _raster(a: np.ndarray, b: np.ndarray, grid_m: float) -> tuple[np.ndarray, np.ndarray]:
    both = np.concatenate([a, b])
    low, high = both.min(axis=0), both.max(axis=0)
    xs = np.arange(low[0] + grid_m / 2, high[0], grid_m)
    ys = np.arange(low[1] + grid_m / 2, high[1], grid_m)
    cells = np.stack(np.meshgrid(xs, ys, indexing='ij'), axis=-1).reshape(-1, 2)
    return points_in_polygon(cells, a), points_in_polygon(cells, b)


def floor_areas(
    a: RoomLayout, b: RoomLayout, *, grid_m: float = 0.01
) -> tuple[float, float, float]:
    """Areas (m²) of A's floor, B's floor and their intersection."""
    in_a, in_b = _raster(a.floor_polygon_xy_m, b.floor_polygon_xy_m, grid_m)
    cell = grid_m * grid_m
    return float(in_a.sum()) * cell, float(in_b.sum()) * cell, float((in_a & in_b).sum()) * cell


def _iou(inter: float, union: float) -> float:
    return 100.0 * inter / union if union > 0 else 0.0


def floor_iou_2d(a: RoomLayout, b: RoomLayout, *, grid_m: float = 0.01) -> float:
    """2D floor-plan IoU in percent (module docstring)."""
    area_a, area_b, inter = floor_areas(a, b, grid_m=grid_m)
    return _iou(inter, area_a + area_b - inter)


def room_iou_3d(a: RoomLayout, b: RoomLayout, *, grid_m: float = 0.01) -> float:
    """3D room IoU in percent (module docstring)."""
    area_a, area_b, inter = floor_areas(a, b, grid_m=grid_m)
    height_a, height_b = a.ceiling_z_m - a.floor_z_m, b.ceiling_z_m - b.floor_z_m
    overlap = max(0.0, min(a.ceiling_z_m, b.ceiling_z_m) - max(a.floor_z_m, b.floor_z_m))
    inter_v = inter * overlap
    return _iou(inter_v, area_a * height_a + area_b * height_b - inter_v)


def frustum_voxels(
    depth_m: np.ndarray,
    camera: PinholeCamera,
    r_upright_optical: np.ndarray,
    *,
    params: FreeSpaceParams = FreeSpaceParams(),
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The voxels in the view frustum (module docstring): (N, 3) upright-frame centres, their
    (N,) depth along the optical axis and the (N,) observed depth of their pixel (NaN: none)."""
    check_shape('depth_m', depth_m, (camera.height_px, camera.width_px))
    rotation = np.asarray(r_upright_optical, np.float64)
    check_shape('r_upright_optical', rotation, (3, 3))
    u = np.array([0, camera.width_px - 1, 0, camera.width_px - 1], np.float64)
    w = np.array([0, 0, camera.height_px - 1, camera.height_px - 1], np.float64)
    z_far = params.max_depth_m
    corners = np.column_stack(
        [(u - camera.cx) * z_far / camera.fx, (w - camera.cy) * z_far / camera.fy, [z_far] * 4]
    )  # the image corners' rays at the depth limit (as camera.backproject computes them)
    extent = np.concatenate([corners @ rotation.T, np.zeros((1, 3))])
    v = params.voxel_m
    ax, ay, az = (
        np.arange(np.floor(lo / v), np.ceil(hi / v)) * v + v / 2
        for lo, hi in zip(extent.min(axis=0), extent.max(axis=0), strict=True)
    )

    # Pre-select on the grid without forming every centre: optical depth in range and the
    # projection within a pixel of the image (looser than the exact tests below, which then
    # run on the survivors as before).
    def optical_axis(c: int) -> np.ndarray:
        along = ax[:, None, None] * rotation[0, c] + ay[None, :, None] * rotation[1, c]
        return along + az[None, None, :] * rotation[2, c]

    depth = optical_axis(2)
    near = (depth > -1e-9) & (depth <= params.max_depth_m + 1e-9)
    with np.errstate(divide='ignore', invalid='ignore'):
        col = (camera.fx * optical_axis(0) + camera.p[0, 3]) / depth + camera.cx
        row = (camera.fy * optical_axis(1) + camera.p[1, 3]) / depth + camera.cy
    near &= (col > -2) & (col < camera.width_px + 1) & (row > -2) & (row < camera.height_px + 1)
    i, j, k = np.nonzero(near)
    centres = np.column_stack([ax[i], ay[j], az[k]])
    optical = centres @ rotation  # upright -> optical
    z = optical[:, 2]
    keep = (z > 0) & (z <= params.max_depth_m)
    optical, centres, z = optical[keep], centres[keep], z[keep]
    pixels = np.round(camera.project(optical)).astype(np.int64)
    col, row = pixels[:, 0], pixels[:, 1]
    inside = (col >= 0) & (col < camera.width_px) & (row >= 0) & (row < camera.height_px)
    centres, z, col, row = centres[inside], z[inside], col[inside], row[inside]
    observed = np.asarray(depth_m, np.float64)[row, col]
    observed = np.where(np.isfinite(observed) & (observed > 0), observed, np.nan)
    return centres, z, observed


def visible_voxels(
    depth_m: np.ndarray,
    camera: PinholeCamera,
    r_upright_optical: np.ndarray,
    *,
    params: FreeSpaceParams = FreeSpaceParams(),
) -> np.ndarray:
    """(N, 3) upright-frame centres of the voxels the free-space IoU counts (module docstring)
    for a (H, W) depth map in metres (NaN / <= 0: no depth) seen by ``camera``."""
    centres, z, observed = frustum_voxels(depth_m, camera, r_upright_optical, params=params)
    with np.errstate(invalid='ignore'):
        hidden = z > observed + params.voxel_m / 2  # False where nothing was observed
    return centres[~hidden]


def inside_layout(points: np.ndarray, layout: RoomLayout) -> np.ndarray:
    """(N,) bool: which (N, 3) upright points lie inside the room."""
    check_shape('points', points, (None, 3))
    within = (points[:, 2] >= layout.floor_z_m) & (points[:, 2] <= layout.ceiling_z_m)
    within[within] = points_in_polygon(points[within, :2], layout.floor_polygon_xy_m)
    return within


def free_space_iou(voxels: np.ndarray, a: RoomLayout, b: RoomLayout) -> float:
    """Free-space IoU in percent over the counted ``voxels`` (:func:`visible_voxels`)."""
    in_a, in_b = inside_layout(voxels, a), inside_layout(voxels, b)
    return _iou(float((in_a & in_b).sum()), float((in_a | in_b).sum()))


def layout_scores(
    predicted: RoomLayout,
    truth: RoomLayout,
    depth_m: np.ndarray,
    camera: PinholeCamera,
    r_upright_optical: np.ndarray,
    *,
    params: FreeSpaceParams = FreeSpaceParams(),
) -> LayoutScores:
    """All three metrics of one frame (module docstring)."""
    voxels = visible_voxels(depth_m, camera, r_upright_optical, params=params)
    return LayoutScores(
        free_space_iou=free_space_iou(voxels, predicted, truth),
        room_iou_3d=room_iou_3d(predicted, truth),
        floor_iou_2d=floor_iou_2d(predicted, truth),
    )
