"""The silhouette cost of thesis Eq. 4.10 and the motion refit it triggers."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from cog_ros.core.camera import StereoCamera
from cog_ros.core.scene_flow.ego_motion import points_at
from cog_ros.core.scene_flow.silhouette import (
    SilhouetteParams,
    chamfer_map,
    fit_to_silhouette,
    project_mask,
    silhouette_cost,
)

STEREO = StereoCamera.from_focal_baseline(720.0, 0.54, 310.0, 95.0, 620, 190)
SHAPE = (190, 620)
BOX = (slice(70, 150), slice(200, 320))
DISPARITY_PX = 30.0  # the object, fronto-parallel: Z = f b / d = 12.96 m
DEPTH_M = 720.0 * 0.54 / DISPARITY_PX
TRUE_T = np.array([1.2, 0.0, 0.0])  # metres: 1.2 * 720 / 12.96 = 66.7 px to the right
SHIFT_PX = 67


def _texture(rng: np.random.Generator, shape: tuple[int, int]) -> np.ndarray:
    noise = cv2.GaussianBlur(rng.uniform(0, 255, shape).astype(np.float32), (0, 0), 1.5)
    return cv2.normalize(noise, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)


def _scene(seed: int):
    """A static textured wall and a textured box that moves TRUE_T (SHIFT_PX to the right)."""
    rng = np.random.default_rng(seed)
    wall = _texture(rng, SHAPE)
    box = _texture(rng, (BOX[0].stop - BOX[0].start, BOX[1].stop - BOX[1].start))
    grey_0, grey_1 = wall.copy(), wall.copy()
    grey_0[BOX] = box
    moved = (BOX[0], slice(BOX[1].start + SHIFT_PX, BOX[1].stop + SHIFT_PX))
    grey_1[moved] = box
    disparity = np.full(SHAPE, 10.0, np.float32)
    disparity[BOX] = DISPARITY_PX
    mask = np.zeros(SHAPE, bool)
    mask[BOX] = True
    second = np.zeros(SHAPE, bool)
    second[moved] = True
    return grey_0, grey_1, disparity, mask, second


def test_the_cost_is_zero_for_the_same_shape_and_grows_with_the_offset() -> None:
    second = np.zeros(SHAPE, bool)
    second[60:100, 100:200] = True
    costs = [
        silhouette_cost(np.roll(second, k, axis=1), second, alpha=0.5, box_margin_px=10)
        for k in (0, 3, 10, 30)
    ]
    assert costs[0] == 0.0
    assert costs == sorted(costs) and costs[3] > 5 * costs[1]
    # Each term: a moved mask inside S2 pays nothing for its own pixels (alpha = 1).
    inside = np.zeros(SHAPE, bool)
    inside[70:90, 120:180] = True
    assert silhouette_cost(inside, second, alpha=1.0, box_margin_px=10) == 0.0
    assert silhouette_cost(inside, second, alpha=0.0, box_margin_px=10) > 0.0


def test_chamfer_map_is_the_distance_to_the_mask() -> None:
    mask = np.zeros((20, 30), bool)
    mask[10, 5] = True
    distance = chamfer_map(mask)
    assert distance[10, 5] == 0.0 and distance[10, 15] == pytest.approx(10.0, abs=0.2)


def test_the_true_motion_projects_the_mask_onto_its_second_frame_shape() -> None:
    _, _, disparity, mask, second = _scene(0)
    ys, xs = np.nonzero(mask)
    points = points_at(xs, ys, disparity[ys, xs].astype(np.float64), STEREO)
    moved = project_mask(points, np.eye(3), TRUE_T, STEREO)
    assert np.count_nonzero(moved ^ second) < 0.03 * second.sum()


def test_a_wrong_motion_is_refitted_to_the_silhouette() -> None:
    grey_0, grey_1, disparity, mask, second = _scene(1)
    wrong = TRUE_T + np.array([-0.8, 0.1, 0.0])  # what a flow that lost the object gives
    fit = fit_to_silhouette(
        mask, disparity, second, np.eye(3), wrong, STEREO, greys=(grey_0, grey_1),
        params=SilhouetteParams(),
    )  # fmt: skip
    assert fit.cost_before > 0.5 and fit.refitted
    assert fit.cost_after < 0.1 * fit.cost_before
    assert np.abs(fit.t - TRUE_T).max() < 0.1


def test_a_correct_motion_or_a_shape_without_appearance_evidence_is_kept() -> None:
    grey_0, grey_1, disparity, mask, second = _scene(2)
    kept = fit_to_silhouette(
        mask, disparity, second, np.eye(3), TRUE_T, STEREO, greys=(grey_0, grey_1),
        params=SilhouetteParams(),
    )  # fmt: skip
    assert kept.cost_before < 0.5 and not kept.refitted and (kept.t == TRUE_T).all()
    # The second image shows nothing moving: the shape alone does not overrule the flow.
    wrong = TRUE_T + np.array([-0.8, 0.1, 0.0])
    blind = fit_to_silhouette(
        mask, disparity, second, np.eye(3), wrong, STEREO, greys=(grey_0, grey_0),
        params=SilhouetteParams(),
    )  # fmt: skip
    assert blind.cost_before > 0.5 and not blind.refitted and (blind.t == wrong).all()
