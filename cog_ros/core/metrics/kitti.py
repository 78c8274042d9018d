"""KITTI 2015 stereo / flow / scene-flow outlier metrics, as computed by the official devkit.

Follows ``evaluate_scene_flow.cpp`` of the KITTI 2015 devkit:

* a disparity pixel is an outlier when ``|d_gt - d_est| > 3 px`` and ``|d_gt - d_est| / |d_gt|
  > 5 %``; a flow pixel when ``||f_gt - f_est|| > 3 px`` and ``||f_gt - f_est|| / ||f_gt|| > 5 %``;
  a scene-flow pixel when it is a D1, D2 or Fl outlier, counted where disp_0, disp_1 and flow GT
  are all valid;
* estimates are background-interpolated first (:mod:`cog_ros.core.metrics.interpolate`); pixels
  the devkit cannot fill are scored as the devkit's invalid value (disparity -1, flow (0, 0));
* bg / fg split by the object map (0 = background, > 0 = foreground); without it only ``all``;
* over a data set, outliers and pixels are *summed over all frames* and divided at the end
  (not a mean of per-frame percentages); a region with no pixel scores 0 (devkit ``max(n, 1)``).

Key scheme of the result dicts (values in percent, 0-100):

* ``'{M}-{region}'``: M in D1, D2, Fl, SF; region in bg, fg, all; occ GT ("all pixels", the
  leaderboard numbers), e.g. ``'D1-all'``;
* ``'{M}-{region}-noc'``: the same with the non-occluded GT;
* ``'...-est'`` suffix (``'D1-all-est'``, ``'D1-all-noc-est'``): only pixels where the original
  (not interpolated) estimate is valid; for SF the devkit uses the validity of disp_0 only;
* ``'density-{M}'`` / ``'density-{M}-noc'``: 100 * valid estimates / GT-valid pixels;
* ``'pixels-<key>'``: the number of GT pixels a percentage was computed over.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from cog_ros.core.errors import InputError, ShapeError, check_shape
from cog_ros.core.metrics.interpolate import (
    disparity_estimate_valid,
    flow_estimate_valid,
    interpolate_background_disparity,
    interpolate_background_flow,
)

ABS_THRESH_PX = 3.0
REL_THRESH = 0.05
METRICS = ('D1', 'D2', 'Fl', 'SF')
REGIONS = ('bg', 'fg', 'all')

# What the devkit leaves in pixels its interpolation cannot fill.
_DEVKIT_INVALID_DISPARITY_PX = -1.0
_DEVKIT_INVALID_FLOW_PX = 0.0

__all__ = [
    'ABS_THRESH_PX',
    'METRICS',
    'REGIONS',
    'REL_THRESH',
    'OutlierCount',
    'SceneFlowEstimate',
    'SceneFlowGroundTruth',
    'SceneFlowReport',
    'count_scene_flow_frame',
    'disparity_for_scoring',
    'disparity_outliers',
    'evaluate_scene_flow',
    'evaluate_scene_flow_frame',
    'flow_for_scoring',
    'flow_outliers',
    'format_table',
    'interpolate_background_disparity',
    'interpolate_background_flow',
    'summarize_counts',
]


def _check_disparity(name: str, d: np.ndarray | None, shape: tuple[int, int]) -> None:
    if d is not None:
        check_shape(name, np.asarray(d), shape)


def _check_flow(name: str, f: np.ndarray | None, shape: tuple[int, int]) -> None:
    if f is not None:
        check_shape(name, np.asarray(f), (*shape, 2))


@dataclass(frozen=True, eq=False)
class SceneFlowGroundTruth:
    """KITTI ground truth of one frame; every map in the reference (left, t=0) image.

    Attributes:
        disp_occ_0, disp_noc_0: (H, W) disparity at t=0 in px, NaN = no GT.
        disp_occ_1, disp_noc_1: (H, W) disparity at t=1 mapped into the reference frame.
        flow_occ, flow_noc: (H, W, 2) flow t=0 -> t=1 in px, NaN = no GT.
        obj_map: (H, W) integer object map (0 background, > 0 foreground) or None.
    Everything except ``disp_occ_0`` may be None (stereo-only frames: only D1).
    """

    disp_occ_0: np.ndarray
    disp_noc_0: np.ndarray | None = None
    disp_occ_1: np.ndarray | None = None
    disp_noc_1: np.ndarray | None = None
    flow_occ: np.ndarray | None = None
    flow_noc: np.ndarray | None = None
    obj_map: np.ndarray | None = None

    def __post_init__(self) -> None:
        check_shape('disp_occ_0', np.asarray(self.disp_occ_0), (None, None))
        shape = self.shape
        for name in ('disp_noc_0', 'disp_occ_1', 'disp_noc_1'):
            _check_disparity(name, getattr(self, name), shape)
        _check_flow('flow_occ', self.flow_occ, shape)
        _check_flow('flow_noc', self.flow_noc, shape)
        if self.obj_map is not None:
            check_shape('obj_map', np.asarray(self.obj_map), shape)

    @property
    def shape(self) -> tuple[int, int]:
        return tuple(np.asarray(self.disp_occ_0).shape)


@dataclass(frozen=True, eq=False)
class SceneFlowEstimate:
    """An estimate of one frame: (H, W) disparity_0 and disparity_1 (t=1 disparity mapped into
    the reference frame, like KITTI's disp_1) in px, (H, W, 2) flow in px; NaN = missing."""

    disparity_0: np.ndarray
    disparity_1: np.ndarray | None = None
    flow: np.ndarray | None = None

    def __post_init__(self) -> None:
        check_shape('disparity_0', np.asarray(self.disparity_0), (None, None))
        shape = tuple(np.asarray(self.disparity_0).shape)
        _check_disparity('disparity_1', self.disparity_1, shape)
        _check_flow('flow', self.flow, shape)


@dataclass(frozen=True)
class OutlierCount:
    """Outliers among ``pixels`` GT pixels; adds up over frames like the devkit's accumulators."""

    outliers: int
    pixels: int

    def __add__(self, other: OutlierCount) -> OutlierCount:
        return OutlierCount(self.outliers + other.outliers, self.pixels + other.pixels)

    @property
    def percent(self) -> float:
        return 100.0 * self.outliers / max(self.pixels, 1)


@dataclass(frozen=True)
class SceneFlowReport:
    """Per-frame result dicts (each with ``'frame'``) and the devkit-aggregated ``mean``."""

    frames: tuple[dict[str, float | str], ...]
    mean: dict[str, float]

    def to_json_dict(self, seconds_per_frame: float) -> dict:
        return {
            'frames': [dict(row) for row in self.frames],
            'mean': dict(self.mean),
            'seconds_per_frame': float(seconds_per_frame),
        }


def disparity_for_scoring(disparity_px: np.ndarray) -> np.ndarray:
    """The dense (H, W) float32 disparity the devkit scores: interpolated, leftovers = -1."""
    d = interpolate_background_disparity(disparity_px)
    return np.where(np.isnan(d), np.float32(_DEVKIT_INVALID_DISPARITY_PX), d)


def flow_for_scoring(flow_px: np.ndarray) -> np.ndarray:
    """The dense (H, W, 2) float32 flow the devkit scores: interpolated, leftovers = (0, 0)."""
    f = interpolate_background_flow(flow_px)
    return np.where(np.isnan(f), np.float32(_DEVKIT_INVALID_FLOW_PX), f)


def _is_outlier(err: np.ndarray, magnitude: np.ndarray) -> np.ndarray:
    with np.errstate(invalid='ignore', divide='ignore'):
        return (err > ABS_THRESH_PX) & (err / magnitude > REL_THRESH)


def disparity_outliers(d_gt: np.ndarray, d_est: np.ndarray) -> np.ndarray:
    """(H, W) bool: GT-valid pixels where ``d_est`` is a KITTI outlier (both thresholds strict).

    ``d_est`` is used as given (pass :func:`disparity_for_scoring` output for devkit numbers); a
    NaN estimate at a GT pixel counts as an outlier.
    """
    d_gt, d_est = np.asarray(d_gt), np.asarray(d_est)
    check_shape('d_gt', d_gt, (None, None))
    check_shape('d_est', d_est, d_gt.shape)
    gt_valid = np.isfinite(d_gt)
    err = np.abs(d_gt.astype(np.float64) - d_est)
    return gt_valid & (_is_outlier(err, np.abs(d_gt)) | np.isnan(d_est))


def flow_outliers(f_gt: np.ndarray, f_est: np.ndarray) -> np.ndarray:
    """(H, W) bool: GT-valid pixels where ``f_est`` is a KITTI flow outlier (end-point error).

    A pixel of ``f_est`` with a NaN component at a GT pixel counts as an outlier.
    """
    f_gt, f_est = np.asarray(f_gt), np.asarray(f_est)
    check_shape('f_gt', f_gt, (None, None, 2))
    check_shape('f_est', f_est, f_gt.shape)
    gt_valid = np.isfinite(f_gt).all(axis=2)
    f_gt64 = f_gt.astype(np.float64)
    err = np.linalg.norm(f_gt64 - f_est, axis=2)
    magnitude = np.linalg.norm(f_gt64, axis=2)
    return gt_valid & (_is_outlier(err, magnitude) | np.isnan(err))


def _region_masks(obj_map: np.ndarray | None) -> dict[str, np.ndarray | None]:
    if obj_map is None:
        return {'all': None}
    obj = np.asarray(obj_map)
    return {'bg': obj == 0, 'fg': obj > 0, 'all': None}


def _count_metric(
    counts: dict[str, OutlierCount],
    metric: str,
    gt_suffix: str,
    outlier: np.ndarray,
    gt_valid: np.ndarray,
    est_valid: np.ndarray,
    regions: Mapping[str, np.ndarray | None],
) -> None:
    for region, mask in regions.items():
        valid = gt_valid if mask is None else gt_valid & mask
        valid_est = valid & est_valid
        key = f'{metric}-{region}{gt_suffix}'
        counts[key] = OutlierCount(
            int(np.count_nonzero(outlier & valid)), int(np.count_nonzero(valid))
        )
        counts[f'{key}-est'] = OutlierCount(
            int(np.count_nonzero(outlier & valid_est)), int(np.count_nonzero(valid_est))
        )


def count_scene_flow_frame(
    gt: SceneFlowGroundTruth, est: SceneFlowEstimate
) -> dict[str, OutlierCount]:
    """Outlier and pixel counts of one frame for every key (module doc) that GT and estimate
    allow; the counts the devkit accumulates."""
    if np.asarray(est.disparity_0).shape != gt.shape:
        raise ShapeError(
            f'estimate: expected shape {gt.shape} like the ground truth, '
            f'got {np.asarray(est.disparity_0).shape}'
        )
    regions = _region_masks(gt.obj_map)
    d0_valid = disparity_estimate_valid(est.disparity_0)
    d0_score = disparity_for_scoring(est.disparity_0)
    d1_score = None if est.disparity_1 is None else disparity_for_scoring(est.disparity_1)
    fl_score = None if est.flow is None else flow_for_scoring(est.flow)

    counts: dict[str, OutlierCount] = {}
    for suffix, occ in (('', True), ('-noc', False)):
        d0_gt = gt.disp_occ_0 if occ else gt.disp_noc_0
        d1_gt = gt.disp_occ_1 if occ else gt.disp_noc_1
        fl_gt = gt.flow_occ if occ else gt.flow_noc
        per_metric = {}
        if d0_gt is not None:
            per_metric['D1'] = (disparity_outliers(d0_gt, d0_score), np.isfinite(d0_gt), d0_valid)
        if d1_gt is not None and d1_score is not None:
            per_metric['D2'] = (
                disparity_outliers(d1_gt, d1_score),
                np.isfinite(d1_gt),
                disparity_estimate_valid(est.disparity_1),
            )
        if fl_gt is not None and fl_score is not None:
            per_metric['Fl'] = (
                flow_outliers(fl_gt, fl_score),
                np.isfinite(np.asarray(fl_gt)).all(axis=2),
                flow_estimate_valid(est.flow),
            )
        if all(m in per_metric for m in ('D1', 'D2', 'Fl')):
            outlier = per_metric['D1'][0] | per_metric['D2'][0] | per_metric['Fl'][0]
            gt_valid = per_metric['D1'][1] & per_metric['D2'][1] & per_metric['Fl'][1]
            per_metric['SF'] = (outlier, gt_valid, d0_valid)
        for metric, (outlier, gt_valid, est_valid) in per_metric.items():
            _count_metric(counts, metric, suffix, outlier, gt_valid, est_valid, regions)
    return counts


def summarize_counts(counts: Mapping[str, OutlierCount]) -> dict[str, float]:
    """Percentages, densities and pixel counts (module-doc key scheme) from outlier counts."""
    percent = {key: c.percent for key, c in counts.items()}
    density = {}
    for metric in METRICS:
        for suffix in ('', '-noc'):
            key = f'{metric}-all{suffix}'
            if key in counts:
                density[f'density-{metric}{suffix}'] = (
                    100.0 * counts[f'{key}-est'].pixels / max(counts[key].pixels, 1)
                )
    pixels = {f'pixels-{key}': float(c.pixels) for key, c in counts.items()}
    return {**percent, **density, **pixels}


def evaluate_scene_flow_frame(
    gt: SceneFlowGroundTruth, est: SceneFlowEstimate
) -> dict[str, float]:
    """KITTI 2015 metrics of one frame (key scheme in the module doc; percent, 0-100)."""
    return summarize_counts(count_scene_flow_frame(gt, est))


def evaluate_scene_flow(
    frames: Sequence[tuple[str, SceneFlowGroundTruth, SceneFlowEstimate]],
) -> SceneFlowReport:
    """Evaluate frames and aggregate them like the devkit (counts summed over frames).

    A key missing in some frames (e.g. stereo-only frames without D2) is aggregated over the
    frames that have it.
    """
    if len(frames) == 0:
        raise InputError('frames: expected at least one (frame_id, gt, est), got none')
    return report_from_counts([(f, count_scene_flow_frame(gt, est)) for f, gt, est in frames])


def report_from_counts(
    frames: Sequence[tuple[str, Mapping[str, OutlierCount]]],
) -> SceneFlowReport:
    """:func:`evaluate_scene_flow` from each frame's :func:`count_scene_flow_frame` (what a
    remote worker sends back instead of the maps)."""
    if len(frames) == 0:
        raise InputError('frames: expected at least one (frame_id, counts), got none')
    rows: list[dict[str, float | str]] = []
    total: dict[str, OutlierCount] = {}
    for frame_id, counts in frames:
        rows.append({'frame': str(frame_id), **summarize_counts(counts)})
        for key, count in counts.items():
            total[key] = total[key] + count if key in total else count
    return SceneFlowReport(frames=tuple(rows), mean=summarize_counts(total))


def _columns(rows: Sequence[Mapping[str, object]], suffix: str) -> list[tuple[str, str]]:
    """(key, header) of the outlier columns present in any row, for one GT variant."""
    return [
        (f'{m}-{r}{suffix}', f'{m}-{r}')
        for m in METRICS
        for r in REGIONS
        if any(f'{m}-{r}{suffix}' in row for row in rows)
    ]


def format_table(report: SceneFlowReport) -> str:
    """Readable text table: one row per frame plus the mean; outlier percentages for the occ GT
    (all pixels) and the noc GT, then estimate densities."""
    rows: list[Mapping[str, object]] = [*report.frames, {'frame': 'mean', **report.mean}]
    first_width = max(5, *(len(str(row['frame'])) for row in rows))
    densities = [
        (f'density-{m}{s}', f'{m}{s}')
        for s in ('', '-noc')
        for m in METRICS
        if any(f'density-{m}{s}' in row for row in rows)
    ]
    sections = [
        ('outliers [%], all pixels (occ GT)', _columns(rows, '')),
        ('outliers [%], non-occluded pixels (noc GT)', _columns(rows, '-noc')),
        ('density [%] of the estimate (valid estimates / GT pixels)', densities),
    ]
    lines: list[str] = []
    for title, columns in sections:
        if not columns:
            continue
        width = max(7, *(len(header) for _, header in columns))
        lines.append(title)
        lines.append('frame'.ljust(first_width) + ''.join(f' {h:>{width}}' for _, h in columns))
        for row in rows:
            cells = ''.join(
                f' {row[key]:>{width}.2f}' if key in row else f' {"-":>{width}}'
                for key, _ in columns
            )
            lines.append(str(row['frame']).ljust(first_width) + cells)
        lines.append('')
    return '\n'.join(lines).rstrip('\n') + '\n'


def format_stage_table(stages: Sequence[tuple[str, Mapping[str, float], float]]) -> str:
    """Readable per-stage table (thesis Table 4.3 style): one row per cascade stage with its
    devkit outlier percentages (all pixels, occ GT; bg/fg where an object map exists) and the
    median seconds that stage took per frame."""
    rows = [mean for _, mean, _ in stages]
    columns = _columns(rows, '')
    width = max(7, *(len(header) for _, header in columns)) if columns else 7
    first_width = max(5, *(len(name) for name, _, _ in stages))
    lines = [
        'outliers [%] after each stage, all pixels (occ GT); s = median seconds of the stage',
        'stage'.ljust(first_width) + ''.join(f' {h:>{width}}' for _, h in columns) + '       s',
    ]
    for name, mean, seconds in stages:
        cells = ''.join(
            f' {mean[key]:>{width}.2f}' if key in mean else f' {"-":>{width}}'
            for key, _ in columns
        )
        lines.append(name.ljust(first_width) + cells + f' {seconds:7.3f}')
    return '\n'.join(lines) + '\n'
