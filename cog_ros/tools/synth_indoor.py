"""``cog-ros synth indoor``: synthetic SUN-RGB-D-layout indoor frames with exact ground truth.

Frame i depends only on (seed, i) (and ``--room-type``, which names the frames apart), so the
output is the same for any number of worker processes, and an interrupted run resumes: frames
whose ``support.json`` (written last) exists are skipped, half-written frame folders are
regenerated."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

from tqdm import tqdm

from cog_ros.core.errors import InputError
from cog_ros.core.synthetic.indoor.camera import SENSORS
from cog_ros.core.synthetic.indoor.generate import (
    SUBSET,
    frame_name,
    synthesize_indoor_frame,
    write_synthetic_indoor_frame,
)
from cog_ros.core.synthetic.indoor.rooms import ROOM_TYPES
from cog_ros.tools.executor import ExecutorSpec, Failed, open_executor

DEFAULT_WORKERS = 2


def _existing(out: Path, split: str | None, name: str) -> list[Path]:
    base = out / split if split else out
    return [base / s / SUBSET / name for s in SENSORS if (base / s / SUBSET / name).is_dir()]


def make_indoor_frame(
    out: Path, seed: int, index: int, split: str | None, threads: int = 0,
    room_type: str | None = None,
) -> Path | None:  # fmt: skip
    """Generate and write frame ``index`` (of one ``room_type``, None = drawn by frequency)
    unless it is already complete; returns its folder (None when skipped)."""
    name = frame_name(seed, index, room_type)
    for folder in _existing(out, split, name):
        if (folder / 'support.json').is_file():
            return None
        shutil.rmtree(folder)  # an interrupted write: start the frame again
    frame = synthesize_indoor_frame(seed, index, threads=threads, room_type=room_type, stem=name)
    return write_synthetic_indoor_frame(out, frame, split=split)


def _job(args: tuple[Path, int, int, str | None, int, str | None]) -> Path | None:
    return make_indoor_frame(*args)


def synth_indoor_command(
    out: Path,
    scenes: int,
    seed: int,
    split: str | None,
    progress: bool,
    *,
    workers: int | None = None,
    executor: ExecutorSpec | None = None,
    room_type: str | None = None,
) -> None:
    """Write frames 0..scenes-1 of dataset ``seed`` under ``out`` (``out/[split/]<sensor>/
    synthetic/synth_<seed>_<index>/``; with ``room_type`` only rooms of that type,
    ``synth_<seed>_<room_type>_<index>/``), on ``executor`` (default: 2 local processes;
    ``workers`` overrides its count). The output does not depend on the executor."""
    if scenes < 1:
        raise InputError(f'--scenes: expected >= 1, got {scenes}')
    if seed < 0:
        raise InputError(f'--seed: expected >= 0, got {seed}')
    if split is not None and (not split or '/' in split or split in SENSORS):
        raise InputError(f'--split: expected a plain folder name (not a sensor), got {split!r}')
    if room_type is not None and room_type not in ROOM_TYPES:
        raise InputError(
            f'--room-type: expected one of {", ".join(ROOM_TYPES)}, got {room_type!r}'
        )
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    spec = executor or ExecutorSpec(workers=DEFAULT_WORKERS)
    if workers is not None:
        spec = ExecutorSpec(spec.kind, workers, spec.scheduler)
    if spec.kind == 'local':
        spec = ExecutorSpec('local', min(spec.workers, os.cpu_count() or 1, scenes))
    # One process per core: no ray-casting threads on top (threads do not change the output).
    threads = 0 if spec.kind == 'local' and spec.workers <= 1 else 1
    jobs = [(out, seed, i, split, threads, room_type) for i in range(scenes)]
    bar = tqdm(total=scenes, desc='synth indoor', unit='frame', disable=not progress)
    try:
        with open_executor(spec) as pool:
            for job, result in zip(jobs, pool.imap(_job, jobs), strict=True):
                if isinstance(result, Failed):  # nothing is read: a failure here is a bug
                    name = frame_name(seed, job[2], room_type)
                    raise RuntimeError(f'frame {name}: {result.error}')
                bar.update()
    finally:
        bar.close()
