"""Local refinement of detected cuboids: a coordinate ascent of the model's own score."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from cog_ros.core.camera import PinholeCamera
from cog_ros.core.cog.descriptor import cuboid_features
from cog_ros.core.cog.detector import CogModel
from cog_ros.core.cog.hypotheses import SizeTemplates
from cog_ros.core.cog.params import CogParams
from cog_ros.core.cog.refinement import RefinementParams, refine_cuboids
from cog_ros.core.cog.scene_features import SceneFeatures, prepare_scene
from cog_ros.core.cog.synthetic_box import render_box_scene
from cog_ros.core.errors import InputError
from cog_ros.core.scene3d import Cuboid

PARAMS = CogParams()
CAMERA = PinholeCamera.from_intrinsics(
    np.array([[300.0, 0.0, 159.5], [0.0, 300.0, 119.5], [0.0, 0.0, 1.0]]), 320, 240
)
# optical (x right, y down, z forward) -> level upright (x right, y forward, z up), pitched 15°
_C, _S = np.cos(np.radians(-15)), np.sin(np.radians(-15))
R_UPRIGHT = np.array([[1.0, 0, 0], [0, _C, -_S], [0, _S, _C]]) @ np.array(
    [[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]]
)
FLOOR_Z = -1.3
TRUTH = Cuboid('dresser', [0.2, 2.6, FLOOR_Z + 0.45], [0.55, 1.1, 0.9], 2.0)


@pytest.fixture(scope='module')
def scene() -> SceneFeatures:
    rgb, depth = render_box_scene(TRUTH, CAMERA, R_UPRIGHT, floor_z_m=FLOOR_Z)
    return prepare_scene(rgb, depth, CAMERA, R_UPRIGHT, params=PARAMS)


@pytest.fixture(scope='module')
def model(scene: SceneFeatures) -> CogModel:
    """Weights = the truth's own descriptor (whether refinement improves the fit of real
    models is measured by ``cog-ros eval detection``, not here)."""
    grown = replace(TRUTH, size_m=TRUTH.size_m * 1.04)
    w = cuboid_features(scene, [grown], params=PARAMS)[0].astype(np.float64)
    return CogModel('dresser', w, SizeTemplates('dresser', [TRUTH.size_m]), PARAMS)


def test_refinement_climbs_the_model_score_and_keeps_the_box_on_the_floor(
    scene: SceneFeatures, model: CogModel
) -> None:
    size = TRUTH.size_m * np.array([1.0, 0.8, 1.0])
    center = TRUTH.center_m + np.array([0.08, -0.06, 0.0])
    start = Cuboid('dresser', center, size, TRUTH.yaw_rad + 0.09)
    start_score = float(cuboid_features(scene, [start], params=PARAMS)[0] @ model.w)
    (refined,) = refine_cuboids(scene, model, [start], params=RefinementParams(iterations=4))
    assert refined.score > start_score
    assert refined.score == pytest.approx(
        float(cuboid_features(scene, [refined], params=PARAMS)[0] @ model.w), rel=1e-5
    )
    assert not np.allclose(refined.size_m, start.size_m)  # it moved off the start
    bottom = refined.center_m[2] - refined.size_m[2] / 2
    assert bottom == pytest.approx(FLOOR_Z)  # still standing on the floor


def test_no_iterations_or_no_boxes_change_nothing(scene: SceneFeatures, model: CogModel) -> None:
    box = replace(TRUTH, score=3.0)
    assert refine_cuboids(scene, model, [box], params=RefinementParams(iterations=0)) == [box]
    assert refine_cuboids(scene, model, []) == []
    with pytest.raises(InputError, match="'dresser' boxes only"):
        refine_cuboids(scene, model, [replace(TRUTH, category='bed')])
