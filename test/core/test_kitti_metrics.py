"""KITTI 2015 devkit background interpolation and D1 / D2 / Fl / SF outlier metrics."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from cog_ros.core.datasets.kitti_png import read_kitti_disparity_png, read_kitti_flow_png
from cog_ros.core.errors import InputError, ShapeError
from cog_ros.core.metrics.kitti import (
    SceneFlowEstimate,
    SceneFlowGroundTruth,
    disparity_for_scoring,
    disparity_outliers,
    evaluate_scene_flow,
    evaluate_scene_flow_frame,
    flow_for_scoring,
    flow_outliers,
    format_stage_table,
    format_table,
    interpolate_background_disparity,
    interpolate_background_flow,
)

REPO = Path(__file__).resolve().parents[2]
DATA = REPO.parent / 'shared' / 'data'
KITTI = DATA / 'kitti_scene_flow_2015'
TRAINING = KITTI / 'training'
DEVKIT = KITTI / 'devkit_example'
FRAMES = ('000002', '000003')
NAN = np.nan


def _load_gt(frame: str) -> SceneFlowGroundTruth:
    def disp(folder: str) -> np.ndarray:
        return read_kitti_disparity_png(TRAINING / folder / f'{frame}_10.png')

    def flow(folder: str) -> np.ndarray:
        return read_kitti_flow_png(TRAINING / folder / f'{frame}_10.png')

    return SceneFlowGroundTruth(
        disp_occ_0=disp('disp_occ_0'),
        disp_noc_0=disp('disp_noc_0'),
        disp_occ_1=disp('disp_occ_1'),
        disp_noc_1=disp('disp_noc_1'),
        flow_occ=flow('flow_occ'),
        flow_noc=flow('flow_noc'),
    )


# --- background interpolation ------------------------------------------------------------------


def test_interpolation_of_a_row_known_answer():
    row = np.array([[NAN, 4.0, NAN, NAN, 2.0, NAN]])
    np.testing.assert_array_equal(interpolate_background_disparity(row), [[4, 4, 2, 2, 2, 2]])
    row = np.array([[3.0, NAN, 5.0, -1.0, 9.0]])  # negative = invalid, as in the devkit
    np.testing.assert_array_equal(interpolate_background_disparity(row), [[3, 3, 5, 5, 9]])
    # Exactly 0 too: a KITTI PNG cannot store it (0 there means "no estimate").
    row = np.array([[3.0, 0.0, 5.0]])
    np.testing.assert_array_equal(interpolate_background_disparity(row), [[3, 3, 5]])


def test_interpolation_of_columns_leaves_inner_empty_rows():
    d = np.array(
        [
            [NAN, NAN, NAN],
            [1.0, NAN, 2.0],
            [NAN, NAN, NAN],
            [NAN, 7.0, NAN],
            [NAN, NAN, NAN],
        ]
    )
    out = interpolate_background_disparity(d)
    np.testing.assert_array_equal(out[[0, 1]], [[1, 1, 2], [1, 1, 2]])
    assert np.isnan(out[2]).all()
    np.testing.assert_array_equal(out[[3, 4]], [[7, 7, 7], [7, 7, 7]])
    # The devkit scores what it cannot fill as disparity -1.
    np.testing.assert_array_equal(disparity_for_scoring(d)[2], [-1, -1, -1])


def test_flow_interpolation_takes_the_minimum_per_component():
    f = np.full((1, 4, 2), NAN)
    f[0, 0] = (1.0, 5.0)
    f[0, 3] = (3.0, -2.0)
    f[0, 2, 0] = 8.0  # one component missing: the pixel is missing
    out = interpolate_background_flow(f)
    np.testing.assert_array_equal(out[0], [[1, 5], [1, -2], [1, -2], [3, -2]])


def test_interpolation_without_any_valid_pixel():
    assert np.isnan(interpolate_background_disparity(np.full((3, 4), NAN))).all()
    np.testing.assert_array_equal(flow_for_scoring(np.full((2, 2, 2), NAN)), 0.0)
    # Everything scored as d = -1: outliers exactly where |d + 1| > 3 and (d + 1) / d > 5 %.
    gt = np.array([[1.5, 2.0, 2.5, 50.0]])
    est = np.full_like(gt, NAN)
    np.testing.assert_array_equal(
        disparity_outliers(gt, disparity_for_scoring(est)), [[False, False, True, True]]
    )


def _devkit_loops_interpolation(values: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Reference: the devkit's interpolateBackground written as plain loops over (H, W, C)."""
    out = values.copy()
    ok = valid.copy()
    height, width = valid.shape
    for v in range(height):
        count = 0
        for u in range(width):
            if ok[v, u]:
                if count >= 1 and u - count > 0:
                    fill = np.minimum(out[v, u - count - 1], out[v, u])
                    for uu in range(u - count, u):
                        out[v, uu], ok[v, uu] = fill, True
                count = 0
            else:
                count += 1
        cols = [u for u in range(width) if ok[v, u]]
        if cols:
            for uu in range(cols[0]):
                out[v, uu], ok[v, uu] = out[v, cols[0]], True
            for uu in range(cols[-1] + 1, width):
                out[v, uu], ok[v, uu] = out[v, cols[-1]], True
    for u in range(width):
        rows = [v for v in range(height) if ok[v, u]]
        if rows:
            for vv in range(rows[0]):
                out[vv, u], ok[vv, u] = out[rows[0], u], True
            for vv in range(rows[-1] + 1, height):
                out[vv, u], ok[vv, u] = out[rows[-1], u], True
    out[~ok] = np.nan
    return out


def test_interpolation_matches_a_loop_reference_on_random_sparse_maps():
    rng = np.random.default_rng(2)
    d = rng.uniform(1, 50, (12, 17)).astype(np.float32)
    d[rng.random(d.shape) < 0.7] = NAN
    d[[0, 5, 6, 11]] = NAN
    f = rng.uniform(-20, 20, (12, 17, 2)).astype(np.float32)
    f[rng.random((12, 17)) < 0.6] = NAN
    f[4] = NAN
    expected_d = _devkit_loops_interpolation(d[..., None], np.isfinite(d))[..., 0]
    np.testing.assert_array_equal(interpolate_background_disparity(d), expected_d)
    expected_f = _devkit_loops_interpolation(f, np.isfinite(f).all(axis=2))
    np.testing.assert_array_equal(interpolate_background_flow(f), expected_f)


# --- outlier definitions -----------------------------------------------------------------------


def test_disparity_thresholds_are_strict():
    gt = np.array([[20.0, 20.0, 80.0, 80.0, NAN, 20.0]])
    est = np.array([[23.0, 23.5, 84.0, 84.5, 0.0, NAN]])
    # 3 px exactly: no; 4 / 80 = 5 % exactly: no; no GT: never; missing estimate: outlier.
    np.testing.assert_array_equal(
        disparity_outliers(gt, est), [[False, True, False, True, False, True]]
    )


def test_flow_thresholds_are_strict():
    gt = np.array([[[0.0, 0.0], [0.0, 0.0], [60.0, 80.0], [60.0, 80.0], [NAN, NAN]]])
    est = np.array([[[3.0, 0.0], [3.0, 0.1], [57.0, 76.0], [56.7, 75.6], [0.0, 0.0]]])
    np.testing.assert_array_equal(flow_outliers(gt, est), [[False, True, False, True, False]])


# --- frame evaluation --------------------------------------------------------------------------


def _synthetic_frame(rng: np.random.Generator, shape=(20, 30)):
    d0 = rng.uniform(5, 60, shape)
    d1 = d0 - rng.uniform(0, 2, shape)
    flow = rng.uniform(-30, 30, (*shape, 2))
    for array in (d0, d1):
        array[rng.random(shape) < 0.3] = NAN
    flow[rng.random(shape) < 0.3] = NAN
    gt = SceneFlowGroundTruth(d0, d0, d1, d1, flow, flow)
    return gt, d0, d1, flow


def test_keys_without_object_map_have_no_bg_fg():
    gt, d0, d1, flow = _synthetic_frame(np.random.default_rng(3))
    result = evaluate_scene_flow_frame(gt, SceneFlowEstimate(d0, d1, flow))
    for metric in ('D1', 'D2', 'Fl', 'SF'):
        for key in (
            f'{metric}-all',
            f'{metric}-all-noc',
            f'{metric}-all-est',
            f'{metric}-all-noc-est',
            f'density-{metric}',
            f'pixels-{metric}-all',
        ):
            assert key in result
    assert not [k for k in result if '-bg' in k or '-fg' in k]
    assert all(result[f'{m}-all'] == 0.0 for m in ('D1', 'D2', 'Fl', 'SF'))
    assert result['density-D1'] == 100.0


def test_stereo_only_frame_gives_only_d1():
    _, d0, _, _ = _synthetic_frame(np.random.default_rng(4))
    result = evaluate_scene_flow_frame(SceneFlowGroundTruth(d0), SceneFlowEstimate(d0 + 4))
    assert {k.split('-')[0] for k in result} == {'D1', 'density', 'pixels'}
    assert 'D1-all-noc' not in result and 'density-D1-noc' not in result
    expected = 100.0 * np.count_nonzero(d0 < 80) / np.count_nonzero(np.isfinite(d0))
    assert result['D1-all'] == pytest.approx(expected)


def test_object_map_splits_bg_fg_and_sf_is_the_union():
    shape = (4, 6)
    d0 = np.full(shape, 40.0)
    d1 = np.full(shape, 38.0)
    flow = np.full((*shape, 2), 10.0)
    d1[3, :] = NAN  # no D2 GT in the last row: SF not counted there
    obj = np.zeros(shape, np.uint8)
    obj[:, 4:] = 2
    gt = SceneFlowGroundTruth(d0, d0, d1, d1, flow, flow, obj)
    e0, e1, ef = d0.copy(), d1.copy(), flow.copy()
    e0[0, 0] = 50.0  # D1 outlier, bg
    e1[1, 1] = 30.0  # D2 outlier, bg
    ef[2, 5] = (20, 10)  # Fl outlier, fg
    ef[3, 0] = (20, 10)  # Fl outlier in the row without D2 GT: not an SF pixel
    e0[1, 4] = NAN  # missing disparity in fg: filled with min(40, 40), no outlier
    result = evaluate_scene_flow_frame(gt, SceneFlowEstimate(e0, e1, ef))
    assert result['D1-bg'] == pytest.approx(100 / 16)
    assert result['D1-fg'] == 0.0
    assert result['D1-all'] == pytest.approx(100 / 24)
    assert result['Fl-fg'] == pytest.approx(100 / 8)
    assert result['Fl-all'] == pytest.approx(200 / 24)
    assert result['pixels-SF-all'] == 18
    assert result['SF-all'] == pytest.approx(300 / 18)
    assert result['SF-bg'] == pytest.approx(200 / 12)
    assert result['SF-fg'] == pytest.approx(100 / 6)
    # est variants: only where the original disparity_0 exists (the devkit's SF rule too).
    assert result['pixels-D1-all-est'] == 23 and result['pixels-SF-all-est'] == 17
    assert result['density-D1'] == pytest.approx(100 * 23 / 24)
    assert result['density-Fl'] == 100.0


def test_est_variants_exclude_interpolated_pixels():
    d0 = np.full((1, 6), 40.0)
    est = np.array([[40.0, NAN, NAN, 10.0, 40.0, 40.0]])  # gap filled with min = 10: outliers
    result = evaluate_scene_flow_frame(SceneFlowGroundTruth(d0), SceneFlowEstimate(est))
    assert result['D1-all'] == pytest.approx(50.0)
    assert result['D1-all-est'] == pytest.approx(25.0)
    assert result['density-D1'] == pytest.approx(400 / 6)


def test_dataset_mean_sums_counts_over_frames():
    big = np.full((10, 10), 40.0)
    small = np.full((1, 10), 40.0)
    est_big = big.copy()
    est_big[0, :5] = 10.0  # 5 of 100 outliers
    est_small = small.copy()
    est_small[0, :] = 10.0  # 10 of 10 outliers
    report = evaluate_scene_flow(
        [
            ('a', SceneFlowGroundTruth(big), SceneFlowEstimate(est_big)),
            ('b', SceneFlowGroundTruth(small), SceneFlowEstimate(est_small)),
        ]
    )
    assert [row['D1-all'] for row in report.frames] == [5.0, 100.0]
    assert report.mean['D1-all'] == pytest.approx(100 * 15 / 110)  # not (5 + 100) / 2
    assert report.mean['pixels-D1-all'] == 110
    as_json = report.to_json_dict(seconds_per_frame=0.25)
    assert set(as_json) == {'frames', 'mean', 'seconds_per_frame'}
    assert as_json['frames'][1]['frame'] == 'b'
    json.dumps(as_json, allow_nan=False)
    table = format_table(report)
    assert 'D1-all' in table and 'D2' not in table
    assert table.splitlines()[4].split() == ['mean', f'{100 * 15 / 110:.2f}']
    stages = format_stage_table([('initializer', report.mean, 0.5), ('objects', {}, 0.25)])
    lines = stages.splitlines()
    assert lines[1].split() == ['stage', 'D1-all', 's']
    assert lines[2].split() == ['initializer', f'{100 * 15 / 110:.2f}', '0.500']
    assert lines[3].split() == ['objects', '-', '0.250']


def test_evaluation_errors():
    gt = SceneFlowGroundTruth(np.ones((3, 4)))
    with pytest.raises(ShapeError, match=r'expected shape \(3, 4\) like the ground truth'):
        evaluate_scene_flow_frame(gt, SceneFlowEstimate(np.ones((4, 3))))
    with pytest.raises(ShapeError, match=r'flow_occ: expected shape \(3, 4, 2\), got \(3, 4\)'):
        SceneFlowGroundTruth(np.ones((3, 4)), flow_occ=np.ones((3, 4)))
    with pytest.raises(InputError, match='at least one'):
        evaluate_scene_flow([])


# --- real KITTI frames -------------------------------------------------------------------------


def test_real_gt_against_itself_is_perfect():
    frames = [
        (f, gt, SceneFlowEstimate(gt.disp_occ_0, gt.disp_occ_1, gt.flow_occ))
        for f in FRAMES
        for gt in [_load_gt(f)]
    ]
    report = evaluate_scene_flow(frames)
    for row in (*report.frames, report.mean):
        for key, value in row.items():
            if key.startswith('density'):
                assert value == 100.0, key
            elif key[:2] in ('D1', 'D2', 'Fl', 'SF'):
                assert value == 0.0, key
        assert not [k for k in row if '-fg' in k or '-bg' in k]
    assert report.mean['pixels-D1-all'] > 150_000


def test_real_gt_shifted_by_4px_near_range_gives_the_expected_fraction():
    gt = _load_gt('000003')
    d = gt.disp_occ_0
    est = np.where(d < 30, d + 4, d)  # +4 px is an outlier exactly where d < 80
    result = evaluate_scene_flow_frame(gt, SceneFlowEstimate(est, gt.disp_occ_1, gt.flow_occ))
    valid = np.isfinite(d)
    assert result['D1-all'] == pytest.approx(100 * np.count_nonzero(d < 30) / valid.sum())
    noc = gt.disp_noc_0
    expected_noc = 100 * np.count_nonzero(noc < 30) / np.isfinite(noc).sum()
    assert result['D1-all-noc'] == pytest.approx(expected_noc)
    assert result['D2-all'] == 0.0 and result['Fl-all'] == 0.0
    sf_valid = valid & np.isfinite(gt.disp_occ_1) & np.isfinite(gt.flow_occ).all(axis=2)
    expected_sf = 100 * np.count_nonzero(sf_valid & (d < 30)) / sf_valid.sum()
    assert result['SF-all'] == pytest.approx(expected_sf)


@pytest.mark.parametrize('frame', FRAMES)
def test_non_gt_prediction_scores_as_stated_in_the_provenance(frame):
    gt = _load_gt(frame)
    pred = read_kitti_disparity_png(
        KITTI / 'extras' / 'disp_res_0_nonGT_prediction' / f'{frame}_10.png'
    )
    result = evaluate_scene_flow_frame(gt, SceneFlowEstimate(pred))
    assert 26.0 <= result['D1-all'] <= 48.0
    # The prediction is dense, so no interpolation: a direct count must agree.
    assert np.isfinite(pred).all()
    d = gt.disp_occ_0
    err = np.abs(d - pred)
    with np.errstate(invalid='ignore'):
        direct = np.count_nonzero((err > 3) & (err / d > 0.05)) / np.isfinite(d).sum()
    assert result['D1-all'] == pytest.approx(100 * direct)
    assert result['density-D1'] == 100.0


def _reference_percent(gt: np.ndarray, est_filled: np.ndarray) -> float:
    """Direct KITTI outlier percentage over GT pixels, written independently of the module."""
    total = outliers = 0
    for v in range(gt.shape[0]):
        for u in range(gt.shape[1]):
            g = gt[v, u]
            if np.all(np.isfinite(g)):
                e = est_filled[v, u]
                err = float(np.sqrt(np.sum((np.atleast_1d(g) - np.atleast_1d(e)) ** 2)))
                mag = float(np.sqrt(np.sum(np.atleast_1d(g) ** 2)))
                total += 1
                outliers += err > 3 and (mag == 0 or err / mag > 0.05)
    return 100.0 * outliers / total


def test_devkit_example_matches_an_independent_reference():
    d_gt = read_kitti_disparity_png(DEVKIT / 'disp_gt.png')
    d_est = read_kitti_disparity_png(DEVKIT / 'disp_est.png')
    f_gt = read_kitti_flow_png(DEVKIT / 'flow_gt.png')
    f_est = read_kitti_flow_png(DEVKIT / 'flow_est.png')
    rows = slice(110, 375)  # GT starts at row 118 and the estimate's holes are at the left
    cols = slice(0, 500)  # border: this crop has both and keeps the loops quick
    d_gt, d_est, f_gt, f_est = (
        d_gt[rows, cols],
        d_est[rows, cols],
        f_gt[rows, cols],
        f_est[rows, cols],
    )
    assert np.isnan(d_est).sum() > 1000  # the estimate really has holes to interpolate
    d_ref = _devkit_loops_interpolation(d_est[..., None], d_est >= 0)[..., 0]
    f_ref = _devkit_loops_interpolation(f_est, np.isfinite(f_est).all(axis=2))
    d_ref[np.isnan(d_ref)] = -1.0
    f_ref[np.isnan(f_ref)] = 0.0
    result = evaluate_scene_flow_frame(
        SceneFlowGroundTruth(d_gt, flow_occ=f_gt), SceneFlowEstimate(d_est, flow=f_est)
    )
    assert result['D1-all'] == pytest.approx(_reference_percent(d_gt, d_ref), abs=1e-9)
    assert result['Fl-all'] == pytest.approx(_reference_percent(f_gt, f_ref), abs=1e-9)
    assert not math.isclose(result['D1-all'], 0.0)
    assert result['density-D1'] < 99.9  # holes fall on GT pixels: interpolation matters


def test_devkit_example_full_frame_regression():
    """Full-frame numbers of the devkit example data (cross-checked by the crop test above)."""
    result = evaluate_scene_flow_frame(
        SceneFlowGroundTruth(
            read_kitti_disparity_png(DEVKIT / 'disp_gt.png'),
            flow_occ=read_kitti_flow_png(DEVKIT / 'flow_gt.png'),
        ),
        SceneFlowEstimate(
            read_kitti_disparity_png(DEVKIT / 'disp_est.png'),
            flow=read_kitti_flow_png(DEVKIT / 'flow_est.png'),
        ),
    )
    assert result['D1-all'] == pytest.approx(13.6213, abs=1e-3)
    assert result['Fl-all'] == pytest.approx(20.6879, abs=1e-3)
    assert result['pixels-D1-all'] == 111326
