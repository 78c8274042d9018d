"""Flow <-> 32FC2 Images, and the Middlebury-style colour coding (core.flow_color)."""

from __future__ import annotations

import colorsys

import numpy as np
import pytest

from cog_ros.core.errors import InputError, ShapeError
from cog_ros.core.flow_color import (
    color_wheel,
    flow_color_legend,
    flow_to_color,
    robust_max_flow_px,
)
from msg_adapters.errors import UnsupportedEncodingError
from msg_adapters.flow import flow_color_image, flow_to_image, image_to_flow
from msg_adapters.image import array_to_image, image_to_array


def unit_flow(angles_rad: np.ndarray, magnitude: float = 1.0) -> np.ndarray:
    """(1, N, 2) flow pointing at the given image-frame angles (v down)."""
    return (magnitude * np.stack([np.cos(angles_rad), np.sin(angles_rad)], -1))[None]


def test_flow_image_round_trip_keeps_nan():
    rng = np.random.default_rng(6)
    flow = rng.normal(0, 5, (6, 9, 2)).astype(np.float32)
    flow[2, 3] = np.nan
    msg = flow_to_image(flow, frame_id='cam', stamp_ns=5)
    assert msg.encoding == '32FC2' and msg.header.frame_id == 'cam'
    back = image_to_flow(msg)
    assert back.dtype == np.float32 and back.shape == (6, 9, 2) and not back.flags.writeable
    np.testing.assert_array_equal(back, flow)


def test_float64_flow_is_stored_as_float32():
    flow = np.full((2, 3, 2), 0.1)
    np.testing.assert_array_equal(image_to_flow(flow_to_image(flow)), np.float32(0.1))


def test_flow_errors():
    with pytest.raises(UnsupportedEncodingError, match="'32FC1'; supported: 32FC2"):
        image_to_flow(array_to_image(np.zeros((2, 2), np.float32), '32FC1'))
    with pytest.raises(ShapeError, match=r"expected shape \('\*', '\*', 2\), got \(2, 2, 3\)"):
        flow_to_image(np.zeros((2, 2, 3), np.float32))
    with pytest.raises(InputError, match='float dtype, got int32'):
        flow_to_image(np.zeros((2, 2, 2), np.int32))
    with pytest.raises(InputError, match='max_flow_px must be positive'):
        flow_to_color(np.zeros((2, 2, 2)), max_flow_px=0.0)


def test_wheel_is_periodic_and_starts_red():
    wheel = color_wheel()
    assert wheel.shape == (55, 3)
    np.testing.assert_array_equal(wheel[0], [1, 0, 0])
    assert np.abs(np.diff(np.vstack([wheel, wheel[:1]]), axis=0)).max() < 0.26


def test_zero_flow_is_white_and_nan_is_black():
    flow = np.zeros((2, 2, 2), np.float32)
    flow[1, 1, 0] = np.nan
    flow[1, 0, 1] = np.inf
    rgb = flow_to_color(flow, max_flow_px=4.0)
    assert rgb.dtype == np.uint8 and rgb.shape == (2, 2, 3)
    np.testing.assert_array_equal(rgb[0], 255)
    np.testing.assert_array_equal(rgb[1], 0)


def test_principal_directions():
    right, down, left, up = flow_to_color(
        unit_flow(np.array([0, 0.5, 1, 1.5]) * np.pi), max_flow_px=1.0
    )[0]
    np.testing.assert_array_equal(right, [255, 0, 0])
    assert down[0] == 255 and 150 < down[1] < 255 and down[2] == 0  # orange-yellow
    assert left[0] == 0 and left[1] > 150 and left[2] == 255  # cyan
    assert up[2] == 255 and up[0] > 50 and up[1] == 0  # violet


def test_hue_turns_once_around_as_direction_turns():
    angles = np.linspace(0, 2 * np.pi, 360, endpoint=False)
    rgb = flow_to_color(unit_flow(angles), max_flow_px=1.0)[0] / 255.0
    hues = np.array([colorsys.rgb_to_hsv(*c)[0] for c in rgb])
    steps = (np.diff(np.append(hues, hues[0])) + 0.5) % 1.0 - 0.5
    # Clockwise on screen runs red -> yellow -> green ...: hue strictly increases, once around.
    assert np.all(steps > 0)
    assert steps.sum() == pytest.approx(1.0)


def test_saturation_grows_with_magnitude_and_overflow_is_dimmed():
    direction = np.full(6, 0.3)
    flows = np.concatenate(
        [unit_flow(direction[:1], m) for m in (0, 0.25, 0.5, 0.75, 1.0)]
        + [unit_flow(direction[:1], 2.0)],
        axis=1,
    )
    rgb = flow_to_color(flows, max_flow_px=1.0)[0] / 255.0
    saturation = [colorsys.rgb_to_hsv(*c)[1] for c in rgb[:5]]
    assert np.all(np.diff(saturation) > 0) and saturation[0] == 0
    assert rgb[5].max() == pytest.approx(0.75, abs=1 / 255)
    hues = [colorsys.rgb_to_hsv(*c)[0] for c in rgb[1:]]
    np.testing.assert_allclose(hues, hues[0], atol=0.01)


def test_default_normalisation_ignores_outliers():
    rng = np.random.default_rng(1)
    angles = rng.uniform(0, 2 * np.pi, 999)
    flow = np.concatenate([unit_flow(angles, 3.0), [[[500.0, 0.0]]]], axis=1)
    assert robust_max_flow_px(flow) == pytest.approx(3.0)
    rgb = flow_to_color(flow)[0]
    assert rgb[:999].min(axis=-1).max() <= 1  # inliers fully saturated, not washed out
    assert robust_max_flow_px(np.zeros((2, 2, 2))) == 1.0
    assert robust_max_flow_px(np.full((2, 2, 2), np.nan)) == 1.0


def test_scaling_flow_and_max_together_changes_nothing():
    rng = np.random.default_rng(2)
    flow = rng.normal(0, 2, (8, 8, 2))
    np.testing.assert_array_equal(
        flow_to_color(flow, max_flow_px=3.0), flow_to_color(flow * 10, max_flow_px=30.0)
    )


def test_legend_disc():
    legend = flow_color_legend(51)
    assert legend.shape == (51, 51, 3)
    np.testing.assert_array_equal(legend[25, 25], 255)
    np.testing.assert_array_equal(legend[0, 0], 0)
    np.testing.assert_array_equal(legend[25, 50], [255, 0, 0])


def test_flow_color_image_is_rgb8():
    rng = np.random.default_rng(3)
    flow = rng.normal(0, 2, (4, 5, 2)).astype(np.float32)
    msg = flow_color_image(flow, max_flow_px=5.0, frame_id='cam')
    assert msg.encoding == 'rgb8' and msg.header.frame_id == 'cam'
    np.testing.assert_array_equal(image_to_array(msg), flow_to_color(flow, max_flow_px=5.0))
