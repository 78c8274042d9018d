"""Dask benchmark: the same per-frame job on a local Dask cluster of 1 and of 2 workers (prints).

The job, for ``--frames`` synthetic indoor frames: ``synth indoor`` -> ``train cog`` for one
category (feature preparation, a mining pass, ``--epochs`` BCFW epochs, the measuring pass) ->
``eval detection`` with the trained model; worker i is pinned to core i. Printed: each stage's
wall time for 1 and 2 workers and the ratio; whether the outputs of the two runs are identical
(frame files, weights, AP report); the feature cache per frame and an extrapolation to 10k
frames and 16 workers; with ``--memory-data`` (an existing dataset whose feature cache is
``--memory-work``/scenes), training's peak memory (client and each worker, sampled) at
``--memory-frames`` frames.

    .venv/bin/python benchmarks/bench_dask.py [--frames 120] [--memory-data D --memory-work W]
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import psutil
from distributed import LocalCluster

from cog_ros.core.cog.training import TrainingParams
from cog_ros.tools.eval_detection import eval_cog_command
from cog_ros.tools.executor import ExecutorSpec, local_cluster
from cog_ros.tools.synth_indoor import synth_indoor_command
from cog_ros.tools.train_cog import train_cog_command

CATEGORY = 'bed'


class PeakRss:
    """Samples the RSS of this process and of every descendant (the Dask workers)."""

    def __init__(self, period_s: float = 0.5) -> None:
        self.client_mb = 0.0
        self.worker_mb = 0.0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, args=(period_s,), daemon=True)

    def _run(self, period_s: float) -> None:
        me = psutil.Process()
        while not self._stop.wait(period_s):
            self.client_mb = max(self.client_mb, me.memory_info().rss / 2**20)
            for child in me.children(recursive=True):
                try:
                    self.worker_mb = max(self.worker_mb, child.memory_info().rss / 2**20)
                except psutil.Error:
                    continue

    def __enter__(self) -> PeakRss:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()


@contextmanager
def _cluster(workers: int) -> Iterator[LocalCluster]:
    """A local cluster whose worker i (every thread of it) runs on core i only, so that
    "1 worker" means one core even where a library would use every core."""
    with local_cluster(workers) as cluster:
        for core, nanny in enumerate(cluster.workers.values()):
            for task in Path(f'/proc/{nanny.process.pid}/task').iterdir():
                os.sched_setaffinity(int(task.name), {core % os.cpu_count()})
        yield cluster


def _files(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in root.rglob('*') if p.is_file()}


def run_job(root: Path, workers: int, frames: int, epochs: int) -> dict:
    timings: dict[str, float] = {}
    with _cluster(workers) as cluster:
        spec = ExecutorSpec('dask', workers, cluster.scheduler_address)
        data, models, work = root / 'data', root / 'models', root / 'work'
        t0 = time.perf_counter()
        synth_indoor_command(data, frames, 424, None, False, executor=spec)
        timings['synth'] = time.perf_counter() - t0
        t0 = time.perf_counter()
        log = train_cog_command(
            data,
            [CATEGORY],
            models,
            work=work,
            executor=spec,
            progress=False,
            training=TrainingParams(rounds=2, epochs_per_round=epochs),
        )[CATEGORY]
        timings['train'] = time.perf_counter() - t0
        timings['mining passes'] = sum(p['seconds'] for p in log['passes'])
        t0 = time.perf_counter()
        report = eval_cog_command(data, models, executor=spec)
        timings['eval'] = time.perf_counter() - t0
    cache = sum(p.stat().st_size for p in (work / 'scenes').glob('*.npz'))
    for row in report['per_frame']:
        row.pop('seconds')
    for key in ('seconds_per_frame', 'data', 'model'):
        report.pop(key)
    return {
        'timings': timings,
        'files': _files(data),
        'w': np.load(models / f'cog_{CATEGORY}.npz')['w'],
        'report': report,
        'cache_mb_per_frame': cache / 2**20 / frames,
    }


def memory_run(data: Path, work: Path, frames: int, workers: int) -> tuple[float, float, int]:
    """Peak RSS (client, largest worker; MB) of one measuring pass over the first ``frames``
    frames, reading the feature cache ``work/scenes`` (linked, not copied)."""
    with tempfile.TemporaryDirectory(prefix='cog_ros_bench_mem_') as tmp:
        (Path(tmp) / 'scenes').symlink_to(Path(work).resolve() / 'scenes')
        with _cluster(workers) as cluster, PeakRss() as peak:
            spec = ExecutorSpec('dask', workers, cluster.scheduler_address)
            log = train_cog_command(
                data,
                [CATEGORY],
                Path(tmp) / 'models',
                work=Path(tmp),
                max_frames=frames,
                executor=spec,
                progress=False,
                training=TrainingParams(rounds=1),
            )[CATEGORY]
        return peak.client_mb, peak.worker_mb, log['frames']


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--frames', type=int, default=120)
    parser.add_argument('--epochs', type=int, default=1)
    parser.add_argument('--memory-data', type=Path)
    parser.add_argument('--memory-work', type=Path)
    parser.add_argument('--memory-frames', default='200,1000')
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix='cog_ros_bench_dask_') as tmp:
        runs = {w: run_job(Path(tmp) / f'w{w}', w, args.frames, args.epochs) for w in (1, 2)}
    one, two = runs[1], runs[2]
    print(f'\n== {args.frames} synthetic frames: synth -> train {CATEGORY} -> eval (wall s)')
    for stage in one['timings']:
        a, b = one['timings'][stage], two['timings'][stage]
        print(f'{stage:14s} 1 worker {a:7.1f}   2 workers {b:7.1f}   ratio {a / b:.2f}')
    total_1 = sum(one['timings'][s] for s in ('synth', 'train', 'eval'))
    total_2 = sum(two['timings'][s] for s in ('synth', 'train', 'eval'))
    print(f'{"total":14s} 1 worker {total_1:7.1f}   2 workers {total_2:7.1f}   ratio '
          f'{total_1 / total_2:.2f} (target >= 1.7)')  # fmt: skip
    same = (
        one['files'] == two['files']
        and np.array_equal(one['w'], two['w'])
        and json.dumps(one['report'], sort_keys=True) == json.dumps(two['report'], sort_keys=True)
    )
    print(f'outputs identical (frame files, weights, AP report): {same}')
    per_frame = one['cache_mb_per_frame']
    print(
        f'feature cache {per_frame:.2f} MB per frame -> {per_frame * 10_000 / 1024:.1f} GB for '
        f'10k frames; at the 2-worker rate, 10k frames on 16 workers (linear, shared storage '
        f'assumed): {total_2 * 10_000 / args.frames * 2 / 16 / 60:.0f} min'
    )
    if args.memory_data and args.memory_work:
        for frames in (int(f) for f in args.memory_frames.split(',')):
            client, worker, used = memory_run(args.memory_data, args.memory_work, frames, 2)
            print(
                f'training, first {frames} frames ({used} training frames for {CATEGORY}), one '
                f'pass: peak RSS client {client:.0f} MB, largest worker {worker:.0f} MB'
            )


if __name__ == '__main__':
    main()
