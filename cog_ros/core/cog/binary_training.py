"""Baseline trainer: a binary linear SVM with hard-negative mining (the comparison for the S-SVM).

The classic detector recipe the thesis compares its structural SVM against (§3.2.1): every
ground-truth box is a positive (label +1, features φ(B)), and windows overlapping no
ground-truth box of the category by more than ``max_negative_iou`` (3D IoU) are negatives
(label −1). Negatives are mined in rounds: each round is one pass over every window of every
frame under the current ``w``, keeping each frame's ``negatives_per_frame`` highest-scoring
negatives (round 0, with ``w = 0``: a seeded random choice); they join a cache of at most
``max_negatives`` (the hardest under the current ``w`` are kept), and the SVM

    min_w  λ/2 ‖w‖² + 1/n Σ_i max(0, 1 − y_i w · x_i)      (n = number of positives)

is solved on positives + cache by dual coordinate descent (Hsieh et al., ICML 2008), warm
started from the previous round's dual variables. The objective weights every cached window
like a positive (C = 1 / (λ n)), so ``lam`` means what it means for the S-SVM.

State (``w``, the cache in float16, per-round log) is written to ``directory`` after every round,
so ``resume`` continues after the last finished round (also with more ``rounds`` than before).
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from cog_ros.core.cog.descriptor import cuboid_features
from cog_ros.core.cog.hypotheses import HypothesisParams, SizeTemplates, window_grids
from cog_ros.core.cog.mining import window_key, window_truth_ious
from cog_ros.core.cog.params import CogParams
from cog_ros.core.cog.scene_features import SceneFeatures
from cog_ros.core.cog.training import OrderedMap, TrainingFrame, TrainingOutcome
from cog_ros.core.cog.working_set import atomic_save_npz
from cog_ros.core.config import param, to_flat
from cog_ros.core.errors import InputError
from cog_ros.core.scene3d import Cuboid

BINARY_LOG_VERSION = 1


@dataclass(frozen=True, slots=True)
class BinaryTrainingParams:
    """Tunables of the binary-SVM baseline (module docstring)."""

    lam: float = param(1e-2, 'regulariser lambda (as for the S-SVM)', (1e-9, 1e6))
    rounds: int = param(4, 'hard-negative mining rounds', (1, 1000))
    negatives_per_frame: int = param(10, 'hardest negatives kept per frame and round', (1, 10**5))
    max_negatives: int = param(40_000, 'negative cache size', (1, 10**7))
    max_negative_iou: float = param(
        0.3, 'windows overlapping a truth more are not negatives', (0, 1)
    )
    solver_epochs: int = param(
        40, 'dual coordinate descent epochs per round (at most)', (1, 10**5)
    )
    solver_tolerance: float = param(
        1e-3, 'stop when the projected-gradient spread is below', (0, 1)
    )


def mine_negatives(
    scene: SceneFeatures,
    floor_z_m: float,
    truths: Sequence[Cuboid],
    templates: SizeTemplates,
    w: np.ndarray,
    *,
    count: int,
    max_iou: float,
    rng: np.random.Generator,
    params: CogParams = CogParams(),
    hypothesis_params: HypothesisParams = HypothesisParams(),
) -> tuple[np.ndarray, np.ndarray]:
    """(m, D) float32 features and (m,) int64 keys of the ``count`` best-scoring windows of one
    frame that overlap no truth by more than ``max_iou`` (``w`` all zero: a random choice)."""
    w = np.asarray(w, np.float64)
    random = not np.any(w)
    best: list[tuple[float, int, Any]] = []  # (value, key, grid, row)
    for g, grid in enumerate(
        window_grids(
            scene, templates, floor_z_m, params=params, hypothesis_params=hypothesis_params
        )
    ):
        if not len(grid):
            continue
        value = rng.random(len(grid)) if random else grid.scores(w, params=params)
        if truths:
            overlap = window_truth_ious(grid, truths, floor_z_m).max(axis=1)
            value = np.where(overlap <= max_iou, value, -np.inf)
        top = np.argsort(-value, kind='stable')[:count]
        top = top[np.isfinite(value[top])]
        best += [(float(value[t]), window_key(g, grid.starts[t]), (grid, int(t))) for t in top]
        best.sort(key=lambda item: -item[0])
        del best[count:]
    if not best:
        return np.zeros((0, params.descriptor_dim), np.float32), np.zeros(0, np.int64)
    features = np.array(
        [grid.features(np.array([t]), params=params)[0] for _, _, (grid, t) in best], np.float32
    )
    return features, np.array([key for _, key, _ in best], np.int64)


def solve_binary_svm(
    x: np.ndarray,
    y: np.ndarray,
    *,
    c: float,
    epochs: int,
    tolerance: float,
    rng: np.random.Generator,
    alpha: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """``w`` and the dual ``alpha`` of min ½‖w‖² + c Σ max(0, 1 − y_i w·x_i) (no separate bias:
    the descriptor carries a constant); ``alpha`` warm-starts the dual (clipped to [0, c])."""
    x = np.asarray(x, np.float32)
    y = np.asarray(y, np.float64)
    if x.ndim != 2 or y.shape != (len(x),) or not np.all(np.abs(y) == 1):
        raise InputError(f'expected x (N, D) and y (N,) in {{-1, 1}}, got {x.shape}, {y.shape}')
    alpha = np.zeros(len(x)) if alpha is None else np.clip(np.asarray(alpha, float), 0.0, c)
    w = (alpha * y) @ x.astype(np.float64)
    q = np.einsum('ij,ij->i', x, x, dtype=np.float64)
    for _ in range(epochs):
        lo, hi = math.inf, -math.inf
        for i in rng.permutation(len(x)):
            if q[i] <= 0:
                continue
            xi = x[i].astype(np.float64)
            g = y[i] * (w @ xi) - 1.0
            pg = min(g, 0.0) if alpha[i] <= 0 else max(g, 0.0) if alpha[i] >= c else g
            lo, hi = min(lo, pg), max(hi, pg)
            if pg != 0.0:
                new = min(max(alpha[i] - g / q[i], 0.0), c)
                w += (new - alpha[i]) * y[i] * xi
                alpha[i] = new
        if hi - lo <= tolerance:
            break
    return w, alpha


def _mine_binary_frame(
    job: tuple[int, TrainingFrame],
    *,
    w: np.ndarray,
    templates: SizeTemplates,
    positives: bool,
    training: BinaryTrainingParams,
    seed: int,
    round_index: int,
    params: CogParams,
    hypothesis_params: HypothesisParams,
) -> tuple[np.ndarray | None, np.ndarray, np.ndarray, float]:
    """One frame of a binary mining round: its positives' features (first round, else None),
    its hard negatives (float16) and their keys, and the seconds it took."""
    t = time.perf_counter()
    f, frame = job
    scene, floor_z = frame.loaded()
    phi = None
    if positives and frame.truths:
        phi = cuboid_features(scene, frame.truths, params=params)
    feats, keys = mine_negatives(
        scene, floor_z, frame.truths, templates, w,
        count=training.negatives_per_frame, max_iou=training.max_negative_iou,
        rng=np.random.default_rng([seed, round_index, f]), params=params,
        hypothesis_params=hypothesis_params,
    )  # fmt: skip
    return phi, feats.astype(np.float16), keys, time.perf_counter() - t


def train_binary_category(
    frames: Sequence[TrainingFrame],
    category: str,
    templates: SizeTemplates,
    directory: Path,
    *,
    params: CogParams = CogParams(),
    hypothesis_params: HypothesisParams = HypothesisParams(),
    training: BinaryTrainingParams = BinaryTrainingParams(),
    seed: int = 0,
    resume: bool = False,
    on_frame: Callable[[int, int, float], None] | None = None,
    parallel_map: OrderedMap = map,
) -> TrainingOutcome:
    """Train the baseline for ``category`` on ``frames`` (module docstring); ``parallel_map``
    as for :func:`~cog_ros.core.cog.training.train_category` (the mining of each round)."""
    if not any(f.truths for f in frames):
        raise InputError(f'frames: expected at least one frame with a {category!r} box')
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    fingerprint = {
        'category': category,
        'frames': [f.name for f in frames],
        'templates_m': np.round(templates.sizes_m, 6).tolist(),
        'cog_params': to_flat(params),
        'hypothesis_params': to_flat(hypothesis_params),
        'training': {k: v for k, v in to_flat(training).items() if k != 'rounds'},
    }
    fingerprint = json.loads(json.dumps(fingerprint))  # as stored (tuples -> lists)
    state_file, info_file = directory / 'binary_state.npz', directory / 'binary_log.json'
    info: dict[str, Any] = {'fingerprint': fingerprint, 'rounds': [], 'seconds': 0.0}
    arrays: dict[str, np.ndarray] = {}
    if resume and info_file.exists():
        info = json.loads(info_file.read_text())
        if info['fingerprint'] != fingerprint:
            raise InputError(f'{directory}: a binary run with other frames or parameters')
        with np.load(state_file) as stored:
            arrays = {k: stored[k] for k in stored.files}
    d = params.descriptor_dim
    positives = arrays.get('positives')
    negatives = arrays.get('negatives', np.zeros((0, d), np.float16))
    keys = arrays.get('keys', np.zeros((0, 2), np.int64))
    alpha = arrays.get('alpha')
    w = arrays.get('w', np.zeros(d))
    n_pos = sum(len(f.truths) for f in frames)
    c = 1.0 / (training.lam * n_pos)
    for r in range(len(info['rounds']), training.rounds):
        t0 = time.perf_counter()
        found, found_keys, pos = [], [], []
        mine = partial(
            _mine_binary_frame,
            w=w,
            templates=templates,
            positives=positives is None,
            training=training,
            seed=seed,
            round_index=r,
            params=params,
            hypothesis_params=hypothesis_params,
        )
        for f, (phi, feats, k, seconds) in enumerate(parallel_map(mine, enumerate(frames))):
            if phi is not None:
                pos.append(phi)
            found.append(feats)
            found_keys.append(np.column_stack([np.full(len(k), f), k]))
            if on_frame is not None:
                on_frame(r, f, seconds)
        if positives is None:
            positives = np.concatenate(pos).astype(np.float32)
        mined, new_keys = np.concatenate(found), np.concatenate(found_keys)
        violators = int(np.sum(mined.astype(np.float64) @ w > -1.0)) if r else 0
        fresh = ~_rows_in(new_keys, keys)
        negatives = np.concatenate([negatives, mined[fresh]])
        keys = np.concatenate([keys, new_keys[fresh]])
        neg_alpha = np.zeros(len(negatives))
        if alpha is not None:
            neg_alpha[: len(alpha) - len(positives)] = alpha[len(positives) :]
        if len(negatives) > training.max_negatives:  # keep the hardest under the current w
            keep = np.sort(np.argsort(-(negatives.astype(np.float64) @ w), kind='stable')[
                : training.max_negatives])  # fmt: skip
            negatives, keys, neg_alpha = negatives[keep], keys[keep], neg_alpha[keep]
        x = np.concatenate([positives, negatives.astype(np.float32)])
        y = np.concatenate([np.ones(len(positives)), -np.ones(len(negatives))])
        start = None if alpha is None else np.concatenate([alpha[: len(positives)], neg_alpha])
        w, alpha = solve_binary_svm(
            x, y, c=c, epochs=training.solver_epochs, tolerance=training.solver_tolerance,
            rng=np.random.default_rng([seed, r]), alpha=start,
        )  # fmt: skip
        hinge = np.maximum(0.0, 1.0 - y * (x.astype(np.float64) @ w))
        info['rounds'].append({
            'round': r,
            'negatives': len(negatives),
            'new_negatives': int(fresh.sum()),
            'violating_new_negatives': violators,
            'objective': float(training.lam / 2 * w @ w + hinge.sum() / n_pos),
            'seconds': time.perf_counter() - t0,
        })  # fmt: skip
        info['seconds'] += time.perf_counter() - t0
        atomic_save_npz(state_file, {'w': w, 'alpha': alpha, 'positives': positives,
                                  'negatives': negatives, 'keys': keys})  # fmt: skip
        tmp = info_file.with_suffix('.tmp')
        tmp.write_text(json.dumps(info, indent=1))
        tmp.replace(info_file)
    log = {
        'format_version': BINARY_LOG_VERSION,
        'solver': 'binary_svm_hard_negatives',
        'category': category,
        'frames': len(frames),
        'positive_frames': int(sum(bool(f.truths) for f in frames)),
        'examples': n_pos,
        'rounds': info['rounds'],
        'train_seconds': info['seconds'],
    }
    return TrainingOutcome(np.asarray(w, np.float64).copy(), log, False)


def _rows_in(rows: np.ndarray, table: np.ndarray) -> np.ndarray:
    """Whether each (frame, key) row of ``rows`` is in ``table``."""
    if not len(table) or not len(rows):
        return np.zeros(len(rows), bool)
    seen = {(int(a), int(b)) for a, b in table}
    return np.array([(int(a), int(b)) in seen for a, b in rows], bool)
