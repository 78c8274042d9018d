"""``cog-ros eval scene``: total scene understanding (the SUN RGB-D toolbox's
``eval_holisticScencePR.m``) of what ``cog_detector`` and ``layout_node`` compute, frame by frame.

One global hypothesis per frame, as the SUN RGB-D benchmark scores it: the boxes the detector's
pipeline publishes with ``detection.min_confidence`` set to a *shared* threshold (one for all
categories; the node's own unless given) and the room ``layout_node``'s ``--layout-method``
estimates. The boxes are matched to the annotated ones class-agnostically (greedy, by global
maximum 3D IoU); at IoU > 0.25 (the toolbox's strict comparison) ``Pg`` = matched / predicted,
``Rg`` = matched / annotated, ``Rr`` = same-class matches (among the toolbox's 19 categories) /
annotated, each averaged over the frames (:func:`cog_ros.core.metrics.sunrgbd.
scene_understanding_metrics`); ``IoU`` is the layout's free-space IoU, averaged over the frames
with a room annotation (:mod:`cog_ros.tools.eval_layout`). Further ``thresholds`` each run the
detector again (a threshold is not a filter on one run: small objects are searched on the
published boxes, so which boxes are published changes what else is found). The report
(percent)::

    {"Pg", "Rg", "Rr", "IoU", "shared_threshold", "by_threshold": [{"threshold", "Pg", "Rg",
     "Rr", "boxes"}], "frames": [{"frame", "Pg", "Rg", "Rr", "boxes", "num_gt", "IoU"?}],
     "layout_method", "layout_frames", "seconds_per_frame", ...}
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from cog_ros.core.errors import InputError
from cog_ros.core.layout.learned import LayoutModel
from cog_ros.core.metrics.layout import FreeSpaceParams
from cog_ros.core.metrics.sunrgbd import SUNRGBD_19_CLASSES, scene_understanding_metrics
from cog_ros.core.scene3d import Cuboid
from cog_ros.nodes.layout_estimator import layout_estimator
from cog_ros.tools.eval_detection import (
    frame_loaders,
    node_detection_params,
    node_detector,
    packaged_model_dir,
    run_detection,
)
from cog_ros.tools.eval_layout import layout_frame_scores, node_layout_params
from cog_ros.tools.executor import ExecutorSpec, Failures, open_executor
from cog_ros.tools.reports import write_json_report

SCORES = ('Pg', 'Rg', 'Rr')


def _scores(
    detections: dict[str, list[Cuboid]], truth: dict[str, list[Cuboid]], iou_threshold: float
) -> dict[str, dict[str, float]]:
    """Per frame: the global hypothesis' Pg, Rg, Rr (fractions) and its box count."""
    out = {}
    for name, found in detections.items():
        scores = scene_understanding_metrics(
            found, truth[name], iou_threshold=iou_threshold, categories=SUNRGBD_19_CLASSES
        )
        out[name] = {**{k: scores[k] for k in SCORES}, 'boxes': float(len(found))}
    return out


def _mean_percent(rows: dict[str, dict[str, float]]) -> dict[str, float]:
    return {k: 100.0 * float(np.mean([r[k] for r in rows.values()])) for k in SCORES}


def eval_scene_command(
    data: Path,
    *,
    model: Path | None = None,
    layout_method: str | None = None,
    layout_model: Path | None = None,
    threshold: float | None = None,
    thresholds: tuple[float, ...] = (),
    iou_threshold: float = 0.25,
    max_frames: int | None = None,
    json_out: Path | None = None,
    progress: bool = False,
    executor: ExecutorSpec | None = None,
    strict: bool = False,
) -> dict[str, Any]:
    """The report of the module docstring for the annotated frames under ``data`` (sorted by
    name, the first ``max_frames``); ``threshold``: the shared confidence threshold (default
    the node's ``detection.min_confidence``); ``thresholds``: more to report, one detector run
    each."""
    detection = node_detection_params()
    shared = detection.min_confidence if threshold is None else float(threshold)
    for t in (shared, *thresholds):
        if not 0.0 <= t <= 1.0:
            raise InputError(f'threshold: expected a confidence in [0, 1], got {t}')
    model = packaged_model_dir() if model is None else Path(model)
    node = node_detector(model)
    layout_params = node_layout_params(layout_method, layout_model)
    layout_method = layout_params.method
    estimator = layout_estimator(layout_params)
    loaders = frame_loaders(data, max_frames)
    failures = Failures(strict, tqdm.write)
    layouts: dict[str, dict[str, Any]] = {}
    runs: dict[float, tuple[dict[str, list[Cuboid]], dict[str, float]]] = {}
    with open_executor(executor or ExecutorSpec(workers=1)) as pool:
        for t in dict.fromkeys((shared, *thresholds)):
            found, truth, seconds = run_detection(
                loaders, node.models, detection=replace(node.detection, min_confidence=t),
                progress=progress, cascade=node.cascade, pool=pool, failures=failures,
            )  # fmt: skip
            runs[t] = found, seconds
        # A second-stage layout takes the published boxes, as layout_node does with detections.use.
        context = (
            node if isinstance(estimator, LayoutModel) and estimator.context_categories else None
        )
        jobs = [
            (load, estimator, FreeSpaceParams(), context)
            for name, load in loaders
            if name in truth
        ]
        names = [name for name, _ in loaders if name in truth]
        rows = pool.imap(layout_frame_scores, jobs)
        bar = tqdm(rows, total=len(jobs), desc='layout', unit='frame', disable=not progress)
        for name, row in zip(names, bar, strict=True):
            if failures.ok(name, row) and row is not None:
                layouts[name] = row
    detections, seconds = runs[shared]
    if not detections:
        raise InputError(f'{data}: no frame with 3D box annotations')
    per_frame = _scores(detections, truth, iou_threshold)
    frames = []
    for name, row in per_frame.items():
        entry: dict[str, Any] = {'frame': name, **{k: round(100 * row[k], 2) for k in SCORES}}
        entry.update(boxes=int(row['boxes']), num_gt=len(truth[name]))
        if name in layouts:
            entry['IoU'] = round(layouts[name]['free_space_iou'], 2)
        frames.append(entry)
    sweep = []
    for t, (found, _) in sorted(runs.items()):
        rows_t = _scores(found, truth, iou_threshold)
        boxes = float(np.mean([r['boxes'] for r in rows_t.values()]))
        sweep.append({'threshold': t, **_mean_percent(rows_t), 'boxes': boxes})
    free_space = [row['free_space_iou'] for row in layouts.values()]  # percent already
    report: dict[str, Any] = {
        **_mean_percent(per_frame),
        'IoU': float(np.mean(free_space)) if free_space else None,
        'shared_threshold': shared,
        'iou_threshold': iou_threshold,
        'by_threshold': sweep,
        'frames': frames,
        'layout_method': layout_method,
        'layout_frames': len(layouts),
        'seconds_per_frame': float(np.mean(list(seconds.values()))),
        'failed_frames': failures.failed,
        'data': str(Path(data).resolve()),
        'model': str(model.resolve()),
    }
    if json_out is not None:
        write_json_report(json_out, report)
    return report


def format_scene_table(report: dict[str, Any]) -> str:
    """The report as text: per frame, the threshold sweep and the means."""
    lines = [
        f'{"frame":40s} {"Pg":>6s} {"Rg":>6s} {"Rr":>6s} {"boxes":>5s} {"GT":>4s} {"IoU":>6s}'
    ]
    for f in report['frames']:
        iou = f'{f["IoU"]:6.1f}' if 'IoU' in f else f'{"-":>6s}'
        lines.append(
            f'{f["frame"][-40:]:40s} {f["Pg"]:6.1f} {f["Rg"]:6.1f} {f["Rr"]:6.1f} '
            f'{f["boxes"]:5d} {f["num_gt"]:4d} {iou}'
        )
    iou = '-' if report['IoU'] is None else f'{report["IoU"]:.1f}'
    lines.append(
        f'mean (shared threshold {report["shared_threshold"]:.2f}): Pg {report["Pg"]:.1f} '
        f'Rg {report["Rg"]:.1f} Rr {report["Rr"]:.1f}, free-space IoU {iou} '
        f'({report["layout_frames"]} frames with a room, {report["layout_method"]})'
    )
    lines.append(f'\n{"threshold":>9s} {"Pg":>6s} {"Rg":>6s} {"Rr":>6s} {"boxes":>6s}')
    for row in report['by_threshold']:
        lines.append(
            f'{row["threshold"]:9.2f} {row["Pg"]:6.1f} {row["Rg"]:6.1f} {row["Rr"]:6.1f} '
            f'{row["boxes"]:6.1f}'
        )
    return '\n'.join(lines)
