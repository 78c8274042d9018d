"""Result pictures: disparity colours, devkit log error images, stacked panels, PNG output."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from cog_ros.core.datasets.kitti_png import read_kitti_disparity_png, read_kitti_flow_png
from cog_ros.core.errors import InputError, ShapeError
from cog_ros.core.render import (
    LOG_ERROR_COLORS,
    disparity_error_image,
    disparity_to_color,
    flow_error_image,
    instance_colors,
    result_panel,
    save_png,
    segmentation_panel,
)

REPO = Path(__file__).resolve().parents[2]
DATA = REPO.parent / 'shared' / 'data'
DEVKIT = DATA / 'kitti_scene_flow_2015' / 'devkit_example'
NAN = np.nan


def _color_index(rgb: np.ndarray) -> np.ndarray:
    """Index into LOG_ERROR_COLORS of each (..., 3) colour (-1 if not a table colour)."""
    match = (rgb[..., None, :] == LOG_ERROR_COLORS).all(axis=-1)
    return np.where(match.any(axis=-1), match.argmax(axis=-1), -1)


def test_disparity_colors_follow_the_devkit_map():
    # Segment widths are 114, 185, 114, ... per mille: 0 black, 0.114 blue, 0.299 red, 1 white.
    d = np.array([[0.0, 11.4, 29.9, 100.0, 150.0, NAN, -3.0]])
    rgb = disparity_to_color(d, max_disparity_px=100.0)
    assert rgb.shape == (1, 7, 3) and rgb.dtype == np.uint8
    expected = [
        [0, 0, 0],
        [0, 0, 255],
        [255, 0, 0],
        [255, 255, 255],
        [255, 255, 255],
        [0, 0, 0],
        [0, 0, 0],
    ]
    np.testing.assert_allclose(rgb[0].astype(int), expected, atol=1)


def test_disparity_color_default_scale_is_the_maximum():
    rng = np.random.default_rng(10)
    d = rng.uniform(1, 80, (5, 6))
    d[2, 3] = NAN
    rgb = disparity_to_color(d)
    brightest = np.unravel_index(np.nanargmax(d), d.shape)
    np.testing.assert_array_equal(rgb[brightest], [255, 255, 255])
    np.testing.assert_array_equal(rgb[2, 3], [0, 0, 0])
    with pytest.raises(InputError, match='max_disparity_px: expected > 0'):
        disparity_to_color(d, max_disparity_px=0.0)
    with pytest.raises(ShapeError, match='disparity_px'):
        disparity_to_color(np.ones((2, 2, 2)))


def test_zero_error_is_the_lowest_colour_and_no_gt_is_black():
    rng = np.random.default_rng(11)
    gt = rng.uniform(5, 60, (8, 9))
    gt[rng.random(gt.shape) < 0.5] = NAN
    rgb = disparity_error_image(gt, gt, dilate_px=0)
    assert rgb.shape == (8, 9, 3) and rgb.dtype == np.uint8
    has_gt = np.isfinite(gt)
    assert (_color_index(rgb[has_gt]) == 0).all()
    assert (rgb[~has_gt] == 0).all()

    f_gt = rng.uniform(-20, 20, (8, 9, 2))
    f_gt[~has_gt] = NAN
    f_gt[0, 0] = (0.0, 0.0)  # zero GT flow, zero error: still the lowest colour
    f_rgb = flow_error_image(f_gt, f_gt, dilate_px=0)
    has_flow = np.isfinite(f_gt).all(axis=2)
    assert (_color_index(f_rgb[has_flow]) == 0).all()
    assert (f_rgb[~has_flow] == 0).all()


def test_colour_index_grows_with_the_error():
    errors = np.linspace(0.0, 120.0, 400)
    gt = np.full((1, errors.size), 100.0)
    rgb = disparity_error_image(gt, gt + errors[None], dilate_px=0)
    index = _color_index(rgb[0])
    assert (index >= 0).all()
    assert (np.diff(index) >= 0).all()
    assert index[0] == 0 and index[-1] == 9
    # n_err = min(err / 3, err / 5) = err / 5 here: the outlier limit n_err = 1 is err = 5 px,
    # where the warm half of the map (index >= 5) begins.
    assert (index[errors < 5.0] <= 4).all() and (index[errors >= 5.0] >= 5).all()
    edge = disparity_error_image(
        np.array([[100.0, 100.0]]), np.array([[104.99, 105.0]]), dilate_px=0
    )
    np.testing.assert_array_equal(_color_index(edge[0]), [4, 5])  # bins are [lower, upper)

    f_gt = np.zeros((1, errors.size, 2))
    f_gt[..., 0] = 100.0
    f_est = f_gt.copy()
    f_est[..., 1] = errors
    f_index = _color_index(flow_error_image(f_gt, f_est, dilate_px=0)[0])
    np.testing.assert_array_equal(f_index, index)


def test_occluded_gt_is_dimmed_and_sparse_gt_dilated():
    gt = np.full((7, 7), NAN)
    gt[2, 2] = 40.0
    gt[6, 6] = 40.0
    noc = gt.copy()
    noc[6, 6] = NAN
    rgb = disparity_error_image(gt, gt, d_gt_noc=noc, dilate_px=1)
    lowest = LOG_ERROR_COLORS[0]
    np.testing.assert_array_equal(rgb[1:4, 1:4].reshape(-1, 3), np.tile(lowest, (9, 1)))
    np.testing.assert_array_equal(rgb[5:, 5:].reshape(-1, 3), np.tile(lowest // 2, (4, 1)))
    assert (rgb[:, 4] == 0).all() and (rgb[4, :] == 0).all() and (rgb[0] == 0).all()
    with pytest.raises(InputError, match='dilate_px'):
        disparity_error_image(gt, gt, dilate_px=-1)


def test_missing_estimates_are_interpolated_or_shown_worst():
    gt = np.full((1, 5), 40.0)
    est = np.array([[40.0, NAN, 40.0, 40.0, 40.0]])
    assert (_color_index(disparity_error_image(gt, est, dilate_px=0)[0]) == 0).all()
    raw = disparity_error_image(gt, est, dilate_px=0, interpolate=False)
    np.testing.assert_array_equal(_color_index(raw[0]), [0, 9, 0, 0, 0])


def test_result_panel_stacks_labelled_pictures():
    rng = np.random.default_rng(12)
    h, w = 40, 300
    image = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
    d_gt = rng.uniform(5, 60, (h, w))
    f_gt = rng.uniform(-10, 10, (h, w, 2))
    full = result_panel(
        image, disparity_px=d_gt + 0.5, disparity_gt_px=d_gt, flow_px=f_gt + 0.5, flow_gt_px=f_gt
    )
    assert full.shape == (5 * h, w, 3) and full.dtype == np.uint8
    only_image = result_panel(image[..., 0])
    assert only_image.shape == (h, w, 3)
    # The label box is black with white text; the rest of the first panel is the image.
    label = only_image[:25, :100]
    assert (label == 255).any() and (label == 0).mean() > 0.5
    np.testing.assert_array_equal(only_image[30:, 150:, 0], image[30:, 150:, 0])
    with pytest.raises(ShapeError, match='disparity_px'):
        result_panel(image, disparity_px=np.ones((h, w + 1)))
    with pytest.raises(InputError, match='image_rgb: expected dtype in \\(uint8\\)'):
        result_panel(image.astype(np.float32))


def test_result_panel_on_the_devkit_example(tmp_path):
    image = cv2.imread(str(DEVKIT / 'image.png'), cv2.IMREAD_COLOR)[..., ::-1]
    d_gt = read_kitti_disparity_png(DEVKIT / 'disp_gt.png')
    f_gt = read_kitti_flow_png(DEVKIT / 'flow_gt.png')
    panel = result_panel(
        image,
        disparity_px=read_kitti_disparity_png(DEVKIT / 'disp_est.png'),
        disparity_gt_px=d_gt,
        flow_px=read_kitti_flow_png(DEVKIT / 'flow_est.png'),
        flow_gt_px=f_gt,
    )
    h = image.shape[0]
    assert panel.shape == (5 * h, image.shape[1], 3)
    error = panel[2 * h : 3 * h]
    # No GT in the top rows: black there; the GT part uses the error table colours.
    assert (error[40:100] == 0).all()
    assert (_color_index(error[np.isfinite(d_gt)]) >= 0).mean() > 0.99
    path = tmp_path / 'panel.png'
    save_png(path, panel)
    np.testing.assert_array_equal(cv2.imread(str(path), cv2.IMREAD_COLOR)[..., ::-1], panel)


def test_segmentation_panel_tints_each_instance_and_draws_its_arrow():
    h, w = 60, 200
    image = np.full((h, w, 3), 100, np.uint8)
    ids = np.zeros((h, w), np.int32)
    ids[30:50, 20:60], ids[30:50, 120:180] = 3, 9
    panel = segmentation_panel(image, ids, arrows_px=[((140.0, 40.0), (170.0, 40.0), '9: 1 m')])
    assert panel.shape == (h, w, 3) and panel.dtype == np.uint8
    np.testing.assert_array_equal(panel[55, 100], [50, 50, 50])  # background: grey, dimmed
    colours = instance_colors(np.array([3, 9]))
    assert not (colours[0] == colours[1]).all()
    np.testing.assert_array_equal(panel[45, 40], (100 + colours[0].astype(int)) // 2)
    assert (panel[40, 150:165] == 255).all()  # the white arrow shaft
    np.testing.assert_array_equal(instance_colors(np.array([9, 3])), colours[::-1])
    with pytest.raises(ShapeError, match='instance_ids'):
        segmentation_panel(image, ids[:, 1:])


def test_save_png_errors(tmp_path):
    with pytest.raises(ShapeError, match='rgb'):
        save_png(tmp_path / 'x.png', np.zeros((3, 3), np.uint8))
    with pytest.raises(InputError, match='uint8'):
        save_png(tmp_path / 'x.png', np.zeros((3, 3, 3), np.float32))
    with pytest.raises(Exception, match='no_dir'):
        save_png(tmp_path / 'no_dir' / 'x.png', np.zeros((3, 3, 3), np.uint8))
