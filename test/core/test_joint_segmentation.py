"""Joint two-frame segmentation (thesis §4.3): exact inference over both frames, the decoupled
limit, the link, and S-SVM learning."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from cog_ros.core.scene_flow.joint_segmentation import (
    SecondFrame,
    joint_features,
    joint_problem,
    refine_jointly,
    second_frame,
    solve_joint,
    train_joint_weights,
)
from cog_ros.core.scene_flow.segment_crf import (
    CrfSettings,
    SecondFrameCue,
    crf_problem,
    solve_crf,
)

SETTINGS = CrfSettings(
    margin_px=12, distance_scale_px=3.0, sigma_img=30.0, sigma_disp_px=2.0, band_px=1000.0
)
SHIFT = (3, 7)  # (rows, columns) the object moves between the frames


def _frame(flow_shift: tuple[int, int], shape: tuple[int, int], cue: np.ndarray | None = None):
    h, w = shape
    flow = np.zeros((h, w, 2), np.float32)
    flow[..., 0], flow[..., 1] = flow_shift[1], flow_shift[0]
    linked = np.full(shape, -1, np.int8) if cue is None else cue
    return flow, SecondFrameCue(linked, np.zeros(shape, np.float32))


def _pair(rng: np.random.Generator, *, miss_px: int = 0):
    """A red box on a textured background, moved by SHIFT in the second image. ŝ⁽¹⁾ is the box
    shifted by a few pixels; ŝ⁽²⁾ the moved box missing its left ``miss_px`` columns."""
    h, w = 90, 160
    top, left = int(rng.integers(20, 35)), int(rng.integers(30, 60))
    images, boxes = [], []
    for dy, dx in ((0, 0), SHIFT):
        image = rng.integers(60, 140, (h, w, 3)).astype(np.uint8)
        image[..., 0] //= 2
        box = np.zeros((h, w), bool)
        box[top + dy : top + dy + 30, left + dx : left + dx + 60] = True
        colour = rng.normal((200, 30, 30), 10, (int(box.sum()), 3))
        image[box] = colour.clip(0, 255).astype(np.uint8)
        images.append(image)
        boxes.append(box)
    disparity = [np.where(b, 20.0, 8.0).astype(np.float32) for b in boxes]
    dy, dx = (int(v) for v in rng.integers(-4, 5, 2))
    initial_1 = np.roll(boxes[0], (dy, dx), axis=(0, 1))
    initial_2 = boxes[1].copy()
    initial_2[:, : left + SHIFT[1] + miss_px] = False
    flow, cue = _frame(SHIFT, (h, w))
    frame = second_frame(images[1], disparity[1], initial_2, flow, cue)
    return images[0], disparity[0], initial_1, boxes, frame


def _energy(problem, first, second, lam) -> float:
    return float(joint_features(problem, first, second) @ lam)


@pytest.mark.parametrize('seed', range(12))
def test_the_cut_is_the_exact_joint_minimum(seed: int) -> None:
    """Tiny frames (2 x 3 px each, some pixels fixed): the cut's energy equals the minimum over
    every labeling of both frames."""
    rng = np.random.default_rng(seed)
    shape = (2, 3)
    images = [rng.integers(0, 255, (*shape, 3)).astype(np.uint8) for _ in range(2)]
    disparities = [rng.uniform(5, 9, shape).astype(np.float32) for _ in range(2)]
    mask_1, mask_2 = rng.random(shape) < 0.5, rng.random(shape) < 0.5
    mask_1[0, 0] = mask_2[1, 2] = True
    rows, cols = np.mgrid[0:2, 0:3]
    flow = np.stack([rng.integers(0, 3, shape) - cols, rng.integers(0, 2, shape) - rows], -1)
    flow = flow.astype(np.float32)
    flow[1, 0] = (5.0, 0.0)  # one match leaves the image: no link
    cue = SecondFrameCue(np.full(shape, -1, np.int8), rng.random(shape).astype(np.float32))
    frame = second_frame(images[1], disparities[1], mask_2, flow, cue)
    settings = CrfSettings(
        margin_px=5, distance_scale_px=1.0, sigma_img=50.0, sigma_disp_px=2.0,
        band_px=float(rng.choice([0.9, 100.0])),
    )  # fmt: skip
    problem = joint_problem(images[0], mask_1, disparities[0], frame, settings)
    assert problem is not None and problem.link_first.size > 0
    # Submodular weights: non-negative edges, lambda_8 + lambda_9 >= 2 (lambda_10 + lambda_11 c).
    lam = np.concatenate(
        [rng.normal(0, 1, 4), rng.uniform(0, 1, 3), rng.uniform(0, 1, 2), -rng.uniform(0, 1, 2)]
    )
    s1, s2 = solve_joint(problem, lam)
    best = np.inf
    n1 = problem.first.pixels
    for bits in itertools.product((False, True), repeat=problem.pixels):
        a = np.array(bits[:n1]).reshape(problem.first.initial.shape)
        b = np.array(bits[n1:]).reshape(problem.second.initial.shape)
        if (a != problem.first.initial)[problem.first.fixed].any():
            continue
        if (b != problem.second.initial)[problem.second.fixed].any():
            continue
        best = min(best, _energy(problem, a, b, lam))
    assert _energy(problem, s1, s2, lam) == pytest.approx(best, abs=1e-2)


def test_without_temporal_weights_the_frames_decouple() -> None:
    image, disparity, initial, _, frame = _pair(np.random.default_rng(3), miss_px=6)
    problem = joint_problem(image, initial, disparity, frame, SETTINGS)
    assert problem is not None
    lam = np.array([1.0, 0.5, 1.0, -0.8, 0.1, 1.5, 0.3, 0.0, 0.0, 0.0, 0.0])
    s1, s2 = solve_joint(problem, lam)
    alone_1 = crf_problem(image, initial, disparity, SETTINGS)
    assert (s1 == solve_crf(alone_1, lam)).all()
    assert (s2 == solve_crf(problem.second, lam)).all()


def test_a_strong_link_carries_the_first_mask_into_the_second_frame() -> None:
    """ŝ⁽²⁾ misses 20 columns of the moved box, ŝ⁽¹⁾ is the whole box: with weak unaries and a
    strong link (dropping a pixel costs more than adding one), s⁽²⁾ becomes the first mask moved
    by the flow; with the link off it stays ŝ⁽²⁾."""
    image, disparity, _, boxes, frame = _pair(np.random.default_rng(4), miss_px=20)
    lam = np.array([0.3, 0.0, 0.1, 0.0, 0.0, 0.0, 0.0, 5.0, 5.0, -1.0, 0.0])
    found = refine_jointly(image, boxes[0], disparity, frame, lam, SETTINGS)
    assert found is not None
    s1, s2 = found
    assert (s1 == boxes[0]).all()
    assert (s2 == boxes[1]).all()
    assert not (frame.segmentation == boxes[1]).all()
    lam[7:] = 0.0
    unlinked = refine_jointly(image, boxes[0], disparity, frame, lam, SETTINGS)
    assert unlinked is not None and (unlinked[1] == frame.segmentation).all()


def test_nothing_to_infer_jointly_without_a_second_segmentation() -> None:
    image, disparity, initial, _, frame = _pair(np.random.default_rng(5))
    empty = SecondFrame(
        frame.image, frame.disparity, np.zeros_like(frame.segmentation), frame.match_rows,
        frame.match_cols, frame.cue,
    )  # fmt: skip
    assert refine_jointly(image, initial, disparity, empty, np.ones(11), SETTINGS) is None
    assert refine_jointly(image, initial & False, disparity, frame, np.ones(11), SETTINGS) is None


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum() / (a | b).sum())


def test_learned_weights_fix_both_frames() -> None:
    pairs = [_pair(np.random.default_rng(seed), miss_px=8) for seed in range(40, 50)]
    examples = []
    for image, disparity, initial, boxes, frame in pairs[:6]:
        problem = joint_problem(image, initial, disparity, frame, SETTINGS)
        assert problem is not None
        first, second = problem.first, problem.second
        examples.append(
            (problem, boxes[0][first.rows, first.cols], boxes[1][second.rows, second.cols])
        )
    weights, result = train_joint_weights(
        examples, lam=1e-3, max_epochs=20, rng=np.random.default_rng(0)
    )
    assert result.duality_gaps[-1] < result.duality_gaps[0]
    before, after = [], []
    for image, disparity, initial, boxes, frame in pairs[6:]:  # held out
        found = refine_jointly(image, initial, disparity, frame, weights, SETTINGS)
        assert found is not None
        before += [_iou(initial, boxes[0]), _iou(frame.segmentation, boxes[1])]
        after += [_iou(found[0], boxes[0]), _iou(found[1], boxes[1])]
    assert np.mean(before) < 0.88 and np.mean(after) > 0.97
