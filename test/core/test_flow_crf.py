"""The flow CRF around the motion flow and the out-of-frame flow fusion (thesis §4.2.4)."""

from __future__ import annotations

from dataclasses import replace

import cv2
import numpy as np
import pytest

from cog_ros.core.errors import InputError
from cog_ros.core.scene_flow.flow_bp import grid_offsets
from cog_ros.core.scene_flow.flow_crf import (
    FlowRefinementParams,
    _upsample,
    fuse_flows,
    occluded_pixels,
    refine_flow,
    segment_labels,
)

H, W = 64, 96
PAD = 10
TRUE_FLOW = (3, 1)  # (u, v) px: the second image is the first moved 3 px right, 1 px down


def _texture(seed: int, shape: tuple[int, int] = (H + 2 * PAD, W + 2 * PAD)) -> np.ndarray:
    noise = np.random.default_rng(seed).random(shape).astype(np.float32)
    smooth = cv2.GaussianBlur(noise, (0, 0), 1.0)
    smooth -= smooth.min()
    return (255.0 * smooth / smooth.max()).astype(np.uint8)


def _pair(seed: int) -> tuple[np.ndarray, np.ndarray]:
    """I(p) = J(p + TRUE_FLOW) exactly (integer shift of one texture)."""
    texture = _texture(seed)
    u, v = TRUE_FLOW
    first = texture[PAD : PAD + H, PAD : PAD + W]
    second = texture[PAD - v : PAD - v + H, PAD - u : PAD - u + W]
    return np.ascontiguousarray(first), np.ascontiguousarray(second)


def _flow(u: float, v: float) -> np.ndarray:
    return np.broadcast_to(np.float32([u, v]), (H, W, 2)).copy()


def _epe(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.hypot(a[..., 0] - b[..., 0], a[..., 1] - b[..., 1])


def test_smoke() -> None:
    first, second = _pair(1)
    flow = refine_flow(first, second, _flow(*TRUE_FLOW), np.zeros((H, W), np.int32))
    assert flow.shape == (H, W, 2)
    assert flow.dtype == np.float32
    assert np.isfinite(flow).all()


@pytest.mark.parametrize('seed', [3, 4])
def test_recovers_known_motion(seed: int) -> None:
    """A motion flow 2.2 px off in one region (its disparity was wrong) is corrected there
    and left alone elsewhere."""
    first, second = _pair(seed)
    truth = _flow(*TRUE_FLOW)
    motion = truth.copy()
    region = (slice(16, 48), slice(24, 72))
    motion[region] += np.float32([2.0, -1.0])
    refined = refine_flow(first, second, motion, np.zeros((H, W), np.int32))
    before, after = _epe(motion, truth), _epe(refined, truth)
    assert before[region].mean() > 2.0
    assert after[region].mean() < 0.5
    outside = np.ones((H, W), bool)
    outside[12:52, 20:76] = False  # the region and a band around it
    assert after[outside].mean() < 0.05


@pytest.mark.parametrize('shape', [(1, 30), (2, 2), (5, 3)])
def test_tiny_images(shape: tuple[int, int]) -> None:
    image = _texture(12, shape)
    motion = np.ones((*shape, 2), np.float32)
    segments = np.zeros(shape, np.int32)
    assert refine_flow(image, image, motion, segments).shape == (*shape, 2)
    fused = fuse_flows(image, image, motion + 1, motion, segments)
    assert fused.shape == (*shape, 2)
    assert np.isfinite(fused).all()


def test_static_scene_is_zero() -> None:
    image = _texture(5, (H, W))
    zero = np.zeros((H, W, 2), np.float32)
    refined = refine_flow(image, image, zero, np.zeros((H, W), np.int32))
    assert np.array_equal(refined, zero)


def test_disabled_returns_the_motion_flow() -> None:
    first, second = _pair(6)
    motion = _flow(1.0, 0.0)
    off = replace(FlowRefinementParams(), enabled=False)
    refined = refine_flow(first, second, motion, np.zeros((H, W), np.int32), params=off)
    assert np.array_equal(refined, motion)
    assert refined is not motion


def test_no_smoothness_across_segments() -> None:
    """A thin segment (a pole, 8 px wide) that moves unlike the background keeps its right
    motion flow under a strong eta_2: with smoothness edges to the background around it, the
    CRF would bend its flow towards the background's (2 jumps of 3 px cost more than the
    strip's matching costs), and interpolating across segments would blend in the background's
    correction."""
    texture = _texture(7)
    first = np.ascontiguousarray(texture[PAD : PAD + H, PAD : PAD + W])
    second = np.ascontiguousarray(texture[PAD - 1 : PAD - 1 + H, PAD - 3 : PAD - 3 + W])
    strip = (slice(None), slice(40, 48))
    second[1:, 40:48] = first[:-1, 40:48]  # the strip moves (0, 1), the background (3, 1)
    truth = _flow(*TRUE_FLOW)
    truth[strip] = np.float32([0.0, 1.0])
    segments = np.zeros((H, W), np.int32)
    segments[strip] = 1
    motion = truth.copy()
    motion[segments == 0] += np.float32([2.0, 0.0])  # the background's is off: corrected
    strong = replace(FlowRefinementParams(), eta_2_per_px=30.0, fusion=False)
    refined = refine_flow(first, second, motion, segments, params=strong)
    assert _epe(refined, truth)[4:-4, 40:48].max() < 1e-6  # no correction leaks in either
    assert _epe(refined, truth)[4:-8, 8:32].max() < 1e-6


def test_messages_compare_absolute_flows() -> None:
    """Two grid nodes whose motion flows differ by 2 px: the one without evidence takes the
    *absolute* flow of the other (offset -1 from its own motion flow, not +1 or +3)."""
    radius = 2
    side = 2 * radius + 1
    costs = np.zeros((1, 2, side * side), np.float32)
    costs[0, 0] = 10.0
    costs[0, 0, radius * side + radius + 1] = 0.0  # node 0 prefers offset (+1, 0)
    base = np.float32([[[0.0, 0.0], [2.0, 0.0]]])
    same = np.zeros((1, 2), np.int32)
    offsets = grid_offsets(costs, base, same, np.ones((1, 2), bool), radius, np.float32(1.0), 3)
    assert offsets.tolist() == [[[1.0, 0.0], [-1.0, 0.0]]]


def test_fusion_keeps_motion_flow_out_of_frame() -> None:
    """Pixels whose match leaves the image keep the motion flow (Eq. 4.8's omega_1 term) even
    where the optical flow would match inside the image; inside, the better match wins."""
    first, second = _pair(8)
    truth = _flow(*TRUE_FLOW)
    optical = truth.copy()
    out_of_frame = np.zeros((H, W), bool)
    out_of_frame[:, W - TRUE_FLOW[0] :] = True  # x + 3 > W - 1
    optical[out_of_frame] = np.float32([-5.0, 0.0])  # an interpolation error, lands inside
    motion = truth.copy()
    region = (slice(10, 40), slice(10, 50))
    motion[region] += np.float32([0.0, 4.0])  # the motion flow is wrong here, optical right
    fused = fuse_flows(first, second, optical, motion, np.zeros((H, W), np.int32))
    assert np.array_equal(fused[out_of_frame], motion[out_of_frame])
    assert _epe(fused, truth)[12:38, 12:48].max() < 1e-6


def test_occluded_pixels() -> None:
    """A near surface moving 5 px right over a still far one hides the far pixels it lands on."""
    disparity = np.full((H, W), 10.0, np.float32)
    disparity[20:40, 30:50] = 40.0
    flow = np.zeros((H, W, 2), np.float32)
    flow[20:40, 30:50, 0] = 5.0
    occluded = occluded_pixels(flow, disparity, 1.0)
    expected = np.zeros((H, W), bool)
    expected[20:40, 50:55] = True  # the far pixels under the near surface's new position
    assert np.array_equal(occluded, expected)


def test_occluded_pixels_keep_motion_flow() -> None:
    """With the disparity given, pixels the occlusion check hides keep the motion flow after
    the fusion (they count as out of frame)."""
    first, second = _pair(9)
    truth = _flow(*TRUE_FLOW)
    motion = truth.copy()
    motion[16:48, 24:72] += np.float32([2.5, -2.0])
    disparity = np.full((H, W), 10.0, np.float32)
    disparity[0:8, :] = 50.0  # a near strip ...
    motion[0:8, :, 1] += 20.0  # ... lands on the region (and hides it)
    fused = replace(FlowRefinementParams(), fusion=True)
    refined = refine_flow(
        first, second, motion, np.zeros((H, W), np.int32), disparity=disparity, params=fused
    )
    hidden = occluded_pixels(motion, disparity, 1.0)
    assert hidden[24:28, :90].all()
    assert np.array_equal(refined[hidden], motion[hidden])


def test_occluded_pixels_have_no_data_term() -> None:
    """Background pixels hidden in the second image by a nearer strip (its motion flow lands
    on their matches) see the strip's content there, which here matches 2 px off: the flow CRF
    gives them no data term, so they keep their (right) motion flow."""
    first, second = _pair(11)
    block = (slice(25, 41), slice(33, 64))
    second[block] = second[25:41, 31:62].copy()  # what the hidden pixels see: 2 px off
    truth = _flow(*TRUE_FLOW)
    motion = truth.copy()
    motion[0:16, :, 1] = 25.0  # the near strip lands on rows 25-40, where the block is
    segments = np.zeros((H, W), np.int32)
    segments[0:16] = 1
    disparity = np.full((H, W), 10.0, np.float32)
    disparity[0:16] = 50.0
    crf_only = replace(FlowRefinementParams(), fusion=False)
    refined = refine_flow(first, second, motion, segments, disparity=disparity, params=crf_only)
    assert _epe(refined, truth)[28:36, 36:54].max() < 1e-6
    blind = refine_flow(first, second, motion, segments, params=crf_only)  # no disparity
    assert _epe(blind, truth)[28:36, 36:54].mean() > 1.5


def test_segment_labels() -> None:
    a = np.zeros((H, W), bool)
    a[:10] = True
    b = np.zeros((H, W), bool)
    b[5:15] = True
    labels = segment_labels((H, W), [a, b])
    assert labels.dtype == np.int32
    assert (labels[:5] == 1).all() and (labels[5:15] == 2).all() and (labels[15:] == 0).all()


def test_exception() -> None:
    first, second = _pair(10)
    segments = np.zeros((H, W), np.int32)
    with pytest.raises(InputError, match='motion_flow'):
        refine_flow(first, second, np.zeros((H, W, 3), np.float32), segments)
    with pytest.raises(InputError, match='segments'):
        refine_flow(first, second, _flow(0, 0), np.zeros((H, W + 1), np.int32))
    with pytest.raises(InputError, match='integer'):
        refine_flow(first, second, _flow(0, 0), segments.astype(np.float32))
    with pytest.raises(InputError, match='image_0'):
        refine_flow(first.astype(np.float32), second, _flow(0, 0), segments)
    with pytest.raises(InputError, match='image_1'):
        refine_flow(first, second[:, :-1], _flow(0, 0), segments)
    with pytest.raises(InputError, match='disparity'):
        refine_flow(first, second, _flow(0, 0), segments, disparity=np.zeros((H, 2)))
    with pytest.raises(InputError, match='optical_flow'):
        fuse_flows(first, second, np.zeros((H, W)), _flow(0, 0), segments)
    with pytest.raises(InputError, match='fusion_window_px'):
        FlowRefinementParams(fusion_window_px=4)
    with pytest.raises(InputError, match='census_radius_px'):
        FlowRefinementParams(census_radius_px=4)
    with pytest.raises(InputError, match='downsample'):
        FlowRefinementParams(downsample=0)


def test_edge_aware_upsampling_keeps_each_side_of_an_edge() -> None:
    """Two grid nodes of one segment with different corrections, a grey edge between them: with
    the joint bilateral weights the pixels take their own side's correction, bilinear blends."""
    step, h, w = 4, 4, 8  # nodes at x = 2 and x = 6
    offsets = np.zeros((1, 2, 2), np.float32)
    offsets[0, 1] = (2.0, 0.0)
    valid = np.ones((1, 2), bool)
    node_seg = np.zeros((1, 2), np.int32)
    seg = np.zeros((h, w), np.int32)
    grey = np.zeros((h, w), np.float32)
    grey[:, 4:] = 200.0  # the edge between x = 3 and x = 4
    node_grey = np.array([[0.0, 200.0]], np.float32)
    blended = _upsample(offsets, node_seg, valid, seg, step, grey, node_grey, np.float32(0.0))
    aware = _upsample(offsets, node_seg, valid, seg, step, grey, node_grey, np.float32(10.0))
    assert blended[0, 3, 0] == pytest.approx(0.5) and blended[0, 4, 0] == pytest.approx(1.0)
    assert aware[0, 3, 0] < 0.01 and aware[0, 4, 0] > 1.99
