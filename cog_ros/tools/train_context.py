"""``cog-ros train context``: the second-stage context cascade (thesis §3.2.3) for a model folder.

Step 1 runs the node's first stage (:func:`cog_ros.core.cog.pipeline.first_stage_candidates`
with the node's ``detection.candidates`` and ``candidate_min_confidence``, and the room box from
the same points) on every annotated frame under the ``--data`` folders and stores its
candidates, the ground truth and the room in ``WORK/candidates/<frame>.npz`` (written whole,
then renamed), so ``--resume`` skips the frames done; ``WORK/fingerprint.json`` names the
first-stage models and parameters the candidates came from, and ``--resume`` refuses other
ones. Step 2 (seconds) labels, standardises and fits one classifier per category
(:func:`cog_ros.core.cog.cascade.train_cascade`) and writes ``OUT`` (default
``<model folder>/cog_context``) and ``OUT.log.json``.

Step 1b, when the folder has small-object models (lamp, pillow, monitor, TV; thesis §3.3.2:
"contextual learning for all objects"): a first fit of the large categories publishes each
frame's large boxes as the node would (with the fit's own σ(z + z') as confidence), the
small-object models search the support surfaces of those at least
``detection.support_min_confidence`` confident, and their candidates
(``WORK/small/<frame>.npz``; ``WORK/small_fingerprint.json`` names that first fit, so
``--resume`` refuses candidates found on other supports) join the frame's for the final fit,
where a small box's features are its context among all the frame's boxes with top-down
overlaps (:mod:`cog_ros.core.cog.context`) and the large boxes' do not see the small ones.

With ``--validation`` frames (their step 1 in ``WORK/validation/``) and ``--gammas``, each
category's classifier is the linear one or one with an RBF kernel of one of those widths,
whichever gives the higher AP on the validation frames' candidates (thesis §3.2.3;
:mod:`cog_ros.core.cog.cascade_kernel`).

Use frames the first-stage models were not trained on (another synthesis seed): on their own
training frames the first-stage scores are optimistic, and the cascade would learn to trust
them.
"""

from __future__ import annotations

import hashlib
import json
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from datetime import UTC, datetime
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from cog_ros.core.cog.calibration import ScoreCalibration
from cog_ros.core.cog.cascade import (
    CascadeModel,
    CascadeTrainingParams,
    Frame,
    cascade_examples,
    train_cascade,
)
from cog_ros.core.cog.cascade_io import CASCADE_STEM, save_cascade_model
from cog_ros.core.cog.context import ContextFeatureParams
from cog_ros.core.cog.detection import DetectionParams
from cog_ros.core.cog.detector import CogModel
from cog_ros.core.cog.pipeline import (
    FrameCandidates,
    first_stage_candidates,
    prepare_scenes,
    small_object_candidates,
)
from cog_ros.core.cog.scene_features import sunrgbd_rgbd
from cog_ros.core.cog.working_set import atomic_save_npz
from cog_ros.core.config import to_flat
from cog_ros.core.datasets.sunrgbd import SunRgbdFrame
from cog_ros.core.errors import DatasetError, InputError
from cog_ros.core.scene3d import Cuboid, RoomLayout
from cog_ros.tools.eval_detection import (
    frame_loaders,
    load_models,
    node_detection_params,
    packaged_model_dir,
)
from cog_ros.tools.executor import ExecutorSpec, Failures, open_executor
from cog_ros.tools.reports import write_json_report

Job = tuple[Callable[[], SunRgbdFrame], list[CogModel], DetectionParams, Path]


def box_rows(boxes: Sequence[Cuboid]) -> tuple[np.ndarray, np.ndarray]:
    rows = np.array(
        [[*b.center_m, *b.size_m, b.yaw_rad, b.score] for b in boxes], np.float64
    ).reshape(-1, 8)
    return rows, np.array([b.category for b in boxes], dtype='<U64')


def row_boxes(rows: np.ndarray, names: np.ndarray) -> list[Cuboid]:
    return [Cuboid(str(n), r[0:3], r[3:6], float(r[6]), float(r[7])) for r, n in zip(rows, names)]


def collect_frame(job: Job) -> int | None:
    """Step 1 for one frame; returns its number of candidates (None: not annotated)."""
    load, models, detection, out = job
    frame = load()
    if not frame.annotated:
        return None
    found = first_stage_candidates(
        *sunrgbd_rgbd(frame),
        models,
        max_detections=detection.candidates,
        min_confidence=detection.candidate_min_confidence,
        params=detection,
        with_room=True,
    )
    boxes, box_names = box_rows(found.boxes)
    truth, truth_names = box_rows(frame.objects)
    room = found.room
    room_z = [] if room is None else [room.floor_z_m, room.ceiling_z_m]
    atomic_save_npz(
        out,
        {
            'boxes': boxes,
            'box_categories': box_names,
            'truth': truth,
            'truth_categories': truth_names,
            'room_polygon_xy_m': np.zeros((0, 2)) if room is None else room.floor_polygon_xy_m,
            'room_z_m': np.array(room_z, np.float64),
        },
    )
    return len(found.boxes)


def read_candidates(path: Path) -> tuple[list[Cuboid], list[Cuboid], RoomLayout | None]:
    """A step-1 file: (first-stage boxes, ground truth, room box or None)."""
    with np.load(path, allow_pickle=False) as f:
        boxes = row_boxes(f['boxes'], f['box_categories'])
        truth = row_boxes(f['truth'], f['truth_categories'])
        z = f['room_z_m']
        room = None if not len(z) else RoomLayout(f['room_polygon_xy_m'], float(z[0]), float(z[1]))
    return boxes, truth, room


def collect_small_frame(job: Job, *, cascade: CascadeModel, candidates: Path) -> int | None:
    """Step 1b for one frame: the small-object candidates the pipeline hands ``cascade``
    (:func:`cog_ros.core.cog.pipeline.small_object_candidates`) on the supports it publishes
    from the frame's step-1 file in ``candidates``; returns their number."""
    load, models, detection, out = job
    frame = load()
    source = candidates / out.name
    if not frame.annotated or not source.is_file():
        return None
    boxes, _, room = read_candidates(source)
    rgbd = sunrgbd_rgbd(frame)
    small = [m for m in models if m.on_supports]
    scenes = prepare_scenes(*rgbd, small, max_depth_m=detection.max_depth_m)
    found = small_object_candidates(
        scenes, models, FrameCandidates(boxes, room), cascade, params=detection
    )
    rows, names = box_rows(found)
    atomic_save_npz(out, {'boxes': rows, 'box_categories': names})
    return len(found)


def read_small_candidates(path: Path) -> list[Cuboid]:
    """A step-1b file: the small-object candidates."""
    with np.load(path, allow_pickle=False) as f:
        return row_boxes(f['boxes'], f['box_categories'])


def cascade_digest(cascade: CascadeModel) -> str:
    digest = hashlib.sha256()
    for array in (cascade.weights, cascade.mean, cascade.scale):
        digest.update(np.ascontiguousarray(array, np.float64).tobytes())
    digest.update(json.dumps([cascade.categories, to_flat(cascade.feature_params)]).encode())
    return digest.hexdigest()


def first_stage_fingerprint(models: list[CogModel], detection: DetectionParams) -> dict[str, Any]:
    digest = hashlib.sha256()
    for m in models:
        digest.update(m.category.encode())
        digest.update(np.ascontiguousarray(m.w, np.float64).tobytes())
        digest.update(np.ascontiguousarray(m.templates.sizes_m, np.float64).tobytes())
        digest.update(json.dumps([m.calibration.slope, m.calibration.offset]).encode())
    flat = to_flat(replace(detection, threads=1))
    for name in ('support_min_confidence', 'small_object_search'):
        del flat[name]  # the first stage's boxes do not depend on them
    return {
        'models': digest.hexdigest(),
        'categories': [m.category for m in models],
        'detection': flat,
    }


@dataclass(frozen=True, slots=True)
class CollectedFrames:
    """Step 1 of a first-stage learner (this module's, ``train support``'s).

    Attributes:
        paths: the per-frame files, in frame order (frames without one were not annotated or
            failed).
        failed: ``[{'frame', 'error'}]`` of the frames that could not be read.
        fingerprint: :func:`first_stage_fingerprint` of the models and parameters.
        seconds: wall time of the frames computed now.
    """

    paths: list[Path]
    failed: list[dict[str, str]]
    fingerprint: dict[str, Any]
    seconds: float


def collect_first_stage(
    data: Sequence[Path],
    folder: Path,
    collect: Callable[[Job], int | None],
    models: list[CogModel],
    detection: DetectionParams,
    *,
    resume: bool,
    max_frames: int | None,
    executor: ExecutorSpec | None,
    strict: bool,
    progress: bool,
    desc: str,
    stamp_name: str = 'fingerprint.json',
    extra_fingerprint: dict[str, Any] | None = None,
) -> CollectedFrames:
    """``collect((load, models, detection, path))`` for every frame under the ``data`` folders,
    each writing ``folder/<frame>.npz`` (whole, then renamed); ``resume`` skips the frames
    with a file and refuses a folder whose ``../<stamp_name>`` names other models or
    parameters (or another ``extra_fingerprint``). Raises DatasetError when no frame is found
    or none has a file (none annotated)."""
    work = folder.parent
    fingerprint = {**first_stage_fingerprint(models, detection), **(extra_fingerprint or {})}
    stamp = work / stamp_name
    if resume and stamp.is_file() and json.loads(stamp.read_text()) != fingerprint:
        raise DatasetError(
            f'{work}: its candidates came from other first-stage models or detection '
            'parameters; start without --resume (or with another --work)'
        )
    folder.mkdir(parents=True, exist_ok=True)
    stamp.write_text(json.dumps(fingerprint, indent=2) + '\n')
    loaders = [
        (f'{k}/{name}', load)
        for k, root in enumerate(data)
        for name, load in frame_loaders(Path(root), max_frames)
    ]
    if not loaders:
        raise DatasetError(f'{", ".join(map(str, data))}: no SUN RGB-D frame')
    path_of = {n: folder / (n.replace('/', '__') + '.npz') for n, _ in loaders}
    todo = [(n, load) for n, load in loaders if not (resume and path_of[n].is_file())]
    jobs: list[Job] = [(load, models, detection, path_of[n]) for n, load in todo]
    failures = Failures(strict, tqdm.write)
    start = time.perf_counter()
    with open_executor(executor or ExecutorSpec(workers=1)) as pool:
        results = pool.imap(collect, jobs)
        bar = tqdm(results, total=len(jobs), desc=desc, unit='frame', disable=not progress)
        for (name, _), result in zip(todo, bar, strict=True):
            failures.ok(name, result)
    paths = [path_of[n] for n, _ in loaders if path_of[n].is_file()]
    if not paths:
        raise DatasetError(f'{", ".join(map(str, data))}: no annotated frame')
    return CollectedFrames(paths, failures.failed, fingerprint, time.perf_counter() - start)


def train_context_command(
    data: Sequence[Path],
    out: Path | None = None,
    *,
    validation: Sequence[Path] = (),
    model: Path | None = None,
    work: Path | None = None,
    resume: bool = False,
    training: CascadeTrainingParams = CascadeTrainingParams(),
    max_frames: int | None = None,
    seed: int = 0,
    executor: ExecutorSpec | None = None,
    strict: bool = False,
    progress: bool = False,
    small_objects: bool = True,
) -> dict[str, Any]:
    """Steps 1, 1b (``small_objects`` and small-object models in the folder) and 2 of the module
    docstring; returns the training log (also OUT.log.json)."""
    source = packaged_model_dir() if model is None else Path(model)
    if not source.is_dir():
        raise InputError(f'--model: expected a folder of cog_<category> models, got {source}')
    models = load_models(source)
    # no time budget: training data must not depend on how loaded the machine was
    detection = replace(node_detection_params(), threads=1, time_budget_s=0.0)
    out = source / CASCADE_STEM if out is None else Path(out)
    work = out.with_name(out.name + '.work') if work is None else Path(work)

    def step_one(folders: Sequence[Path], name: str, limit: int | None) -> CollectedFrames:
        return collect_first_stage(
            folders, work / name, collect_frame, models, detection, resume=resume,
            max_frames=limit, executor=executor, strict=strict, progress=progress,
            desc=name,
        )  # fmt: skip

    collected = step_one(data, 'candidates', max_frames)
    frames = [read_candidates(path) for path in collected.paths]
    validated = step_one(validation, 'validation', None) if validation else None
    held_out = [] if validated is None else [read_candidates(p) for p in validated.paths]
    large = [m.category for m in models if not m.on_supports]
    small = [m.category for m in models if m.on_supports] if small_objects else []
    categories = large + small
    feature_params = ContextFeatureParams(top_down_categories=tuple(small))

    def fit(train: Sequence[Frame], held: Sequence[Frame]) -> CascadeModel:
        examples = cascade_examples(train, categories, feature_params=feature_params)
        return train_cascade(
            examples, categories, feature_params=feature_params, params=training,
            validation=held, rng=np.random.default_rng(seed),
        )  # fmt: skip

    cascade = fit(frames, held_out)
    small_log: dict[str, Any] = {}
    if small:  # step 1b: their candidates on the supports this cascade publishes; refit
        supports = cascade_digest(cascade)

        def step_small(
            folders: Sequence[Path], done: CollectedFrames, before: list[Frame], name: str,
            limit: int | None,
        ) -> list[Frame]:  # fmt: skip
            collect = partial(
                collect_small_frame, cascade=cascade, candidates=done.paths[0].parent
            )
            step = collect_first_stage(
                folders, work / name, collect, models, detection, resume=resume,
                max_frames=limit, executor=executor, strict=strict, progress=progress,
                desc=name, stamp_name='small_fingerprint.json',
                extra_fingerprint={
                    'supports_cascade': supports,
                    'support_min_confidence': detection.support_min_confidence,
                    'small_object_search': detection.small_object_search,
                },
            )  # fmt: skip
            small_log[name] = {'failed_frames': step.failed, 'seconds': round(step.seconds, 1)}
            found = {p.name: read_small_candidates(p) for p in step.paths}
            return [
                (boxes + found.get(p.name, []), truth, room)
                for p, (boxes, truth, room) in zip(done.paths, before, strict=True)
            ]

        frames = step_small(data, collected, frames, 'small', max_frames)
        if validated is not None:
            held_out = step_small(validation, validated, held_out, 'validation_small', None)
        cascade = fit(frames, held_out)
    calibration = {}
    if training.loss == 'logistic':  # sigmoid(z + z') is the fitted probability itself
        where = f'logistic fit on {len(frames)} training frames'
        calibration = {c: ScoreCalibration(1.0, 0.0, where) for c in categories}
    log = {
        'data': [str(Path(d).resolve()) for d in data],
        'frames': len(frames),
        'failed_frames': collected.failed,
        'first_stage_models': str(source.resolve()),
        'fingerprint': collected.fingerprint,
        'examples': cascade.metadata['examples'],
        'training': to_flat(training),
        'collect_seconds': round(collected.seconds, 1),
        'small_objects': {
            'categories': small,
            'small_object_search': detection.small_object_search,
            'support_min_confidence': detection.support_min_confidence,
            **small_log,
        },
        **(
            {
                'validation': [str(Path(d).resolve()) for d in validation],
                'validation_frames': len(held_out),
                'validation_ap': cascade.metadata.get('validation_ap', {}),
                'gammas': dict(zip(categories, cascade.gammas)),
            }
            if validation
            else {}
        ),
        'trained_utc': datetime.now(UTC).isoformat(timespec='seconds'),
    }
    cascade = replace(cascade, calibration=calibration, metadata=log)
    save_cascade_model(out, cascade)
    write_json_report(out.with_name(out.name + '.log.json'), log)
    return log
