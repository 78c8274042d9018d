"""Visibility features of layout hypotheses: how much observed free space a room would cut off.

Not in the thesis (its layout features are the Manhattan voxels alone); added because the space
the camera saw through — in front of every observed surface — must lie inside the room (but for
windows, open doors and mirrors), and the free-space IoU the layout is judged by counts exactly
those voxels. The *observed free voxels* of a frame are the free-space IoU's voxels
(:func:`cog_ros.core.metrics.layout.frustum_voxels`, 0.1 m cubes) whose pixel has a depth
and that lie more than half a voxel in front of it. For a hypothesis, of those between its floor
and ceiling: the share beyond each wall (left, right, front, back) and the share beyond it by
more than ``margin_m`` (0.3 m): 8 numbers, each a count along one axis (sorted coordinates, one
``searchsorted`` per wall), so all hypotheses of a frame cost O(K log N).
"""

from __future__ import annotations

import numpy as np

from cog_ros.core.camera import PinholeCamera
from cog_ros.core.errors import check_shape
from cog_ros.core.layout.hypotheses import LayoutHypotheses, orientation_axes
from cog_ros.core.metrics.layout import FreeSpaceParams, frustum_voxels

VISIBILITY_DIM = 8
MARGIN_M = 0.3
# The free-space IoU's voxels (0.1 m): 0.2 m cubes would cost a fifth but lose 0.2 points of
# held-out free-space IoU (92.95 against 93.14).
VISIBILITY_SPACE = FreeSpaceParams()


def observed_free_voxels(
    depth_m: np.ndarray,
    camera: PinholeCamera,
    r_upright_optical: np.ndarray,
    *,
    params: FreeSpaceParams = VISIBILITY_SPACE,
) -> np.ndarray:
    """(N, 3) upright centres of the voxels seen to be empty (module docstring)."""
    centres, z, observed = frustum_voxels(depth_m, camera, r_upright_optical, params=params)
    with np.errstate(invalid='ignore'):
        free = z < observed - params.voxel_m / 2  # False where nothing was observed
    return centres[free]


def visibility_features(
    hyps: LayoutHypotheses, free_voxels_m: np.ndarray, *, margin_m: float = MARGIN_M
) -> np.ndarray:
    """(K, 8) float32: per wall (left, right, front, back) the share of the observed free voxels
    (between floor and ceiling) beyond it, then beyond it by more than ``margin_m``."""
    check_shape('free_voxels_m', free_voxels_m, (None, 3))
    z = free_voxels_m[:, 2]
    voxels = free_voxels_m[(z >= hyps.floor_z_m) & (z <= hyps.ceiling_z_m)]
    out = np.zeros((len(hyps), VISIBILITY_DIM), np.float32)
    if not len(voxels):
        return out
    for k in np.unique(hyps.orientation):
        rows = np.flatnonzero(hyps.orientation == k)
        side, forward = orientation_axes(float(hyps.yaw_rad[rows[0]]))
        u, v = np.sort(voxels[:, :2] @ side), np.sort(voxels[:, :2] @ forward)
        n = len(voxels)
        for wall, (coordinate, walls, sign) in enumerate(
            ((u, hyps.u0_m, -1), (u, hyps.u1_m, 1), (v, hyps.v1_m, 1), (v, hyps.v0_m, -1))
        ):
            for column, margin in ((2 * wall, 0.0), (2 * wall + 1, margin_m)):
                limit = walls[rows] + sign * margin
                if sign < 0:  # beyond = below the wall
                    beyond = np.searchsorted(coordinate, limit, side='left')
                else:
                    beyond = n - np.searchsorted(coordinate, limit, side='right')
                out[rows, column] = beyond / n
    return out
