"""Per-window extras of the first-stage descriptor: view-to-camera and scene-layout RBFs.

The view-to-camera RBFs (thesis §3.3.1) describe how a cuboid faces the camera. The scene-layout
RBFs (thesis §3.3.1, "Scene Layout Feature"; with ``CogParams.layout_rbf``) describe where it
stands in the room: the distance from its centre to the nearest wall and ``|cos|`` of the angle
between its heading and that wall. The thesis takes the walls of its Manhattan-voxel layout; here
they are those of the room box the detector's pipeline already estimates from the same points
(:func:`~cog_ros.core.layout.room_box.estimate_room_box`, the walls the context cascade uses), so
the first stage needs no layout model. Layout in :mod:`cog_ros.core.cog.params`.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from cog_ros.core.cog.binning import view_to_camera
from cog_ros.core.cog.context import wall_distance_and_cosine
from cog_ros.core.cog.params import (
    LAYOUT_COSINE_CENTERS,
    LAYOUT_DISTANCE_CENTERS_M,
    LAYOUT_RBF_DIM,
    VIEW_RBF_CENTERS,
    CogParams,
)
from cog_ros.core.cog.scene_features import SceneFeatures
from cog_ros.core.layout.room_box import estimate_room_box
from cog_ros.core.scene3d import RoomLayout

LAYOUT_RBF_SIGMA_M = 0.5
LAYOUT_COSINE_SIGMA = 0.5


@lru_cache(maxsize=2)
def scene_room(scene: SceneFeatures) -> RoomLayout | None:
    """The room box of the scene's points (None: too few points or too flat a cloud).

    Estimated once per scene (scenes are immutable and hash by identity; the last two are
    remembered), so the grids, the exact descriptors, refinement and the cascade of one frame
    share one estimate."""
    return estimate_room_box(scene.points_m).layout


def layout_rbfs(centers_m: np.ndarray, yaw_rad: np.ndarray, room: RoomLayout | None) -> np.ndarray:
    """(M, 17) float32 scene-layout RBFs of cuboids at (M, 3) ``centers_m`` with (M,) headings
    (module docstring); zeros without a room."""
    out = np.zeros((len(centers_m), LAYOUT_RBF_DIM), np.float32)
    if room is None or len(centers_m) == 0:
        return out
    distance, cosine = wall_distance_and_cosine(
        np.asarray(centers_m, np.float64)[:, :2], np.asarray(yaw_rad, np.float64), room
    )
    k = len(LAYOUT_DISTANCE_CENTERS_M)
    out[:, :k] = np.exp(
        -((distance[:, None] - LAYOUT_DISTANCE_CENTERS_M) ** 2) / (2 * LAYOUT_RBF_SIGMA_M**2)
    )
    out[:, k:] = np.exp(
        -((cosine[:, None] - LAYOUT_COSINE_CENTERS) ** 2) / (2 * LAYOUT_COSINE_SIGMA**2)
    )
    return out


def window_extras(
    centers_m: np.ndarray, yaw_rad: np.ndarray, room: RoomLayout | None, *, params: CogParams
) -> np.ndarray:
    """(M, ``params.extras_dim``) float32: the view-to-camera RBFs, then (``layout_rbf``) the
    scene-layout RBFs of ``room``."""
    view = view_to_camera(centers_m, yaw_rad, sigma=params.view_rbf_sigma).astype(np.float32)
    if not params.layout_rbf:
        return view
    return np.concatenate([view, layout_rbfs(centers_m, yaw_rad, room)], axis=1)


def mirrored_extras(extras: np.ndarray) -> np.ndarray:
    """The extras of windows turned by π, in reversed window order (``mirrored_grid``): the
    view input is negated (its RBF centres are symmetric, so that block reverses); distance and
    ``|cos|`` to the nearest wall do not change."""
    out = np.array(extras[::-1])
    views = len(VIEW_RBF_CENTERS)
    out[:, :views] = out[:, :views][:, ::-1]
    return out
