"""``cog-ros eval layout``: room-layout metrics of ``layout_node``'s pipeline on SUN RGB-D frames.

Every frame with a room annotation (``annotation3Dlayout``: the real raw frames and the synthetic
ones) goes through exactly what ``layout_node`` computes from the converted bag: depth in metres
(0 = no depth), the 0-based camera, the upright rotation the converter writes as the Imu
orientation, the ``--method`` estimator (default: the node's, ``manhattan``; ``heuristic``,
``planefit``: with the node's packaged ``room.*`` / ``planefit.*`` parameters from
``config/layout_node.yaml``; ``manhattan``: the model ``--model``, by default the packaged one;
a second-stage model, ``train layout --context``, also gets the boxes the packaged
detector publishes for the frame as its context, as ``layout_node`` gets ``cog_detector``'s),
through :func:`cog_ros.core.layout.estimate.estimate_layout` as the node does. Each
frame gets the free-space IoU, the 3D room IoU and the 2D floor-plan IoU
(:mod:`cog_ros.core.metrics.layout`); a frame where the node publishes no room scores 0 on all
three (its reason is reported). The report (percent)::

    {"free_space_iou": mean, "room_iou_3d": mean, "floor_iou_2d": mean, "method": ...,
     "frames": [{"frame", "free_space_iou", "room_iou_3d", "floor_iou_2d", "seconds",
                 "no_layout"?}], "seconds_per_frame": ..., "skipped_unannotated": [...],
     "failed_frames": [...]}
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from cog_ros.core.cog.scene_features import sunrgbd_rgbd
from cog_ros.core.config import load_ros_yaml, to_flat
from cog_ros.core.datasets.sunrgbd import SunRgbdFrame
from cog_ros.core.errors import InputError
from cog_ros.core.layout.estimate import LayoutEstimator, estimate_layout
from cog_ros.core.layout.learned import LayoutModel
from cog_ros.core.layout.node_params import LayoutNodeParams
from cog_ros.core.metrics.layout import FreeSpaceParams, LayoutScores, layout_scores
from cog_ros.nodes.layout_estimator import layout_estimator, layout_model_path
from cog_ros.nodes.package_files import find_config_file
from cog_ros.tools.eval_detection import NodeDetector, frame_loaders, node_detector
from cog_ros.tools.executor import ExecutorSpec, Failures, open_executor
from cog_ros.tools.reports import write_json_report

METRICS = ('free_space_iou', 'room_iou_3d', 'floor_iou_2d')


def node_layout_params(method: str | None = None, model: Path | None = None) -> LayoutNodeParams:
    """``layout_node``'s packaged parameters (config/layout_node.yaml) with ``method`` (None:
    the node's own) and ``model`` as its ``model_file`` (None: the packaged model)."""
    path = find_config_file('layout_node.yaml')
    params = (
        LayoutNodeParams()
        if path is None
        else load_ros_yaml(path, 'layout_node', LayoutNodeParams)
    )
    return replace(  # LayoutNodeParams names a method it does not know
        params,
        method=params.method if method is None else method,
        model_file=params.model_file if model is None else str(model),
    )


def layout_frame_scores(
    job: tuple[Callable[[], SunRgbdFrame], LayoutEstimator, FreeSpaceParams]
    | tuple[Callable[[], SunRgbdFrame], LayoutEstimator, FreeSpaceParams, NodeDetector | None],
) -> dict[str, Any] | None:
    """One frame's row of the report (None: the frame has no room annotation); with a
    detector, its published boxes are the layout's context (a second-stage model)."""
    load, method, free_space, *rest = job
    detector = rest[0] if rest else None
    frame = load()
    if frame.layout is None:
        return None
    _, depth_m, camera, r_upright_optical = sunrgbd_rgbd(frame)
    objects = None if detector is None else detector.detect(frame)
    started = time.perf_counter()
    result = estimate_layout(depth_m, camera, r_upright_optical, method, objects)
    seconds = time.perf_counter() - started
    row: dict[str, Any]
    if result.layout is None:
        row = {**dict.fromkeys(METRICS, 0.0), 'no_layout': result.reason}
    else:
        scores: LayoutScores = layout_scores(
            result.layout, frame.layout, depth_m, camera, r_upright_optical, params=free_space
        )
        row = {m: round(getattr(scores, m), 4) for m in METRICS}
    return {**row, 'seconds': round(seconds, 4)}


def eval_layout_command(
    data: Path,
    *,
    method: str | None = None,
    model: Path | None = None,
    max_frames: int | None = None,
    json_out: Path | None = None,
    progress: bool = False,
    free_space: FreeSpaceParams = FreeSpaceParams(),
    executor: ExecutorSpec | None = None,
    strict: bool = False,
) -> dict[str, Any]:
    """The report of the module docstring for the frames under ``data`` (sorted by name, the
    first ``max_frames``), computed on ``executor`` (default: this process)."""
    params = node_layout_params(method, model)
    method = params.method
    estimator = layout_estimator(params)
    detector = None
    if isinstance(estimator, LayoutModel) and estimator.context_categories:
        workers = (executor or ExecutorSpec(workers=1)).workers
        detector = node_detector(workers=workers)  # the context: what cog_detector publishes
    loaders = frame_loaders(data, max_frames)
    jobs = [(load, estimator, free_space, detector) for _, load in loaders]
    failures = Failures(strict, tqdm.write)
    frames: list[dict[str, Any]] = []
    unannotated: list[str] = []
    with open_executor(executor or ExecutorSpec(workers=1)) as pool:
        results = pool.imap(layout_frame_scores, jobs)
        bar = tqdm(results, total=len(jobs), desc='layout', unit='frame', disable=not progress)
        for (name, _), row in zip(loaders, bar, strict=True):
            if not failures.ok(name, row):
                continue
            if row is None:
                unannotated.append(name)
            else:
                frames.append({'frame': name, **row})
    if not frames:
        raise InputError(f'{data}: no frame with a room layout annotation (annotation3Dlayout)')
    report: dict[str, Any] = {
        **{m: float(np.mean([f[m] for f in frames])) for m in METRICS},
        'method': method,
        'frames': frames,
        'seconds_per_frame': float(np.mean([f['seconds'] for f in frames])),
        'skipped_unannotated': unannotated,
        'failed_frames': failures.failed,
        'data': str(Path(data).resolve()),
        'method_params': None if method == 'manhattan' else to_flat(estimator),
        'model': str(layout_model_path(params).resolve()) if method == 'manhattan' else None,
        'context': detector is not None,
        'free_space_params': to_flat(free_space),
    }
    if json_out is not None:
        write_json_report(json_out, report)
    return report


def format_layout_table(report: dict[str, Any]) -> str:
    """One line per frame and the mean (percent)."""
    width = max(5, *(len(f['frame']) for f in report['frames']))
    lines = [f'{"frame":{width}s}  free-space  room-3D  floor-2D']
    for row in [*report['frames'], {'frame': 'mean', **report}]:
        lines.append(
            f'{row["frame"]:{width}s}  {row["free_space_iou"]:10.1f}  {row["room_iou_3d"]:7.1f}'
            f'  {row["floor_iou_2d"]:8.1f}' + (f'  (no room: {row["no_layout"]})'
                                               if row.get('no_layout') else '')
        )  # fmt: skip
    return '\n'.join(lines)
