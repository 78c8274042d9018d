"""Training one category's first-stage detector at dataset scale: mining rounds + working sets.

Each round is one exact pass over the frames (:func:`cog_ros.core.cog.mining.mine_frame` under
the current ``w``: every example's exact hinge, so the round reports the true duality gap of
``w``, and its most violating windows join the on-disk working sets), followed — unless the gap
is small enough or it was the last round — by BCFW epochs over the working sets
(:class:`cog_ros.core.cog.working_set.WorkingSetSsvm`). The model returned is the ``w`` of the
last pass, whose gap is reported.

Memory holds one frame's grids at a time plus the solver's small tables; frames come from a
loader (typically a scene-feature cache on disk). The state is checkpointed every
``checkpoint_every_frames`` frames and after every epoch, so ``resume=True`` continues a run
killed anywhere; a finished run resumed returns its model without recomputing, unless it is
resumed with more ``rounds`` than it ran (and had not converged): then it continues.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from cog_ros.core.cog.hypotheses import HypothesisParams, SizeTemplates
from cog_ros.core.cog.mining import EMPTY_KEY, MinedExample, mine_frame
from cog_ros.core.cog.params import FEATURE_SETS, CogParams, check_feature_set, descriptor_mask
from cog_ros.core.cog.scene_features import SceneFeatures
from cog_ros.core.cog.working_set import WorkingSetSsvm
from cog_ros.core.config import param, to_flat
from cog_ros.core.errors import DatasetError, InputError
from cog_ros.core.scene3d import Cuboid

TRAINING_LOG_VERSION = 1


@dataclass(frozen=True, slots=True)
class TrainingParams:
    """Tunables of the scalable S-SVM training."""

    lam: float = param(1e-2, 'S-SVM regulariser lambda = 1 / C', (1e-9, 1e6))
    rounds: int = param(4, 'mining passes over the frames (the last one only measures)', (1, 1000))
    epochs_per_round: int = param(8, 'BCFW epochs over the working sets per round', (1, 10000))
    steps_per_visit: int = param(3, 'BCFW steps on one working set per visit', (1, 100))
    top_k: int = param(8, 'most violating windows added per example and pass', (1, 1000))
    max_constraints: int = param(24, 'working-set size per example', (2, 10000))
    gap_tolerance: float = param(1e-3, 'stop when the exact duality gap falls below', (0, 1e9))
    checkpoint_every_frames: int = param(50, 'checkpoint period of a mining pass', (1, 10**9))
    feature_set: str = param(
        'geom+cog',
        f"features learned from, one of {FEATURE_SETS} ('geom', 'geom+hog': ablation; "
        "'geom+hog' needs CogParams(orientation_bins='image'))",
    )

    def __post_init__(self) -> None:
        check_feature_set(self.feature_set)


@dataclass(frozen=True, slots=True, eq=False)
class TrainingFrame:
    """One training frame: its name, its boxes of the category (none: a negative frame), a
    loader of its prepared features and floor height, and its annotated large boxes (the
    supports of a small-object category's windows, :mod:`cog_ros.core.cog.support`)."""

    name: str
    truths: tuple[Cuboid, ...]
    load: Callable[[], tuple[SceneFeatures, float]]
    supports: tuple[Cuboid, ...] = ()

    def loaded(self) -> tuple[SceneFeatures, float]:
        """``load()``, with a failure naming this frame."""
        try:
            return self.load()
        except DatasetError as exc:
            raise DatasetError(f'{self.name}: {exc}') from exc


@dataclass(frozen=True, slots=True, eq=False)
class TrainingOutcome:
    """Result of :func:`train_category`: weights and the JSON-serialisable training log."""

    w: np.ndarray
    log: dict[str, Any]
    converged: bool


OrderedMap = Callable[[Callable[[Any], Any], Iterable[Any]], Iterator[Any]]


def mine_training_frame(
    frame: TrainingFrame,
    *,
    w: np.ndarray,
    templates: SizeTemplates,
    params: CogParams,
    hypothesis_params: HypothesisParams,
    top_k: int,
    feature_mask: np.ndarray | None = None,
) -> tuple[list[MinedExample], float]:
    """Loss-augmented inference on one training frame under ``w`` (loads its features), and
    the seconds it took: the unit of work a mining pass hands to ``parallel_map``."""
    t0 = time.perf_counter()
    scene, floor_z = frame.loaded()
    mined = mine_frame(
        scene,
        floor_z,
        frame.truths,
        templates,
        w,
        params=params,
        hypothesis_params=hypothesis_params,
        top_k=top_k,
        feature_mask=feature_mask,
        supports=frame.supports,
    )
    return mined, time.perf_counter() - t0


def _example_starts(frames: Sequence[TrainingFrame]) -> np.ndarray:
    sizes = [max(len(f.truths), 1) for f in frames]
    return np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)


def _fingerprint(
    frames: Sequence[TrainingFrame],
    category: str,
    templates: SizeTemplates,
    params: CogParams,
    hypothesis_params: HypothesisParams,
    training: TrainingParams,
) -> dict[str, Any]:
    return {
        'category': category,
        'frames': [f.name for f in frames],
        'positives': [len(f.truths) for f in frames],
        'templates_m': np.round(templates.sizes_m, 6).tolist(),
        'cog_params': to_flat(params),
        'hypothesis_params': to_flat(hypothesis_params),
        'lam': training.lam,
        'max_constraints': training.max_constraints,
        'feature_set': training.feature_set,
    }


def _start(
    directory: Path,
    fingerprint: dict[str, Any],
    n: int,
    dim: int,
    training: TrainingParams,
    resume: bool,
) -> WorkingSetSsvm:
    if resume and (directory / 'solver.npz').exists():
        solver = WorkingSetSsvm.open(directory)
        if solver.info.get('fingerprint') != fingerprint:
            solver.close()
            raise InputError(
                f'{directory}: the checkpoint there was made for other frames, category or '
                'parameters; use another work folder or start without --resume'
            )
        return solver
    solver = WorkingSetSsvm.create(
        directory,
        num_examples=n,
        dim=dim,
        lam=training.lam,
        max_constraints=training.max_constraints,
    )
    solver.info = {
        'format_version': TRAINING_LOG_VERSION,
        'fingerprint': fingerprint,
        'round': 0,
        'phase': 'mine',
        'next_frame': 0,
        'epoch': 0,
        'hinges': [0.0] * n,
        'passes': [],
        'epochs': [],
        'seconds': 0.0,
    }
    return solver


def train_category(
    frames: Sequence[TrainingFrame],
    category: str,
    templates: SizeTemplates,
    directory: Path,
    *,
    params: CogParams = CogParams(),
    hypothesis_params: HypothesisParams = HypothesisParams(),
    training: TrainingParams = TrainingParams(),
    seed: int = 0,
    resume: bool = False,
    on_frame: Callable[[int, int, float], None] | None = None,
    on_pass: Callable[[dict[str, Any]], None] | None = None,
    on_epoch: Callable[[dict[str, Any]], None] | None = None,
    parallel_map: OrderedMap = map,
) -> TrainingOutcome:
    """Train ``category`` on ``frames`` with its state in ``directory`` (module docstring).

    Callbacks: ``on_frame(round, frame_index, seconds)`` after each frame of a pass,
    ``on_pass(entry)`` / ``on_epoch(entry)`` with the log entry of each pass / epoch.
    ``parallel_map(fn, items)``: an ordered map that may run the mining of the frames of one
    checkpoint period elsewhere (another process or machine; ``fn`` and the frames are
    picklable); results are added in frame order, so the weights do not depend on it.
    """
    if not frames:
        raise InputError('frames: expected at least one training frame, got none')
    if not any(f.truths for f in frames):
        raise InputError(f'frames: expected at least one frame with a {category!r} box')
    directory = Path(directory)
    starts = _example_starts(frames)
    n = int(starts[-1])
    fingerprint = _fingerprint(frames, category, templates, params, hypothesis_params, training)
    solver = _start(directory, fingerprint, n, params.descriptor_dim, training, resume)
    try:
        info = solver.info
        last_pass = info['passes'][-1] if info['passes'] else None
        if (
            info['phase'] == 'done'
            and last_pass is not None
            and last_pass['round'] + 1 < training.rounds
            and last_pass['duality_gap'] > training.gap_tolerance
        ):  # resumed with more rounds: continue as if the run had never stopped there
            info.update(phase='solve', epoch=0)
        clock = time.perf_counter()

        def checkpoint() -> None:
            nonlocal clock
            now = time.perf_counter()
            info['seconds'] = info['seconds'] + now - clock
            clock = now
            solver.save()

        while info['phase'] != 'done':
            r = info['round']
            if info['phase'] == 'mine':
                hinges = np.array(info['hinges'])
                pass_start = time.perf_counter()
                mine = partial(
                    mine_training_frame,
                    w=solver.w.copy(),
                    templates=templates,
                    params=params,
                    hypothesis_params=hypothesis_params,
                    top_k=training.top_k,
                    feature_mask=descriptor_mask(params, training.feature_set),
                )
                period = training.checkpoint_every_frames
                for chunk_start in range(info['next_frame'], len(frames), period):
                    chunk = range(chunk_start, min(chunk_start + period, len(frames)))
                    results = parallel_map(mine, [frames[f] for f in chunk])
                    for f, (mined, seconds) in zip(chunk, results, strict=True):
                        for j, example in enumerate(mined):
                            i = int(starts[f]) + j
                            hinges[i] = example.hinge
                            psi, losses, keys = example.psi, example.losses, example.keys
                            if example.positive and r == 0:  # the empty output: ψ = φ_true, Δ = 1
                                psi = np.concatenate([example.phi_true[None], psi])
                                losses = np.concatenate([[1.0], losses])
                                keys = np.concatenate([[EMPTY_KEY], keys])
                            solver.add(i, psi, losses, keys)
                        if on_frame is not None:
                            on_frame(r, f, seconds)
                    info['hinges'] = hinges.tolist()
                    info['next_frame'] = chunk[-1] + 1
                    checkpoint()
                primal, dual = solver.primal(hinges), solver.dual()
                entry = {
                    'round': r,
                    'primal': primal,
                    'dual': dual,
                    'duality_gap': primal - dual,
                    'constraints': int(solver.count.sum()),
                    'seconds': time.perf_counter() - pass_start,
                }
                info['passes'].append(entry)
                if on_pass is not None:
                    on_pass(entry)
                last = r + 1 >= training.rounds
                info['phase'] = (
                    'done' if last or primal - dual <= training.gap_tolerance else 'solve'
                )
                info['epoch'] = 0
                checkpoint()
            else:
                for e in range(info['epoch'], training.epochs_per_round):
                    t0 = time.perf_counter()
                    block_gap = solver.solve_epoch(
                        np.random.default_rng([seed, r, e]),
                        steps_per_visit=training.steps_per_visit,
                    )
                    entry = {
                        'round': r,
                        'epoch': e,
                        'working_set_gap': block_gap,
                        'dual': solver.dual(),
                        'seconds': time.perf_counter() - t0,
                    }
                    info['epochs'].append(entry)
                    info['epoch'] = e + 1
                    if on_epoch is not None:
                        on_epoch(entry)
                    checkpoint()
                solver.recompute()
                info.update(round=r + 1, phase='mine', next_frame=0, epoch=0)
                checkpoint()
        final = info['passes'][-1]
        log = {
            'format_version': TRAINING_LOG_VERSION,
            'category': category,
            'frames': len(frames),
            'positive_frames': int(sum(bool(f.truths) for f in frames)),
            'examples': n,
            'passes': info['passes'],
            'epochs': info['epochs'],
            'duality_gap': final['duality_gap'],
            'train_seconds': info['seconds'],
        }
        return TrainingOutcome(
            solver.w.copy(), log, final['duality_gap'] <= training.gap_tolerance
        )
    finally:
        solver.close()
