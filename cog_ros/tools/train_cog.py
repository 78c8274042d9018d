"""``cog-ros train cog`` / ``cog-ros eval detection``: first-stage COG cuboid detectors.

Training reads every SUN RGB-D frame under ``data`` (raw layout, e.g. ``cog-ros synth indoor``
output, or VoteNet-processed folders), prepares each frame's features once and trains one
S-SVM detector per category; models go to ``out/cog_<category>.npz`` + ``.json``. Evaluation
runs models on the frames under ``data`` and reports per-category AP at 3D IoU 0.25 (SUN RGB-D
toolbox rules).
"""

from __future__ import annotations

import json
import math
import time
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from cog_ros.core.cog.detector import (
    AnnotatedScene,
    CogModel,
    annotate_frame,
    detect_in_frame,
    train_cog_model,
)
from cog_ros.core.cog.hypotheses import HypothesisParams
from cog_ros.core.cog.model_io import load_cog_model, save_cog_model
from cog_ros.core.cog.params import CogParams
from cog_ros.core.datasets.sunrgbd import SunRgbdFrame
from cog_ros.core.datasets.sunrgbd_sources import sunrgbd_frame_sources
from cog_ros.core.errors import DatasetError, InputError
from cog_ros.core.metrics.sunrgbd import average_precision, normalize_category
from cog_ros.core.scene3d import Cuboid


def _frame_loaders(data: Path, max_frames: int | None) -> list[tuple[str, Any]]:
    if max_frames is not None and max_frames < 1:
        raise InputError(f'--max-frames: expected >= 1, got {max_frames}')
    sources = sunrgbd_frame_sources(Path(data))
    names = sorted(sources)
    if max_frames is not None:
        names = names[:max_frames]
    return [(name, sources[name]) for name in names]


def _has_category(frame: SunRgbdFrame, categories: set[str]) -> bool:
    return any(normalize_category(b.category) in categories for b in frame.objects)


def train_cog_command(
    data: Path,
    categories: list[str],
    out: Path,
    *,
    max_frames: int | None,
    seed: int,
    progress: bool,
    lam: float = 1e-2,
    max_epochs: int = 10,
    params: CogParams = CogParams(),
    hypothesis_params: HypothesisParams = HypothesisParams(),
) -> None:
    """Train one detector per category on the frames under ``data``; write them to ``out``."""
    wanted = {normalize_category(c) for c in categories}
    if not wanted:
        raise InputError('categories: expected at least one category, got none')
    rng = np.random.default_rng(seed)
    loaders = _frame_loaders(data, max_frames)
    scenes: list[AnnotatedScene] = []
    names: list[str] = []
    start = time.perf_counter()
    for name, load in tqdm(loaders, desc='prepare', unit='frame', disable=not progress):
        frame = load()
        if _has_category(frame, wanted):
            scenes.append(
                annotate_frame(frame, params=params, hypothesis_params=hypothesis_params, rng=rng)
            )
            names.append(name)
    prepare_s = time.perf_counter() - start
    out = Path(out)
    for category in sorted(wanted):
        count = sum(normalize_category(b.category) == category for s in scenes for b in s.boxes)
        if count == 0:
            raise DatasetError(f'{data}: no {category!r} box in the {len(loaders)} frames read')
        bar = tqdm(
            total=len(scenes), desc=f'{category} windows', unit='frame', disable=not progress
        )

        def advance(_: int, bar: tqdm = bar) -> None:
            bar.update()

        def report(epoch: int, gap: float, category: str = category) -> None:
            tqdm.write(f'{category}: epoch {epoch}: duality gap {gap:.5f}')

        start = time.perf_counter()
        model, result = train_cog_model(
            scenes,
            category,
            params=params,
            hypothesis_params=hypothesis_params,
            lam=lam,
            max_epochs=max_epochs,
            rng=rng,
            on_scene=advance,
            on_epoch=report,
        )
        bar.close()
        metadata = {
            **model.metadata,
            'training_data': {
                'root': str(Path(data).resolve()),
                'frames_read': len(loaders),
                'frames_used': len(names),
                'max_frames': max_frames,
                'first_frames': names[:20],
            },
            'seed': seed,
            'trained_utc': datetime.now(UTC).isoformat(timespec='seconds'),
            'prepare_seconds': round(prepare_s, 2),
            'train_seconds': round(time.perf_counter() - start, 2),
        }
        model = CogModel(
            model.category,
            model.w,
            model.templates,
            model.params,
            model.hypothesis_params,
            metadata,
        )
        npz, _ = save_cog_model(out / f'cog_{category}', model)
        tqdm.write(
            f'{category}: {result.epochs} epochs, gap {result.duality_gaps[-1]:.5f} -> {npz}'
        )


def load_models(path: Path) -> list[CogModel]:
    """One model file (``.npz``/``.json``/stem) or every ``*.npz`` model in a folder."""
    path = Path(path)
    if path.is_dir():
        files = sorted(path.glob('*.npz'))
        if not files:
            raise DatasetError(f'{path}: no *.npz model file in this folder')
        return [load_cog_model(f) for f in files]
    return [load_cog_model(path)]


def _nan_to_none(value: float) -> float | None:
    return None if math.isnan(value) else value


def eval_cog_command(
    data: Path,
    model: Path,
    *,
    max_frames: int | None,
    json_out: Path | None,
    progress: bool = False,
    iou_threshold: float = 0.25,
) -> dict[str, Any]:
    """Per-category AP (IoU ``iou_threshold``, toolbox rules) of the models on ``data``."""
    models = load_models(model)
    loaders = _frame_loaders(data, max_frames)
    detections: dict[str, list[Cuboid]] = {}
    truth: dict[str, list[Cuboid]] = {}
    start = time.perf_counter()
    for name, load in tqdm(loaders, desc='detect', unit='frame', disable=not progress):
        frame = load()
        detections[name] = detect_in_frame(frame, models, rng=np.random.default_rng(0))
        truth[name] = list(frame.objects)
    seconds = time.perf_counter() - start
    per_category: dict[str, Any] = {}
    for m in models:
        result = average_precision(
            detections, truth, category=m.category, iou_threshold=iou_threshold
        )
        per_category[m.category] = {
            'ap': _nan_to_none(result.ap),
            'num_gt': result.num_gt,
            'num_detections': len(result.scores),
            'true_positives': int(result.is_tp.sum()),
        }
    scored = [v['ap'] for v in per_category.values() if v['ap'] is not None]
    report = {
        'data': str(Path(data).resolve()),
        'model': str(Path(model).resolve()),
        'frames': len(loaders),
        'iou_threshold': iou_threshold,
        'categories': per_category,
        'mAP': float(np.mean(scored)) if scored else None,
        'seconds_per_frame': seconds / max(len(loaders), 1),
    }
    if json_out is not None:
        Path(json_out).parent.mkdir(parents=True, exist_ok=True)
        Path(json_out).write_text(json.dumps(report, indent=2) + '\n')
    return report
