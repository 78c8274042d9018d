"""``cog-ros train support``: latent support surfaces for the large-object models (thesis §3.3.2).

Step 1 runs the node's first stage (the models without latent surfaces, the node's
``detection.candidates`` boxes per category at ``candidate_min_confidence``) on every
annotated frame under the ``--data`` folders and stores, per frame, the candidates (raw S-SVM
``z``), the ground-truth boxes of the modelled categories with their own ``z`` and, for both,
the surface slices of :func:`cog_ros.core.cog.latent_surface.surface_slices` (float16) in
``WORK/surfaces/<frame>.npz`` (written whole, then renamed; ``--resume`` skips frames done and
refuses a work folder of other models, as ``train context``). Step 2 builds the examples of each
category (one per ground-truth box, one negative per frame without the category; candidates
nearer another box of the category than this one are left out, as in the first stage's
training) and trains the latent S-SVM by CCCP from the thesis' initialisation
(:func:`~cog_ros.core.cog.latent_surface.train_latent_surface`). ``OUT`` receives every file
of the model folder, the large models with their latent surface, score → confidence maps
fitted on the training candidates (recalibrate on held-out frames with ``cog-ros calibrate
cog --stage first``) and ``OUT/latent_surface.log.json``. The copied context cascade was fitted
on first-stage scores: retrain it on ``OUT`` (``cog-ros train context --model OUT``, other
frames) before using ``OUT`` with ``detection.stage`` 'full', then ``calibrate cog --stage full``.
"""

from __future__ import annotations

import json
import shutil
import time
from collections.abc import Sequence
from dataclasses import replace
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from cog_ros.core.cog.calibration import fit_platt
from cog_ros.core.cog.cascade import cascade_labels
from cog_ros.core.cog.descriptor import cuboid_features
from cog_ros.core.cog.detector import CogModel
from cog_ros.core.cog.latent_surface import (
    SURFACE_SLICES,
    LatentExample,
    initial_surface,
    surface_scores,
    surface_slices,
    train_latent_surface,
)
from cog_ros.core.cog.model_io import save_cog_model
from cog_ros.core.cog.params import CELL_CHANNELS, scene_key
from cog_ros.core.cog.pipeline import first_stage_candidates, prepare_scenes
from cog_ros.core.cog.scene_features import sunrgbd_rgbd
from cog_ros.core.cog.ssvm import cuboid_loss
from cog_ros.core.cog.working_set import atomic_save_npz
from cog_ros.core.errors import InputError
from cog_ros.core.metrics.sunrgbd import cuboid_iou_matrix, normalize_category
from cog_ros.core.scene3d import Cuboid
from cog_ros.tools.eval_detection import (
    load_models,
    node_detection_params,
    packaged_model_dir,
)
from cog_ros.tools.executor import ExecutorSpec
from cog_ros.tools.reports import write_json_report
from cog_ros.tools.train_context import Job, box_rows, collect_first_stage, row_boxes

LOG_NAME = 'latent_surface.log.json'


def collect_surface_frame(job: Job) -> int | None:
    """Step 1 for one frame; returns its number of candidates (None: not annotated)."""
    load, models, detection, out = job
    frame = load()
    if not frame.annotated:
        return None
    rgb, depth, camera, rotation = sunrgbd_rgbd(frame)
    scenes = prepare_scenes(
        rgb, depth, camera, rotation, models, max_depth_m=detection.max_depth_m
    )
    found = first_stage_candidates(
        rgb, depth, camera, rotation, models,
        max_detections=detection.candidates,
        min_confidence=detection.candidate_min_confidence,
        params=detection, scenes=scenes,
    )  # fmt: skip
    by_category = {m.category: m for m in models}
    truth = [b for b in frame.objects if normalize_category(b.category) in by_category]
    truth = [replace(b, category=normalize_category(b.category)) for b in truth]

    def slices_of(boxes: list[Cuboid], with_z: bool) -> tuple[np.ndarray, np.ndarray]:
        """(N, slices, d) float16 slices of the boxes, in order, and with ``with_z`` their
        (N,) first-stage z (a candidate's is its score already)."""
        d = models[0].params.cells_per_axis ** 2 * CELL_CHANNELS
        out_slices = np.zeros((len(boxes), SURFACE_SLICES, d), np.float16)
        out_z = np.zeros(len(boxes))
        for category in dict.fromkeys(b.category for b in boxes):
            m = by_category[category]
            scene = scenes[scene_key(m.params)]
            rows = [i for i, b in enumerate(boxes) if b.category == category]
            mine = [boxes[i] for i in rows]
            out_slices[rows] = surface_slices(scene, mine, params=m.params)
            if with_z:
                out_z[rows] = cuboid_features(scene, mine, params=m.params) @ m.w
        return out_slices, out_z

    box_slices, _ = slices_of(found.boxes, with_z=False)
    truth_slices, truth_z = slices_of(truth, with_z=True)
    boxes, box_names = box_rows(found.boxes)
    truth_rows, truth_names = box_rows(truth)
    atomic_save_npz(
        out,
        {
            'boxes': boxes,
            'box_categories': box_names,
            'box_slices': box_slices,
            'truth': truth_rows,
            'truth_categories': truth_names,
            'truth_z': truth_z,
            'truth_slices': truth_slices,
        },
    )
    return len(found.boxes)


def category_examples(frames: Sequence[dict[str, Any]], category: str) -> list[LatentExample]:
    """Step 2's examples of one category from the step-1 files (module docstring)."""
    out: list[LatentExample] = []
    for f in frames:
        rows = np.flatnonzero(f['box_categories'] == category)
        boxes = row_boxes(f['boxes'][rows], f['box_categories'][rows])
        z = f['boxes'][rows, 7]
        slices = f['box_slices'][rows]
        truth_rows = np.flatnonzero(f['truth_categories'] == category)
        if not len(truth_rows):
            out.append(LatentExample(z, slices, np.ones(len(rows))))
            continue
        truths = row_boxes(f['truth'][truth_rows], f['truth_categories'][truth_rows])
        iou = cuboid_iou_matrix(boxes, truths) if boxes else np.zeros((0, len(truths)))
        for k, t in enumerate(truths):
            keep = np.all(iou[:, k : k + 1] >= iou, axis=1) if len(boxes) else np.zeros(0, bool)
            mine = [b for b, kept in zip(boxes, keep) if kept]
            out.append(
                LatentExample(
                    z[keep],
                    slices[keep],
                    cuboid_loss(t, mine),
                    float(f['truth_z'][truth_rows[k]]),
                    f['truth_slices'][truth_rows[k]],
                )
            )
    return out


def _read_frame(path: Path) -> dict[str, Any]:
    with np.load(path, allow_pickle=False) as f:
        return {key: f[key] for key in f.files}


def _calibration(frames: Sequence[dict[str, Any]], model: CogModel, source: str):
    """Platt map of the latent scores of the training candidates (true: a ground-truth box's
    best candidate at IoU >= 0.25)."""
    scores, labels = [], []
    assert model.surface is not None
    for f in frames:
        rows = np.flatnonzero(f['box_categories'] == model.category)
        if not len(rows):
            continue
        boxes = row_boxes(f['boxes'][rows], f['box_categories'][rows])
        t = np.flatnonzero(f['truth_categories'] == model.category)
        truth = row_boxes(f['truth'][t], f['truth_categories'][t])
        s, _ = surface_scores(f['boxes'][rows, 7], f['box_slices'][rows], model.surface)
        scores.append(s)
        labels.append(cascade_labels(boxes, truth))
    return fit_platt(np.concatenate(scores), np.concatenate(labels), source=source)


def train_support_command(
    data: Sequence[Path],
    out: Path,
    *,
    model: Path | None = None,
    work: Path | None = None,
    resume: bool = False,
    lam: float = 0.01,
    rounds: int = 5,
    epochs: int = 30,
    max_frames: int | None = None,
    seed: int = 0,
    categories: Sequence[str] | None = None,
    executor: ExecutorSpec | None = None,
    strict: bool = False,
    progress: bool = False,
) -> dict[str, Any]:
    """Steps 1 and 2 of the module docstring; returns the training log."""
    source = packaged_model_dir() if model is None else Path(model)
    if not source.is_dir():
        raise InputError(f'--model: expected a folder of cog_<category> models, got {source}')
    out = Path(out)
    if out.resolve() == source.resolve():
        raise InputError(f'-o {out}: expected another folder than the models it starts from')
    models = [replace(m, surface=None) for m in load_models(source) if not m.on_supports]
    wanted = [m.category for m in models] if categories is None else list(categories)
    unknown = sorted(set(wanted) - {m.category for m in models})
    if unknown:
        raise InputError(f'--categories {unknown}: no large-object model of them in {source}')
    # no time budget: training data must not depend on how loaded the machine was
    detection = replace(node_detection_params(), threads=1, time_budget_s=0.0)
    work = out.with_name(out.name + '.work') if work is None else Path(work)
    collected = collect_first_stage(
        data, work / 'surfaces', collect_surface_frame, models, detection, resume=resume,
        max_frames=max_frames, executor=executor, strict=strict, progress=progress,
        desc='surfaces',
    )  # fmt: skip
    frames = [_read_frame(path) for path in collected.paths]
    out.mkdir(parents=True, exist_ok=True)
    for item in source.iterdir():
        if item.is_file():
            shutil.copy2(item, out / item.name)
    log: dict[str, Any] = {
        'data': [str(Path(d).resolve()) for d in data],
        'frames': len(frames),
        'failed_frames': collected.failed,
        'first_stage_models': str(source.resolve()),
        'fingerprint': collected.fingerprint,
        'lam': lam,
        'collect_seconds': round(collected.seconds, 1),
        'categories': {},
    }
    rng = np.random.default_rng(seed)
    for m in models:
        if m.category not in wanted:
            continue
        begin = time.perf_counter()
        examples = category_examples(frames, m.category)
        if not any(ex.positive for ex in examples):
            tqdm.write(f'{m.category}: no ground-truth box in the training frames; left as is')
            continue
        result = train_latent_surface(
            examples,
            initial_surface(m.w, m.params, rng=rng),
            lam=lam,
            rounds=rounds,
            epochs=epochs,
            rng=rng,
            on_round=lambda e, c=m.category: tqdm.write(f'{c}: {json.dumps(e)}'),
        )
        trained = replace(m, surface=result.model)
        where = f'Platt fit on the {len(frames)} latent-surface training frames'
        calibration = _calibration(frames, trained, where)
        entry = {
            'examples': len(examples),
            'positive': sum(ex.positive for ex in examples),
            'cccp_rounds': result.rounds,
            'converged': result.converged,
            'seconds': round(time.perf_counter() - begin, 1),
        }
        log['categories'][m.category] = entry
        metadata = {**m.metadata, 'latent_surface_training': entry}
        save_cog_model(
            out / f'cog_{m.category}',
            replace(trained, calibration=calibration, metadata=metadata),
        )
    log['trained_utc'] = datetime.now(UTC).isoformat(timespec='seconds')
    write_json_report(out / LOG_NAME, log)
    return log
