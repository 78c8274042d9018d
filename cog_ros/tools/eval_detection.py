"""``cog-ros eval detection``: 3D detection AP of COG models on SUN RGB-D frames.

Runs the node's pipeline (:mod:`cog_ros.core.cog.pipeline`; ``detection.stage`` 'full': the
first-stage models, then the context cascade of the model folder) on every frame
``sunrgbd_frame_sources`` finds under ``data`` and scores them at 3D IoU 0.25 with the SUN
RGB-D toolbox rules (:mod:`cog_ros.core.metrics.sunrgbd`). Frames annotated with no box count
as empty (every detection there is a false positive); frames with no box annotation at all
(such as ``votenet_rgbd/000011``) are skipped and listed.

The JSON report::

    {"mAP": 12.3,                    # percent; mean over the models' categories with GT
     "mAP10": 12.3, "mAP_small": null,  # the same over the SUN RGB-D 10 / the small objects
     "AP": {"bed": 32.7, ...},       # percent per model category; null without GT boxes
     "stage": "full",                # detection.stage: 'full' (with the cascade) or 'first'
     "frames": 6, "seconds_per_frame": 5.6, "iou_threshold": 0.25, "data": ..., "model": ...,
     "frames_over_time_budget": [],  # frames where detection.time_budget_s cut yaws (load!)
     "categories": {"bed": {"num_gt": 4, "detections": 120, "true_positives": 4}, ...},
     "per_frame": [{"frame": "votenet_rgbd/000001", "seconds": 5.1,
                    "categories": {"bed": {"num_gt": 1, "detections": 20, "detected": 1,
                                           "best_iou": [0.61]}, ...}}, ...]}

``detected`` counts the frame's GT boxes of the category that some detection of it overlaps
with IoU >= the threshold; ``best_iou`` is each GT box's highest IoU with those detections.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from cog_ros.core.cog.cascade import CascadeModel
from cog_ros.core.cog.cascade_io import is_cascade_file, load_folder_cascade
from cog_ros.core.cog.detection import DetectionParams
from cog_ros.core.cog.detector import CogModel
from cog_ros.core.cog.model_io import load_cog_model
from cog_ros.core.cog.node_params import CogDetectorNodeParams
from cog_ros.core.cog.pipeline import detect_sunrgbd_frame
from cog_ros.core.cog.support import SMALL_OBJECT_CATEGORIES
from cog_ros.core.config import load_ros_yaml, to_flat
from cog_ros.core.datasets.sunrgbd import SunRgbdFrame
from cog_ros.core.datasets.sunrgbd_sources import sunrgbd_frame_sources
from cog_ros.core.errors import DatasetError, InputError
from cog_ros.core.metrics.sunrgbd import (
    SUNRGBD_10_CLASSES,
    SUNRGBD_19_CLASSES,
    APResult,
    average_precision,
    cuboid_iou_matrix,
    normalize_category,
)
from cog_ros.core.scene3d import Cuboid
from cog_ros.nodes.package_files import find_config_file, find_package_dir
from cog_ros.tools.executor import ExecutorSpec, Failures, FrameExecutor, open_executor
from cog_ros.tools.reports import write_json_report


def packaged_model_dir() -> Path:
    """The packaged ``models/`` folder, found as the ``cog_detector`` node finds it
    (``model_dir: ''``): the work tree's, else ``share/cog_ros/models``.

    Raises:
        DatasetError: neither exists.
    """
    folder = find_package_dir('models')
    if folder is None:
        raise DatasetError('no packaged models/ folder (work tree or share/cog_ros); use --model')
    return folder


def node_params() -> CogDetectorNodeParams:
    """The parameters ``cog_detector`` starts with (its packaged ``config/cog_detector.yaml``)."""
    path = find_config_file('cog_detector.yaml')
    if path is None:
        return CogDetectorNodeParams()
    return load_ros_yaml(path, 'cog_detector', CogDetectorNodeParams)


def node_detection_params() -> DetectionParams:
    """The node's ``detection.*`` parameters, so the evaluation keeps exactly the boxes the node
    publishes."""
    return node_params().detection


def load_models(path: Path) -> list[CogModel]:
    """One model file (``.npz``/``.json``/stem) or every ``cog_*.npz`` model in a folder (the
    names ``train cog`` writes; other models, e.g. the room layout's, and cascades of any name
    may share the folder).

    Raises:
        DatasetError: no model file, a malformed one, or two models of one category.
    """
    path = Path(path)
    if path.is_dir():
        files = sorted(f for f in path.glob('cog_*.npz') if not is_cascade_file(f))
        if not files:
            raise DatasetError(f'{path}: no cog_*.npz model file in this folder')
        models = [load_cog_model(f) for f in files]
    else:
        models = [load_cog_model(path)]
    categories = [normalize_category(m.category) for m in models]
    repeated = sorted({c for c in categories if categories.count(c) > 1})
    if repeated:
        raise DatasetError(f'{path}: more than one model for {", ".join(repeated)}')
    return models


def load_stage_cascade(
    path: Path, detection: DetectionParams, models: Sequence[CogModel]
) -> CascadeModel | None:
    """The cascade the pipeline needs for ``detection.stage``: None for 'first'; for 'full',
    ``<folder>/cog_context`` of the model folder ``path``, checked to rescore the categories
    of the large-object ``models`` (small-object models it was not trained for pass through).

    Raises:
        DatasetError: stage 'full' with a single model file or a folder without a cascade.
    """
    if detection.stage != 'full':
        return None
    large = [m.category for m in models if not m.on_supports]
    return load_folder_cascade(Path(path), large, remedy='use --stage first')


@dataclass(frozen=True, slots=True, eq=False)
class NodeDetector:
    """``cog_detector``'s pipeline as the node runs it: its models, detection parameters and
    context cascade (for tools that need the published boxes of a frame)."""

    models: list[CogModel]
    detection: DetectionParams
    cascade: CascadeModel | None

    def detect(self, frame: SunRgbdFrame) -> list[Cuboid]:
        return detect_sunrgbd_frame(
            frame, self.models, params=self.detection, cascade=self.cascade
        )


def node_detector(folder: Path | None = None, *, workers: int = 1) -> NodeDetector:
    """The packaged (or ``folder``'s) models with the node's parameters; one yaw thread per
    process when ``workers`` > 1 (a worker per core)."""
    detection = node_detection_params()
    if workers > 1:
        detection = replace(detection, threads=1)
    folder = packaged_model_dir() if folder is None else Path(folder)
    models = load_models(folder)
    return NodeDetector(models, detection, load_stage_cascade(folder, detection, models))


def frame_loaders(
    data: Path, max_frames: int | None
) -> list[tuple[str, Callable[[], SunRgbdFrame]]]:
    if max_frames is not None and max_frames < 1:
        raise InputError(f'--max-frames: expected >= 1, got {max_frames}')
    sources = sunrgbd_frame_sources(Path(data))
    names = sorted(sources)[:max_frames]
    return [(name, sources[name]) for name in names]


def _detect_one(
    job: tuple[
        Callable[[], SunRgbdFrame], list[CogModel], DetectionParams, bool, CascadeModel | None
    ],
) -> tuple[list[Cuboid], list[Cuboid], float, int] | None:
    load, models, detection, confidence, cascade = job
    start = time.perf_counter()
    frame = load()
    if not frame.annotated:
        return None
    skipped: list[float] = []
    found = detect_sunrgbd_frame(
        frame,
        models,
        params=detection,
        cascade=cascade,
        confidence=confidence,
        skipped_yaws=skipped,
    )
    return found, list(frame.objects), time.perf_counter() - start, len(skipped)


def run_detection(
    loaders: list[tuple[str, Callable[[], SunRgbdFrame]]],
    models: list[CogModel],
    *,
    detection: DetectionParams,
    progress: bool,
    confidence: bool = True,
    cascade: CascadeModel | None = None,
    pool: FrameExecutor | None = None,
    failures: Failures | None = None,
    over_budget: list[str] | None = None,
) -> tuple[dict[str, list[Cuboid]], dict[str, list[Cuboid]], dict[str, float]]:
    """The node's pipeline on every annotated frame: detections, ground truth and seconds per
    frame (read + detect), keyed by frame name; ``confidence`` False keeps raw scores
    (``cascade``: the second stage, used when ``detection.stage`` is 'full').
    Frames without any box annotation (``SunRgbdFrame.annotated`` False: unlabelled, not
    empty) are left out, since every detection there would wrongly count as false.
    ``pool``: where the frames run (default: here); a frame that cannot be read is left out
    and recorded in ``failures`` (default: it raises). Frames that ran past
    ``detection.time_budget_s`` (yaws skipped, as the node would: a loaded machine changes the
    result) are appended to ``over_budget`` and warned about."""
    pool = pool or FrameExecutor(ExecutorSpec(workers=1))
    failures = failures or Failures(strict=True, warn=tqdm.write)
    detections: dict[str, list[Cuboid]] = {}
    truth: dict[str, list[Cuboid]] = {}
    seconds: dict[str, float] = {}
    if pool.client is not None or pool.workers > 1:  # a worker per core: no yaw threads on top
        detection = replace(detection, threads=1)
    jobs = [(load, models, detection, confidence, cascade) for _, load in loaders]
    results = pool.imap(_detect_one, jobs)
    bar = tqdm(results, total=len(jobs), desc='detect', unit='frame', disable=not progress)
    for (name, _), result in zip(loaders, bar, strict=True):
        if result is None or not failures.ok(name, result):
            continue
        detections[name], truth[name], seconds[name], skipped = result
        if skipped:
            tqdm.write(
                f'{name}: past detection.time_budget_s={detection.time_budget_s}, {skipped} '
                'yaw(s) not searched (as the node would; the result depends on the load)'
            )
            if over_budget is not None:
                over_budget.append(name)
    return detections, truth, seconds


def _percent(ap: float) -> float | None:
    return None if math.isnan(ap) else 100.0 * ap


def _frame_row(
    detections: list[Cuboid], truth: list[Cuboid], categories: list[str], iou_threshold: float
) -> dict[str, Any]:
    """Per category: GT count, detection count, GT boxes found at the threshold, best IoUs."""
    row: dict[str, Any] = {}
    for category in categories:
        dets = [d for d in detections if normalize_category(d.category) == category]
        gts = [g for g in truth if normalize_category(g.category) == category]
        best = cuboid_iou_matrix(dets, gts).max(axis=0) if dets and gts else np.zeros(len(gts))
        row[category] = {
            'num_gt': len(gts),
            'detections': len(dets),
            'detected': int(np.sum(best >= iou_threshold)),
            'best_iou': [round(float(v), 4) for v in best],
        }
    return row


def ap_summary(
    detections: dict[str, list[Cuboid]],
    truth: dict[str, list[Cuboid]],
    categories: list[str],
    iou_threshold: float,
) -> tuple[dict[str, float | None], dict[str, dict[str, int]], dict[str, APResult]]:
    """Per category: AP in percent (None without GT), the report's ``num_gt`` /
    ``detections`` / ``true_positives`` counts, and the full :class:`APResult`."""
    aps: dict[str, float | None] = {}
    details: dict[str, dict[str, int]] = {}
    results: dict[str, APResult] = {}
    for category in categories:
        result = average_precision(
            detections, truth, category=category, iou_threshold=iou_threshold
        )
        aps[category] = _percent(result.ap)
        details[category] = {
            'num_gt': result.num_gt,
            'detections': len(result.scores),
            'true_positives': int(result.is_tp.sum()),
        }
        results[category] = result
    return aps, details, results


def eval_cog_command(
    data: Path,
    model: Path | None = None,
    *,
    max_frames: int | None = None,
    json_out: Path | None = None,
    progress: bool = False,
    iou_threshold: float = 0.25,
    detection: DetectionParams | None = None,
    executor: ExecutorSpec | None = None,
    strict: bool = False,
) -> dict[str, Any]:
    """AP (percent, IoU ``iou_threshold``, toolbox rules) of the models on the frames under
    ``data`` (sorted by name, the first ``max_frames``); the report of the module docstring.

    Args:
        data: folder of SUN RGB-D frames in any form ``sunrgbd_frame_sources`` reads.
        model: a model file or a folder of them; None = the packaged ``models/``.
        max_frames: evaluate only the first N frames (by name).
        json_out: write the report there as JSON.
        progress: show a progress bar.
        iou_threshold: 3D IoU a detection needs to match a GT box.
        detection: what the pipeline keeps; None = the node's defaults
            (:func:`node_detection_params`).
        executor: where the frames run (default: this process).
        strict: stop at a frame that cannot be read (default: leave it out, named in the
            report's ``failed_frames``).
    """
    detection = node_detection_params() if detection is None else detection
    model = packaged_model_dir() if model is None else Path(model)
    models = load_models(model)
    cascade = load_stage_cascade(model, detection, models)
    categories = [normalize_category(m.category) for m in models]
    loaders = frame_loaders(data, max_frames)
    failures = Failures(strict, tqdm.write)
    over_budget: list[str] = []
    with open_executor(executor or ExecutorSpec(workers=1)) as pool:
        detections, truth, seconds_per_frame = run_detection(
            loaders,
            models,
            detection=detection,
            progress=progress,
            cascade=cascade,
            pool=pool,
            failures=failures,
            over_budget=over_budget,
        )
    reported = [*categories, *(c for c in SUNRGBD_19_CLASSES if c not in categories)]
    per_frame = [
        {
            'frame': name,
            'seconds': round(seconds_per_frame[name], 3),
            'categories': _frame_row(detections[name], truth[name], reported, iou_threshold),
        }
        for name in detections
    ]
    seconds = sum(seconds_per_frame.values())
    unreadable = {f['frame'] for f in failures.failed}
    aps, details, _ = ap_summary(detections, truth, categories, iou_threshold)
    # mAP(19): a toolbox category without a model scores AP 0 where it is annotated.
    unmodelled = [c for c in SUNRGBD_19_CLASSES if c not in aps]
    missing = ap_summary(detections, truth, unmodelled, iou_threshold)[0]
    report = {
        'mAP': mean_ap(aps),
        'mAP10': mean_ap(aps, SUNRGBD_10_CLASSES),
        'mAP19': mean_ap({**aps, **missing}, SUNRGBD_19_CLASSES),
        'AP_without_model': missing,
        'mAP_small': mean_ap(aps, SMALL_OBJECT_CATEGORIES),
        'stage': detection.stage,
        'AP': aps,
        'frames': len(detections),
        'skipped_unannotated': [
            name for name, _ in loaders if name not in detections and name not in unreadable
        ],
        'failed_frames': failures.failed,
        'frames_over_time_budget': over_budget,
        'seconds_per_frame': seconds / max(len(detections), 1),
        'iou_threshold': iou_threshold,
        'data': str(Path(data).resolve()),
        'model': str(model.resolve()),
        'categories': details,
        'detection_params': to_flat(detection),
        'per_frame': per_frame,
    }
    if json_out is not None:
        write_json_report(json_out, report)
    return report


def mean_ap(aps: dict[str, float | None], among: Sequence[str] | None = None) -> float | None:
    """Mean of the APs with GT (of the categories ``among``, None: all); None if there are none."""
    scored = [ap for c, ap in aps.items() if ap is not None and (among is None or c in among)]
    return float(np.mean(scored)) if scored else None


def format_detection_table(report: dict[str, Any]) -> str:
    """The report as a text table: AP (percent), #GT and TP per category, then the mAP."""
    lines = [f'{"category":14s} {"AP@" + str(report["iou_threshold"]):>8s} {"#GT":>5s} {"TP":>4s}']
    for category, ap in report['AP'].items():
        row = report['categories'][category]
        text = '-' if ap is None else f'{ap:.1f}'
        lines.append(f'{category:14s} {text:>8s} {row["num_gt"]:5d} {row["true_positives"]:4d}')
    m_ap = report['mAP']
    seconds = report.get('seconds_per_frame')
    parts = [
        f'{name} {report[key]:.1f}'
        for key, name in (
            ('mAP10', 'SUN RGB-D 10'),
            ('mAP19', 'SUN RGB-D 19, no model = 0'),
            ('mAP_small', 'small objects'),
        )
        if report.get(key) is not None and report[key] != m_ap
    ]
    lines.append(
        f'mAP {"-" if m_ap is None else f"{m_ap:.1f}"} over {report["frames"]} frames'
        + ('' if seconds is None else f', {seconds:.1f} s per frame')
        + (f' ({", ".join(parts)})' if parts else '')
    )
    return '\n'.join(lines)
