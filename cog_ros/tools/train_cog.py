"""``cog-ros train cog``: first-stage COG detectors trained at dataset scale, resumable.

1. *Prepare* (once per frame, shared by all categories and runs): every frame under ``data`` is
   read, its scene features are computed (in ``workers`` processes) and written to
   ``<work>/scenes/`` with its boxes in ``<work>/scenes/index.json``. Frames already there are
   not read again.
2. *Train* each category (:func:`cog_ros.core.cog.training.train_category`): the frames that
   contain it, plus ``negatives_per_positive`` times as many frames without it (drawn with the
   seed), state and checkpoints in ``<work>/<category>/``, a JSON log in
   ``<work>/<category>/log.json``. ``resume`` continues every step where it stopped.
3. The model goes to ``out/cog_<category>.npz`` + ``.json`` (metadata: data, timings, gaps).
"""

from __future__ import annotations

import json
import os
import re
from datetime import UTC, datetime
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from cog_ros.core.cog.binary_training import BinaryTrainingParams, train_binary_category
from cog_ros.core.cog.detector import CogModel
from cog_ros.core.cog.hypotheses import HypothesisParams, SizeTemplates, scene_floor_z
from cog_ros.core.cog.model_io import save_cog_model
from cog_ros.core.cog.params import CogParams, descriptor_mask, scene_key
from cog_ros.core.cog.scene_cache import (
    cached_point_count,
    load_scene_features,
    save_scene_features,
)
from cog_ros.core.cog.scene_features import SceneFeatures, prepare_sunrgbd_scene
from cog_ros.core.cog.support import SUPPORT_CATEGORIES
from cog_ros.core.cog.training import TrainingFrame, TrainingParams, train_category
from cog_ros.core.config import to_flat
from cog_ros.core.errors import DatasetError, InputError
from cog_ros.core.metrics.sunrgbd import normalize_category
from cog_ros.core.scene3d import Cuboid
from cog_ros.tools.eval_detection import frame_loaders
from cog_ros.tools.executor import ExecutorSpec, Failures, FrameExecutor, open_executor

_INDEX = 'index.json'


def _box_doc(box: Cuboid) -> dict[str, Any]:
    return {
        'category': normalize_category(box.category),
        'center_m': [float(v) for v in box.center_m],
        'size_m': [float(v) for v in box.size_m],
        'yaw_rad': float(box.yaw_rad),
    }


def _box(doc: dict[str, Any]) -> Cuboid:
    return Cuboid(doc['category'], doc['center_m'], doc['size_m'], doc['yaw_rad'])


def _cache_name(name: str) -> str:
    return re.sub(r'[^A-Za-z0-9_.-]+', '__', name) + '.npz'


def _prepare_one(load, path: Path, params: CogParams, seed: int) -> dict[str, Any]:
    frame = load()
    scene = prepare_sunrgbd_scene(frame, params=params, rng=np.random.default_rng(seed))
    save_scene_features(path, scene, params=params)
    return {
        'boxes': [_box_doc(b) for b in frame.objects],
        'annotated': frame.annotated,
        'points': scene.num_points,
    }


def prepare_frames(
    data: Path,
    work: Path,
    *,
    params: CogParams,
    max_frames: int | None,
    pool: FrameExecutor,
    seed: int,
    progress: bool,
    strict: bool = False,
) -> tuple[dict[str, dict[str, Any]], list[dict[str, str]]]:
    """``{frame name: {'file', 'boxes'}}`` of the (first ``max_frames``) frames under ``data``,
    their features cached under ``work/scenes`` (module docstring), and the frames that could
    not be read (``[{'frame', 'error'}]``, each warned about; ``strict``: raise instead)."""
    sources = dict(frame_loaders(data, max_frames))
    names = list(sources)
    folder = Path(work) / 'scenes'
    folder.mkdir(parents=True, exist_ok=True)
    index_path = folder / _INDEX
    index: dict[str, dict[str, Any]] = {}
    if index_path.exists():
        try:
            doc = json.loads(index_path.read_text())
        except ValueError as exc:
            raise DatasetError(f'{index_path}: not JSON ({exc})') from exc
        if doc.get('scene_params') == dict(scene_key(params)):
            index = doc['frames']
    todo = [n for n in names if n not in index or not (folder / index[n]['file']).exists()]
    for name in names:  # caches written before the point count was recorded
        if name not in todo and 'points' not in index[name]:
            index[name]['points'] = cached_point_count(folder / index[name]['file'])

    def flush() -> None:
        # Trainings of other categories may share the folder: a temporary file of this
        # process's own, and no rewrite when this one prepared nothing.
        if not todo and index_path.exists():
            return
        tmp = index_path.with_name(f'.{_INDEX}.{os.getpid()}.tmp')
        tmp.write_text(json.dumps({'scene_params': dict(scene_key(params)), 'frames': index}))
        os.replace(tmp, index_path)

    bar = tqdm(total=len(todo), desc='prepare features', unit='frame', disable=not progress)
    jobs = [partial(_prepare_one, sources[n], folder / _cache_name(n), params, seed) for n in todo]

    failures = Failures(strict, tqdm.write)
    try:
        for k, (name, entry) in enumerate(zip(todo, pool.imap(_run_job, jobs), strict=True)):
            if failures.ok(name, entry):
                index[name] = {'file': _cache_name(name), **entry}
            bar.update()
            if k % 20 == 19:
                flush()
    finally:
        flush()
        bar.close()
    unreadable = {f['frame'] for f in failures.failed}
    return {n: index[n] for n in names if n not in unreadable}, failures.failed


def _run_job(job) -> dict[str, Any]:
    return job()


def _load_cached(path: Path, params: CogParams, quantile: float) -> tuple[SceneFeatures, float]:
    scene = load_scene_features(path, params=params)
    return scene, scene_floor_z(scene, quantile=quantile)


def category_frames(
    index: dict[str, dict[str, Any]],
    folder: Path,
    category: str,
    *,
    params: CogParams,
    hypothesis_params: HypothesisParams,
    negatives_per_positive: float,
    seed: int,
) -> list[TrainingFrame]:
    """The frames with ``category`` boxes and a seeded draw of annotated frames without (a
    frame with no annotation at all is never a negative)."""
    positives, negatives = [], []
    for name, entry in index.items():
        if not entry.get('annotated', True) and not entry['boxes']:
            continue
        if entry['points'] == 0:  # nothing to score: no window, no features (counted by caller)
            continue
        truths = tuple(_box(b) for b in entry['boxes'] if b['category'] == category)
        load = partial(
            _load_cached, folder / entry['file'], params, hypothesis_params.floor_quantile
        )
        supports = ()
        if hypothesis_params.placement == 'support':
            supports = tuple(
                _box(b) for b in entry['boxes'] if b['category'] in SUPPORT_CATEGORIES
            )
        frame = TrainingFrame(name, truths, load, supports)
        (positives if truths else negatives).append(frame)
    count = min(len(negatives), round(negatives_per_positive * len(positives)))
    rng = np.random.default_rng([seed, sum(map(ord, category))])
    chosen = sorted(rng.choice(len(negatives), size=count, replace=False)) if count else []
    return positives + [negatives[i] for i in chosen]


def train_cog_command(
    data: Path,
    categories: list[str],
    out: Path,
    *,
    work: Path | None = None,
    resume: bool = False,
    max_frames: int | None = None,
    seed: int = 0,
    workers: int = 2,
    negatives_per_positive: float = 1.0,
    templates: int = 4,
    solver: str = 'ssvm',
    training: TrainingParams = TrainingParams(),
    params: CogParams = CogParams(),
    hypothesis_params: HypothesisParams = HypothesisParams(),
    progress: bool = True,
    executor: ExecutorSpec | None = None,
    strict: bool = False,
) -> dict[str, dict[str, Any]]:
    """Train one model per category (module docstring); returns each category's log.
    ``executor`` (default: ``workers`` local processes) prepares the features and runs the
    mining passes (both solvers); the solver's epochs stay here. ``strict``: stop at an
    unreadable frame instead of leaving it out (named in the log's ``frames_unreadable``)."""
    if solver not in ('ssvm', 'binary'):
        raise InputError(f"solver: expected 'ssvm' or 'binary', got {solver!r}")
    # Raises unless params suit the feature set; None: every descriptor entry is learned.
    masked = descriptor_mask(params, training.feature_set) is not None
    if solver == 'binary' and hypothesis_params.placement != 'floor':
        raise InputError(
            'solver: the binary baseline mines floor-standing windows only; small-object '
            "models (placement 'support') train with the S-SVM"
        )
    if solver == 'binary' and masked:
        raise InputError(
            f'feature_set: the binary solver learns from every descriptor entry, '
            f'got {training.feature_set!r}'
        )
    wanted = sorted({normalize_category(c) for c in categories})
    if not wanted:
        raise InputError('categories: expected at least one category, got none')
    out = Path(out)
    work = out / '.work' if work is None else Path(work)
    started = datetime.now(UTC).isoformat(timespec='seconds')
    spec = executor or ExecutorSpec(workers=workers)
    with open_executor(spec) as pool:
        index, unreadable = prepare_frames(
            data,
            work,
            params=params,
            max_frames=max_frames,
            pool=pool,
            seed=seed,
            progress=progress,
            strict=strict,
        )
        empty = sorted(n for n, e in index.items() if e['points'] == 0)
        logs = {}
        for category in wanted:
            frames = category_frames(
                index,
                work / 'scenes',
                category,
                params=params,
                hypothesis_params=hypothesis_params,
                negatives_per_positive=negatives_per_positive,
                seed=seed,
            )
            if empty:
                tqdm.write(
                    f'{category}: {len(empty)} frame(s) without valid depth points left out '
                    f'({", ".join(empty[:3])}{", ..." if len(empty) > 3 else ""})'
                )
            boxes = [b for f in frames for b in f.truths]
            if not boxes:
                raise DatasetError(f'{data}: no {category!r} box in the {len(index)} frames read')
            sizes = SizeTemplates.clustered(category, boxes, count=templates)
            bar = tqdm(
                desc=f'{category} pass', unit='frame', total=len(frames), disable=not progress
            )

            def on_frame(r: int, f: int, _s: float, bar: tqdm = bar, category: str = category):
                if f == 0 or bar.n > f:
                    bar.reset()
                bar.set_description(f'{category} pass {r}', refresh=False)
                bar.update(f + 1 - bar.n)  # a resumed pass starts at its checkpoint

            def on_pass(entry: dict[str, Any], category: str = category) -> None:
                tqdm.write(
                    f'{category}: pass {entry["round"]}: duality gap {entry["duality_gap"]:.5f} '
                    f'(primal {entry["primal"]:.5f}), {entry["constraints"]} constraints, '
                    f'{entry["seconds"]:.0f} s'
                )

            def on_epoch(entry: dict[str, Any], bar: tqdm = bar) -> None:
                bar.set_postfix(epoch=entry['epoch'], ws_gap=f'{entry["working_set_gap"]:.4f}')

            run_dir = work / (f'{category}_binary' if solver == 'binary' else category)
            common = dict(
                params=params,
                hypothesis_params=hypothesis_params,
                seed=seed,
                resume=resume,
                on_frame=on_frame,
            )
            if solver == 'binary':
                binary = BinaryTrainingParams(lam=training.lam, rounds=training.rounds)
                outcome = train_binary_category(
                    frames, category, sizes, run_dir, training=binary,
                    parallel_map=pool.ordered_map, **common,
                )  # fmt: skip
            else:
                outcome = train_category(
                    frames, category, sizes, run_dir, training=training, on_pass=on_pass,
                    on_epoch=on_epoch, parallel_map=pool.ordered_map, **common,
                )  # fmt: skip
            bar.close()
            log = {
                **outcome.log,
                'training_params': to_flat(training),
                'negatives_per_positive': negatives_per_positive,
                'data': str(Path(data).resolve()),
                'frames_read': len(index),
                'frames_unreadable': unreadable,
                'executor': {'kind': spec.kind, 'workers': pool.workers},
                'max_frames': max_frames,
                'seed': seed,
                'started_utc': started,
                'finished_utc': datetime.now(UTC).isoformat(timespec='seconds'),
                'converged': outcome.converged,
            }
            (run_dir / 'log.json').write_text(json.dumps(log, indent=2) + '\n')
            summary = {k: v for k, v in log.items() if k != 'epochs'}
            model = CogModel(category, outcome.w, sizes, params, hypothesis_params, summary)
            npz, _ = save_cog_model(out / f'cog_{category}', model)
            if solver == 'binary':
                last = outcome.log['rounds'][-1]
                done = f'{len(outcome.log["rounds"])} rounds, {last["negatives"]} negatives'
            else:
                passes = len(outcome.log['passes'])
                done = f'gap {outcome.log["duality_gap"]:.5f} after {passes} passes'
            tqdm.write(f'{category}: {done}, {outcome.log["train_seconds"]:.0f} s -> {npz}')
            logs[category] = log
        return logs
