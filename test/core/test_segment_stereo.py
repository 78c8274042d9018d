"""Per-segment stereo with depth-domain smoothness (thesis §4.2.2)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from cog_ros.core.camera import StereoCamera
from cog_ros.core.errors import InputError, ShapeError
from cog_ros.core.scene_flow.flow_matching import census_transform
from cog_ros.core.scene_flow.segment_stereo import (
    SegmentStereoParams,
    _census_of,
    refine_segment_disparities,
)

STEREO = StereoCamera.from_focal_baseline(720.0, 0.54, 310.0, 95.0, 620, 190)
SHAPE = (190, 620)
BOX = (slice(60, 150), slice(250, 400))


def _texture(rng: np.random.Generator) -> np.ndarray:
    noise = cv2.GaussianBlur(rng.uniform(0, 255, SHAPE).astype(np.float32), (0, 0), 1.2)
    return cv2.normalize(noise, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)


def _pair(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A slanted textured surface (disparity 20 -> 28 px left to right) seen by a rectified
    pair: right(x - d(x)) = left(x). Returns (left, right, true disparity)."""
    left = _texture(rng)
    ys, xs = np.mgrid[0 : SHAPE[0], 0 : SHAPE[1]].astype(np.float32)
    truth = (20.0 + 8.0 * xs / SHAPE[1]).astype(np.float32)
    # right(u) = left(u + d) where u = x - d; d varies slowly, so d(u) ~ d(x).
    right = cv2.remap(left, xs + truth, ys, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
    rgb = [cv2.cvtColor(image, cv2.COLOR_GRAY2RGB) for image in (left, right)]
    return rgb[0], rgb[1], truth


def test_a_segment_with_wrong_disparities_gets_its_surface_back() -> None:
    rng = np.random.default_rng(21)
    left, right, truth = _pair(rng)
    segment = np.zeros(SHAPE, bool)
    segment[BOX] = True
    guess = truth.copy()
    wrong = segment & (rng.random(SHAPE) < 0.3)
    guess[wrong] = rng.uniform(10.0, 40.0, wrong.sum())  # glass, reflections: wrong matches
    refined = refine_segment_disparities(left, right, guess, [segment], STEREO)
    error = np.abs(refined - truth)[segment]
    # Labels span the guesses' 10-40 px widened by 30 %: 0.7 px apart, so sub-pixel overall.
    assert np.median(error) < 0.5 and (error > 1.0).mean() < 0.02
    assert (np.abs(guess - truth)[segment] > 1.0).mean() > 0.2  # the input was far off
    np.testing.assert_array_equal(refined[~segment], guess[~segment])  # outside: untouched
    assert refined.dtype == np.float32


def test_small_segments_disabled_stage_and_bad_shapes() -> None:
    rng = np.random.default_rng(22)
    left, right, truth = _pair(rng)
    guess = truth + 3.0
    tiny = np.zeros(SHAPE, bool)
    tiny[10:20, 10:20] = True  # 100 px < min_segment_px
    np.testing.assert_array_equal(
        refine_segment_disparities(left, right, guess, [tiny], STEREO), guess
    )
    segment = np.zeros(SHAPE, bool)
    segment[BOX] = True
    off = SegmentStereoParams(enabled=False)
    np.testing.assert_array_equal(
        refine_segment_disparities(left, right, guess, [segment], STEREO, params=off), guess
    )
    with pytest.raises(ShapeError, match='segment'):
        refine_segment_disparities(left, right, guess, [segment[1:]], STEREO)


def test_census_of_a_box_equals_the_whole_image_census_there() -> None:
    grey = _texture(np.random.default_rng(23)).astype(np.float32)
    whole = census_transform(grey, 3)
    for box in ((slice(0, 40), slice(0, 50)), (slice(100, 190), slice(500, 620)), BOX):
        np.testing.assert_array_equal(_census_of(grey, box), whole[box])


def test_the_second_pair_fixes_a_segment_that_the_first_pair_cannot_match() -> None:
    """Eq. 4.9: a textureless segment (no census or grey cue) at 10 m; the camera moves 1 m
    forward and the second pair saw the surface at 9 m. Only the temporal term says where it is,
    also when half the second pair's disparities are holes."""
    flat = np.full((*SHAPE, 3), 128, np.uint8)
    segment = np.zeros(SHAPE, bool)
    segment[BOX] = True
    fb = STEREO.focal_px * STEREO.baseline_m
    truth = fb / 10.0
    guess = np.full(SHAPE, 30.0, np.float32)  # a wrong but smooth first-pair estimate
    guess[segment] = np.linspace(28.0, 32.0, segment.sum())  # labels 19.6 .. 41.6 px
    second = np.full(SHAPE, fb / 9.0, np.float32)
    forward = (np.eye(3), np.array([0.0, 0.0, -1.0]))
    on = SegmentStereoParams()  # the default tau_2, 8 per m

    def refined(params, motions, disparity_1):
        out = refine_segment_disparities(
            flat, flat, guess, [segment], STEREO, params=params, motions=motions,
            disparity_1=disparity_1,
        )  # fmt: skip
        return out[segment]

    assert np.abs(refined(on, [forward], second) - truth).max() < 0.5
    off = SegmentStereoParams(temporal_per_m=0.0)
    assert np.abs(refined(off, [forward], second) - truth).min() > 5.0
    holes = np.where(np.random.default_rng(3).random(SHAPE) < 0.5, np.nan, second)
    assert np.median(np.abs(refined(on, [forward], holes) - truth)) < 0.5
    with pytest.raises(InputError, match='one per segment'):
        refined(on, [forward, forward], second)
    # Read through the optical flow (Eq. 4.9 as written): the flow points 200 px to the right,
    # where the second pair saw the surface at 9 m; at the projection it holds a decoy, 6 m.
    decoy = np.full(SHAPE, fb / 6.0, np.float32)
    decoy[BOX[0], 450:600] = fb / 9.0
    flow = np.zeros((*SHAPE, 2), np.float32)
    flow[..., 0] = 200.0
    by_flow = SegmentStereoParams(temporal_link='flow')

    def linked(params):
        out = refine_segment_disparities(
            flat, flat, guess, [segment], STEREO, params=params, motions=[forward],
            disparity_1=decoy, flow=flow,
        )  # fmt: skip
        return np.abs(out[segment] - truth)

    assert linked(by_flow).max() < 0.5 and linked(on).min() > 2.0
    with pytest.raises(InputError, match='temporal_link flow needs'):
        refined(by_flow, [forward], second)
    with pytest.raises(InputError, match='temporal_link'):
        SegmentStereoParams(temporal_link='nearest')


def test_the_slanted_plane_fills_a_textureless_patch() -> None:
    """A flat grey patch (independent sensor noise in each image, so census matches noise) inside
    the slanted surface: the plane fitted to the textured rest of the segment fills it."""
    rng = np.random.default_rng(23)
    left, right, truth = _pair(rng)
    patch = (slice(80, 130), slice(300, 350))
    seen = (slice(80, 130), slice(300 - 28, 350 - 20))  # where the patch lands in the right image
    for image, where in ((left, patch), (right, seen)):
        region = image[where]
        noise = rng.normal(128.0, 1.0, region.shape[:2])[..., None]
        image[where] = np.clip(noise, 0, 255).astype(np.uint8)
    segment = np.zeros(SHAPE, bool)
    segment[BOX] = True
    guess = truth + rng.normal(0.0, 0.3, SHAPE).astype(np.float32)
    guess[patch] = rng.uniform(15.0, 33.0, guess[patch].shape)  # what a matcher says there

    def patch_error(plane_per_px: float) -> float:
        params = SegmentStereoParams(plane_per_px=plane_per_px, temporal_per_m=0.0)
        refined = refine_segment_disparities(left, right, guess, [segment], STEREO, params=params)
        return float(np.median(np.abs(refined - truth)[patch]))

    without, with_plane = patch_error(0.0), patch_error(8.0)
    assert with_plane < 0.3 and with_plane < 0.5 * without
