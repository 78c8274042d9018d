"""``cog-ros train layout``: the Manhattan-voxel room-layout S-SVM on annotated SUN RGB-D frames.

Each frame with a room annotation becomes a compact training example on the executor (points,
normals, hypotheses, losses: :func:`cog_ros.core.layout.learned.layout_example`); the mining
passes run there too, the BCFW epochs here. The examples are cached in ``OUT.work/frames`` and
the solver checkpointed after every round in ``OUT.work/solver``: ``--resume`` rebuilds only
the frames a stopped run had not reached and continues from its last finished round. The model
goes to ``OUT.npz`` + ``OUT.json`` (:mod:`cog_ros.core.layout.model_io`) with the training log
in its metadata.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from cog_ros.core.cog.scene_features import sunrgbd_rgbd
from cog_ros.core.config import to_flat
from cog_ros.core.datasets.sunrgbd import SunRgbdFrame
from cog_ros.core.errors import DatasetError, InputError
from cog_ros.core.layout.example_cache import ExampleCache
from cog_ros.core.layout.hypotheses import LayoutHypothesisParams
from cog_ros.core.layout.learned import (
    LayoutExample,
    LayoutModel,
    LayoutTrainingParams,
    layout_example,
    layout_scores_of,
    train_layout,
)
from cog_ros.core.layout.manhattan_voxels import ManhattanVoxelParams
from cog_ros.core.layout.model_io import load_layout_model, save_layout_model
from cog_ros.core.layout.object_layout import ObjectContext
from cog_ros.core.layout.visibility import VISIBILITY_SPACE
from cog_ros.core.metrics.sunrgbd import SUNRGBD_10_CLASSES
from cog_ros.nodes.layout_estimator import packaged_layout_model
from cog_ros.tools.eval_detection import (
    NodeDetector,
    frame_loaders,
    node_detector,
    packaged_model_dir,
)
from cog_ros.tools.executor import ExecutorSpec, Failures, open_executor


@dataclass(frozen=True, slots=True, eq=False)
class _Context:
    """What a second-stage example needs: the detector as the node runs it, the first-stage
    layout weights and the context categories."""

    detector: NodeDetector
    first_w: np.ndarray
    categories: tuple[str, ...]


def _example(
    job: tuple[
        str, Callable[[], SunRgbdFrame], LayoutHypothesisParams, ManhattanVoxelParams,
        _Context | None,
    ],
) -> LayoutExample | None:  # fmt: skip
    name, load, hypothesis_params, voxel_params, context = job
    frame = load()
    if frame.layout is None:
        return None
    _, depth_m, camera, rotation = sunrgbd_rgbd(frame)
    example = layout_example(
        name, depth_m, camera, rotation, frame.layout,
        hypothesis_params=hypothesis_params, voxel_params=voxel_params,
    )  # fmt: skip
    if context is None:
        return example
    boxes = context.detector.detect(frame)
    first = layout_scores_of(
        example.points, example.hyps, example.visibility, context.first_w, voxel_params
    )
    objects = ObjectContext.of(boxes, context.categories)
    return replace(example, objects=objects, first_scores=first)


def _context(first_stage: Path | None, detector: Path | None, workers: int) -> _Context:
    """The packaged (or given) first-stage layout model and detector, as the nodes run them."""
    first = load_layout_model(first_stage or packaged_layout_model())
    if first.context_categories:
        raise InputError(f'{first_stage}: expected a first-stage layout model, got a second stage')
    return _Context(node_detector(detector, workers=workers), first.w, SUNRGBD_10_CLASSES)


def train_layout_command(
    data: Path,
    out: Path,
    *,
    work: Path | None = None,
    max_frames: int | None = None,
    training: LayoutTrainingParams = LayoutTrainingParams(),
    hypothesis_params: LayoutHypothesisParams = LayoutHypothesisParams(),
    voxel_params: ManhattanVoxelParams = ManhattanVoxelParams(),
    executor: ExecutorSpec | None = None,
    strict: bool = False,
    progress: bool = True,
    resume: bool = False,
    context: bool = False,
    first_stage: Path | None = None,
    detector: Path | None = None,
) -> dict[str, Any]:
    """Train on the annotated frames under ``data``; returns the training log. ``work`` (default
    ``OUT.work``) holds the example cache and the solver checkpoints; ``resume`` continues
    from them. ``context``: the second-stage layout of thesis §3.5.2 — each frame also gets the
    boxes the detector (``detector``, default the packaged models) publishes and the first-stage
    scores of ``first_stage`` (default the packaged layout model), and the model weighs the
    object-layout features too."""
    spec = None
    if context:
        spec = _context(first_stage, detector, (executor or ExecutorSpec(workers=1)).workers)
    out = Path(out)
    work = out.with_name(out.name + '.work') if work is None else Path(work)
    started = datetime.now(UTC).isoformat(timespec='seconds')
    loaders = frame_loaders(data, max_frames)
    fingerprint = {  # what an example depends on (not the feature variant or the solver)
        'data': str(Path(data).resolve()),
        'hypothesis_params': to_flat(hypothesis_params),
        'points': {
            'max_points': voxel_params.max_points,
            'normal_window_px': voxel_params.normal_window_px,
            'visibility': voxel_params.visibility,
            'visibility_voxel_m': VISIBILITY_SPACE.voxel_m,
        },
        'example_version': 3,  # 2: the room's reach behind the camera; 3: its height
        'context': None
        if spec is None
        else {
            'categories': list(spec.categories),
            'first_stage': str(first_stage or packaged_layout_model()),
            'detector': str(detector or packaged_model_dir()),
        },
    }
    cache = ExampleCache(work / 'frames', fingerprint, resume=resume)
    todo = [(name, load) for name, load in loaders if not cache.known(name)]
    jobs = [(name, load, hypothesis_params, voxel_params, spec) for name, load in todo]
    failures = Failures(strict, tqdm.write)
    with open_executor(executor or ExecutorSpec(workers=1)) as pool:
        results = pool.imap(_example, jobs)
        bar = tqdm(results, total=len(jobs), desc='layout examples', disable=not progress)
        for count, ((name, _), example) in enumerate(zip(todo, bar, strict=True)):
            if failures.ok(name, example):
                cache.store(name, example, flush=count % 25 == 24)
        cache.flush()
        examples = [e for name, _ in loaders if cache.known(name) and (e := cache.load(name))]
        if not examples:
            raise DatasetError(f'{data}: no frame with a room layout annotation to train on')

        def on_pass(entry: dict[str, Any]) -> None:
            tqdm.write(
                f'layout: pass {entry["round"]}: duality gap {entry["duality_gap"]:.5f} '
                f'(primal {entry["primal"]:.5f}), {entry["constraints"]} constraints, '
                f'{entry["seconds"]:.0f} s'
            )

        w, log = train_layout(
            examples, work / 'solver', training=training, voxel_params=voxel_params,
            parallel_map=pool.ordered_map, on_pass=on_pass, resume=resume,
        )  # fmt: skip
    log = {
        **log,
        'data': str(Path(data).resolve()),
        'frames_unreadable': failures.failed,
        'training_params': to_flat(training),
        'started_utc': started,
        'finished_utc': datetime.now(UTC).isoformat(timespec='seconds'),
    }
    model = LayoutModel(
        w, hypothesis_params, voxel_params, log, log['behind_camera_m'],
        () if spec is None else spec.categories, None if spec is None else spec.first_w,
        log['room_height_m'],
    )  # fmt: skip
    npz, _ = save_layout_model(out, model)
    tqdm.write(f'layout: gap {log["duality_gap"]:.5f}, {log["train_seconds"]:.0f} s -> {npz}')
    return log
