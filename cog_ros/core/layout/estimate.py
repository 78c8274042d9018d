"""One entry point for the three room-layout estimators (what ``layout_node`` runs and
``cog-ros eval layout`` measures): the heuristic box, the plane fit, the learned model."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from cog_ros.core.camera import PinholeCamera
from cog_ros.core.layout.learned import LayoutModel, LayoutPrediction, predict_layout
from cog_ros.core.layout.plane_fit import PlaneFitParams, fit_room_planes_from_depth
from cog_ros.core.layout.room_box import (
    RoomBoxParams,
    RoomBoxResult,
    estimate_room_box_from_depth,
)
from cog_ros.core.scene3d import Cuboid

LAYOUT_METHODS = ('heuristic', 'planefit', 'manhattan')
LayoutEstimator = RoomBoxParams | PlaneFitParams | LayoutModel


def estimate_layout(
    depth_m: np.ndarray,
    camera: PinholeCamera,
    r_upright_optical: np.ndarray,
    estimator: LayoutEstimator,
    objects: Sequence[Cuboid] | None = None,
) -> RoomBoxResult | LayoutPrediction:
    """The room of a depth frame by ``estimator``'s method (its ``layout`` None: ``reason``);
    ``objects``: detected boxes (upright frame), the context of a second-stage learned model
    (the other methods ignore them)."""
    if isinstance(estimator, LayoutModel):
        return predict_layout(depth_m, camera, r_upright_optical, estimator, objects)
    if isinstance(estimator, PlaneFitParams):
        return fit_room_planes_from_depth(depth_m, camera, r_upright_optical, params=estimator)
    return estimate_room_box_from_depth(depth_m, camera, r_upright_optical, params=estimator)
