"""Segmentation refinement of a moving segment: GrabCut on colour, gated by disparity, then the
thesis' CRF."""

from __future__ import annotations

import numpy as np
import pytest

from cog_ros.core.errors import InputError
from cog_ros.core.scene_flow.segment_refinement import (
    SegmentRefinementParams,
    refine_instance_map,
    refine_segment,
)


def _scene(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A textured grey-green background and a red car-like box 40 x 100 px at 20 px disparity
    (background at 8 px)."""
    image = rng.integers(60, 140, (120, 260, 3)).astype(np.uint8)
    image[..., 0] //= 2  # greenish background
    car = np.zeros((120, 260), bool)
    car[40:80, 80:180] = True
    image[car] = rng.normal((200, 30, 30), 10, (int(car.sum()), 3)).clip(0, 255).astype(np.uint8)
    disparity = np.where(car, 20.0, 8.0).astype(np.float32)
    return image, car, disparity


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum() / (a | b).sum())


def test_a_partial_segment_grows_to_the_object_and_stays_off_the_background() -> None:
    image, car, disparity = _scene(np.random.default_rng(0))
    partial = np.zeros_like(car)
    partial[45:75, 85:140] = True  # where optical flow happened to be trusted
    wide = SegmentRefinementParams(margin_px=50)
    refined = refine_segment(image, partial, disparity, params=wide)
    assert _iou(partial, car) < 0.5 and _iou(refined, car) > 0.95
    assert not (refined & ~car).any() or (refined & ~car).sum() < 0.01 * car.sum()
    grey = refine_segment(image[..., 1].copy(), partial, disparity, params=wide)  # mono8 works
    assert grey.shape == car.shape and grey.dtype == bool


def test_the_disparity_gate_and_the_off_switch() -> None:
    image, car, disparity = _scene(np.random.default_rng(1))
    partial = np.zeros_like(car)
    partial[45:75, 85:140] = True
    far = disparity.copy()
    far[40:80, 160:180] = 8.0  # the box's right end is another surface
    gated = SegmentRefinementParams(margin_px=50, crf=False)  # GrabCut and its gate alone
    refined = refine_segment(image, partial, far, params=gated)
    assert not refined[40:80, 160:180].any() and refined[40:80, 80:150].mean() > 0.95
    off = SegmentRefinementParams(iterations=0, crf=False)
    assert refine_segment(image, partial, disparity, params=off) is partial
    assert not refine_segment(image, np.zeros_like(car), disparity).any()
    # The mask grows at most margin_px beyond the segment's box.
    tight = refine_segment(image, partial, disparity, params=SegmentRefinementParams(margin_px=3))
    assert not tight[:, 143:].any() and tight.sum() > 0.8 * partial.sum()


def test_the_crf_after_grabcut_and_alone() -> None:
    image, car, disparity = _scene(np.random.default_rng(2))
    partial = np.zeros_like(car)
    partial[45:75, 85:140] = True
    both = refine_segment(image, partial, disparity, params=SegmentRefinementParams(margin_px=50))
    grabcut = SegmentRefinementParams(margin_px=50, crf=False)
    assert (
        _iou(both, car) > 0.95
        and _iou(refine_segment(image, partial, disparity, params=grabcut), car) > 0.95
    )
    # The CRF alone moves borders near the mask but cannot fill the object far beyond it.
    crf_only = SegmentRefinementParams(margin_px=50, iterations=0)
    alone = refine_segment(image, partial, disparity, params=crf_only)
    assert abs(_iou(alone, car) - _iou(partial, car)) < 0.02
    with pytest.raises(InputError, match='crf_weights: expected 11 values, got 3'):
        SegmentRefinementParams(crf_weights=(1.0, 2.0, 3.0))


def test_a_segmenters_instances_are_refined_without_taking_each_others_pixels() -> None:
    image, car, disparity = _scene(np.random.default_rng(3))
    other = np.zeros_like(car)
    other[40:80, 185:235] = True  # a second, blue object right of the car
    image[other] = (30, 30, 200)
    disparity = np.where(other, 15.0, disparity).astype(np.float32)
    instances = np.zeros(car.shape, np.int32)
    instances[45:75, 85:140] = 7  # the segmenter found part of the car
    instances[other] = 9  # and all of the other object
    params = SegmentRefinementParams(margin_px=50)
    refined = refine_instance_map(image, instances, disparity, params=params, min_px=100)
    assert _iou(instances == 7, car) < 0.5 and _iou(refined == 7, car) > 0.95
    np.testing.assert_array_equal(refined == 9, other)  # kept, and not taken by the car
    small = refine_instance_map(image, instances, disparity, params=params, min_px=10**6)
    np.testing.assert_array_equal(small, instances)  # instances below min_px stay as they are
