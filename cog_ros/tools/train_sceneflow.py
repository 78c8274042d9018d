"""``cog-ros train sceneflow``: the cascade's tunables chosen on KITTI-layout training frames.

The thesis learns its CRF weights by S-SVM and tunes the remaining bandwidths and weights on
validation data (§4.2, §4.6). The cascade built so far has no CRF weights yet; what it has are
the thresholds of its fusion, object and temporal stages. This command chooses them the
validation way: coordinate descent over a small grid per parameter (:data:`SEARCH`), starting
from the packaged ``config/scene_flow_node.yaml``, each candidate scored by running the node's
core on every training frame and computing the devkit mean of ``objective`` (default SF-all).
A pass tries every candidate of every parameter in turn, keeping the best; passes repeat until
one changes nothing (or ``max_passes``).

Every scored candidate is appended to ``OUT.log.json`` (written whole after each one), so a
stopped run continues with ``--resume`` without scoring anything twice. ``OUT`` (a parameter
YAML for ``--params-file`` / ``replay --params``) holds only the searched parameters, written
when the search ends. Tune on synthetic road scenes and check on real frames: the real KITTI
samples here are far too few to tune on.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import yaml
from tqdm import tqdm

from cog_ros.core.config import from_flat, to_flat
from cog_ros.core.errors import InputError
from cog_ros.core.metrics.kitti import report_from_counts
from cog_ros.core.scene_flow.cascade import SceneFlowParams
from cog_ros.tools.evaluate import (
    counted_frames,
    in_process_final_counts,
    in_process_jobs,
    node_algorithm_params,
)
from cog_ros.tools.executor import ExecutorSpec, Failures, open_executor
from cog_ros.tools.reports import write_json_report

# (dotted name under ``algorithm``, candidates); the packaged value is always a candidate too.
SEARCH: tuple[tuple[str, tuple[Any, ...]], ...] = (
    ('fusion.moving_residual_px', (1.0, 1.5, 2.0, 3.0, 4.0)),
    ('fusion.forward_backward_px', (1.0, 2.0, 3.0, 5.0)),
    ('fusion.moving_open_px', (0, 3, 5, 9)),
    ('objects.min_object_px', (200, 400, 800, 1600)),
    ('objects.grow_px', (0, 4, 8, 16)),
    ('objects.refine.iterations', (0, 1, 3)),
    ('objects.refine.margin_px', (5, 10, 30)),
    ('objects.refine.disparity_ratio', (0.05, 0.1, 0.2)),
    ('temporal.round_trip_px', (0.5, 1.0, 2.0)),
    ('ground.floor_margin_px', (0.0, 0.5, 1.0, 2.0)),
    ('recovery.min_cost_gain', (0.1, 0.3, 0.5)),
    ('segment_stereo.smoothness_per_m', (16.0, 64.0, 256.0, 1024.0)),
)
LOG_VERSION = 1


def _key(values: dict[str, Any]) -> str:
    return json.dumps(values, sort_keys=True)


class _Log:
    """The scored candidates, persisted after each one (see the module doc)."""

    def __init__(self, path: Path, header: dict[str, Any], resume: bool) -> None:
        self.path, self.header = path, header
        self.rows: list[dict[str, Any]] = []
        if path.exists():
            if not resume:
                raise InputError(f'{path} exists: pass --resume to continue, or remove it')
            doc = json.loads(path.read_text())
            if doc.get('version') != LOG_VERSION or doc.get('header') != header:
                raise InputError(
                    f'{path}: written for other data, frames or objective; remove it to restart'
                )
            self.rows = list(doc['candidates'])
        self.scores = {_key(r['values']): r['score'] for r in self.rows}

    def add(self, values: dict[str, Any], score: float, mean: dict[str, float]) -> None:
        self.rows.append({'values': values, 'score': score, 'mean': mean})
        self.scores[_key(values)] = score
        doc = {'version': LOG_VERSION, 'header': self.header, 'candidates': self.rows}
        write_json_report(self.path, doc, allow_nan=True)


def _with(params: SceneFlowParams, values: dict[str, Any]) -> SceneFlowParams:
    return from_flat(SceneFlowParams, {**to_flat(params), **values})


def _scorer(
    data: Path, frames: Sequence[str] | None, objective: str, pool: Any, strict: bool
) -> Callable[[SceneFlowParams], tuple[float, dict[str, float]]]:
    def score(params: SceneFlowParams) -> tuple[float, dict[str, float]]:
        jobs = in_process_jobs(data, frames, params=params, calib=None)
        failures = Failures(strict, tqdm.write)
        counted = counted_frames(pool, jobs, failures, count=in_process_final_counts)
        if not counted:
            raise InputError(f'{data}: no frame could be evaluated')
        mean = report_from_counts([(name, result.counts) for name, result in counted]).mean
        if objective not in mean:
            raise InputError(f'objective {objective!r} not computed; have {sorted(mean)[:8]}...')
        return float(mean[objective]), mean

    return score


def train_sceneflow_command(
    data: Path,
    out: Path,
    *,
    frames: Sequence[str] | None = None,
    objective: str = 'SF-all',
    max_passes: int = 3,
    resume: bool = False,
    executor: ExecutorSpec | None = None,
    strict: bool = False,
    progress: bool = True,
    search: Sequence[tuple[str, Sequence[Any]]] = SEARCH,
) -> dict[str, Any]:
    """Run the search (module doc) over ``search`` ((dotted name, candidates) under
    ``algorithm``); returns ``{'values', 'score', 'start_score', 'log'}``."""
    if max_passes < 1:
        raise InputError(f'--passes: expected >= 1, got {max_passes}')
    start = node_algorithm_params('cascade')
    packaged = to_flat(start)
    unknown = sorted(name for name, _ in search if name not in packaged)
    if unknown:
        raise InputError(f'unknown scene-flow parameters {unknown}')
    values = {name: packaged[name] for name, _ in search}
    log_path = out.with_name(out.name + '.log.json')
    header = {
        'data': str(Path(data).resolve()),
        'frames': list(frames) if frames else None,
        'objective': objective,
        'search': [[name, list(c)] for name, c in search],
    }
    log = _Log(log_path, header, resume)
    total = 1 + max_passes * sum(len(set(c) | {values[n]}) for n, c in search)
    bar = tqdm(total=total, desc='train sceneflow', unit='run', disable=not progress)
    with open_executor(executor or ExecutorSpec(workers=1)) as pool:
        score = _scorer(data, frames, objective, pool, strict)

        def scored(candidate: dict[str, Any]) -> float:
            bar.update(1)
            known = log.scores.get(_key(candidate))
            if known is not None:
                return known
            value, mean = score(_with(start, candidate))
            log.add(candidate, value, mean)
            bar.set_postfix({objective: f'{min(log.scores.values()):.3f}'})
            return value

        best = scored(values)
        start_score = best
        for _ in range(max_passes):
            changed = False
            for name, candidates in search:
                for value in sorted(set(candidates) | {values[name]}):
                    trial = {**values, name: value}
                    result = scored(trial)
                    if result < best - 1e-9:
                        best, values, changed = result, trial, True
            if not changed:
                break
    bar.close()
    write_scene_flow_params(
        out, values, 'cog-ros train sceneflow: the searched cascade parameters'
    )
    return {'values': values, 'score': best, 'start_score': start_score, 'log': str(log_path)}


def write_scene_flow_params(out: Path, values: dict[str, Any], comment: str) -> None:
    """``values`` (dotted names under ``algorithm``) as a scene_flow_node parameter YAML,
    written whole then renamed; ``comment`` heads the file."""
    nested: dict[str, Any] = {}
    for dotted, value in values.items():
        node = nested
        *parents, leaf = dotted.split('.')
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = value
    doc = {'/**/scene_flow_node': {'ros__parameters': {'algorithm': nested}}}
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f'.{out.name}.partial')
    tmp.write_text(f'# {comment} (use with --params-file)\n' + yaml.safe_dump(doc, sort_keys=True))
    os.replace(tmp, out)
