"""What the scene-flow cascade returns: the estimate and the estimate after each stage."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cog_ros.core.scene_flow.ego_motion import EgoMotion
from cog_ros.core.scene_flow.object_motion import ObjectMotion


@dataclass(frozen=True, slots=True, eq=False)
class StageEstimate:
    """What the cascade estimated after one stage (for per-stage evaluation).

    ``name``: one of :data:`cog_ros.core.scene_flow.cascade.STAGES`; arrays as in
    :class:`SceneFlow`, in the reference image; ``seconds``: compute time of this stage alone
    (wall clock, this process).
    """

    name: str
    disparity_0: np.ndarray
    disparity_1_ref: np.ndarray
    flow: np.ndarray
    seconds: float


@dataclass(frozen=True, slots=True, eq=False)
class SceneFlow:
    """One frame pair, everything in the reference (first left) image.

    Attributes:
        disparity_0, disparity_1: (H, W) float32 disparities of the two pairs, NaN invalid.
        disparity_1_ref: (H, W) float32 second-frame disparity of each reference pixel (KITTI
            ``disp_1``).
        flow: (H, W, 2) float32 flow from the first to the second left image.
        moving: (H, W) bool pixels judged to move independently (cascade), else all False.
        ego_motion: the camera motion (cascade, when one was found), else None.
        objects: the rigid motions of the large moving segments (cascade).
        stages: the estimate after each stage that ran, in order (the last one is this result).
        moving_next: (H, W) bool pixels of the *second* left image judged moving (the cascade's
            last pass without an instance map, when something moves: the segmentation s⁽²⁾
            the mask refinement links to), else None.
    """

    disparity_0: np.ndarray
    disparity_1: np.ndarray
    disparity_1_ref: np.ndarray
    flow: np.ndarray
    moving: np.ndarray
    ego_motion: EgoMotion | None
    objects: tuple[ObjectMotion, ...] = ()
    stages: tuple[StageEstimate, ...] = ()
    moving_next: np.ndarray | None = None
