"""Benchmark of the COG detector pipeline (not a test: prints numbers).

Runs ``detect_rgbd`` (what ``cog_detector`` runs per frame) on a 561×427 synthetic Kinect v1
frame with every model of ``--models`` (default the packaged ones) and, for ``stage`` 'full',
the folder's context cascade; prints per stage the median seconds over repeats (wall and
process CPU), next to baselines measured in the same process, with the ratios: the pipeline
without the folder's small-object models (what searching support surfaces adds; only when
there are such models), the pipeline with the models' latent support surfaces left out
(only when they have them), the first stage alone (``stage`` 'first', large objects: what the
second stage adds) and every yaw binned on its own (before a yaw + π was mirrored from its
opposite, :func:`cog_ros.core.cog.window_grid.mirrored_grid`; first stage).

    .venv/bin/python benchmarks/bench_detection.py [--repeats 5] [--models models/]
        [--min-confidence 0.2] [--refine-iterations 0] [--room-type bedroom]
        [--support-min-confidence 0.1] [--small-object-search room]
"""

from __future__ import annotations

import argparse
import contextlib
import statistics
import time
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path

from cog_ros.core.cog import detection
from cog_ros.core.cog.detection import DetectionParams
from cog_ros.core.cog.pipeline import detect_rgbd
from cog_ros.core.cog.scene_features import sunrgbd_rgbd
from cog_ros.core.synthetic.indoor.generate import synthesize_indoor_frame
from cog_ros.tools.eval_detection import (
    load_models,
    load_stage_cascade,
    node_detection_params,
    packaged_model_dir,
)

STAGES = (
    'prepare', 'yaw_bins', 'grids', 'scores', 'nms', 'refine', 'surface', 'room', 'context',
    'supports', 'support_windows',
)  # fmt: skip


def _kinect_v1_frame(seed: int = 7, room_type: str | None = None):
    for index in range(200):
        frame = synthesize_indoor_frame(seed, index, room_type=room_type).frame
        if frame.rgb.shape[:2] == (427, 561):
            return frame
    raise RuntimeError('no 561x427 frame among the first 200 synthetic frames')


@contextlib.contextmanager
def _every_yaw_binned() -> Iterator[None]:
    """The pipeline as it was before opposite yaws were mirrored (the odd-yaw-count path)."""
    paired = detection.opposite_yaws
    detection.opposite_yaws = lambda n: [(i, None) for i in range(n)]
    try:
        yield
    finally:
        detection.opposite_yaws = paired


def _run(frame, models, repeats: int, params: DetectionParams, cascade) -> dict[str, float]:
    rgb, depth, camera, r = sunrgbd_rgbd(frame)
    rows: dict[str, list[float]] = {s: [] for s in (*STAGES, 'total', 'cpu')}
    run = dict(params=params, cascade=cascade)
    detect_rgbd(rgb, depth, camera, r, models, **run)  # compile + warm caches
    for _ in range(repeats):
        timings: dict[str, float] = {}
        wall, cpu = time.perf_counter(), time.process_time()
        detect_rgbd(rgb, depth, camera, r, models, timings=timings, **run)
        rows['total'].append(time.perf_counter() - wall)
        rows['cpu'].append(time.process_time() - cpu)
        for stage in STAGES:
            rows[stage].append(timings.get(stage, 0.0))
    return {k: statistics.median(v) for k, v in rows.items()}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--repeats', type=int, default=5)
    parser.add_argument('--models', type=Path, default=None)
    parser.add_argument(
        '--min-confidence', type=float, default=None, help="default: the node's (0: keep all)"
    )
    parser.add_argument('--refine-iterations', type=int, default=0)
    parser.add_argument(
        '--support-min-confidence', type=float, default=None, help="default: the node's"
    )
    parser.add_argument(
        '--small-object-search', default=None, help="default: the node's (e.g. room)"
    )
    parser.add_argument(
        '--room-type', default=None, help='e.g. bedroom: a frame whose beds hold small objects'
    )
    args = parser.parse_args()
    node = node_detection_params()
    params = replace(
        node,
        min_confidence=node.min_confidence if args.min_confidence is None else args.min_confidence,
        refine_iterations=args.refine_iterations,
        support_min_confidence=(
            node.support_min_confidence
            if args.support_min_confidence is None
            else args.support_min_confidence
        ),
        small_object_search=args.small_object_search or node.small_object_search,
    )
    folder = args.models or packaged_model_dir()
    models = load_models(folder)
    full = replace(params, stage='full')
    cascade = load_stage_cascade(folder, full, models)
    first = replace(params, stage='first')
    frame = _kinect_v1_frame(room_type=args.room_type)
    templates = sum(len(m.templates.sizes_m) for m in models)
    print(
        f'{len(models)} categories ({", ".join(m.category for m in models)}), {templates} size '
        f'templates, {models[0].hypothesis_params.num_yaws} yaws, frame {frame.rgb.shape[1]}x'
        f'{frame.rgb.shape[0]}; {params}; median of {args.repeats}'
    )
    large = [m for m in models if not m.on_supports]
    alone = _run(frame, large, args.repeats, first, None)
    with _every_yaw_binned():
        unpaired = _run(frame, large, args.repeats, first, None)
    now = _run(frame, models, args.repeats, params, cascade)
    no_small = (
        now if len(large) == len(models) else _run(frame, large, args.repeats, params, cascade)
    )
    plain = [replace(m, surface=None) for m in models]
    no_surface = (
        now
        if all(m.surface is None for m in models)
        else _run(frame, plain, args.repeats, params, cascade)
    )
    print(
        f'{"stage":15s} {"full s":>8s} {"no small s":>10s} {"ratio":>6s} {"no latent s":>11s} '
        f'{"ratio":>6s} {"first s":>8s} {"ratio":>6s} {"first, every yaw s":>19s} {"ratio":>6s}'
    )

    def ratio(a: float, b: float) -> float:
        return a / b if b > 0 else float('nan')

    for stage in (*STAGES, 'total', 'cpu'):
        print(
            f'{stage:15s} {now[stage]:8.3f} {no_small[stage]:10.3f} '
            f'{ratio(now[stage], no_small[stage]):6.2f} {no_surface[stage]:11.3f} '
            f'{ratio(now[stage], no_surface[stage]):6.2f} {alone[stage]:8.3f} '
            f'{ratio(now[stage], alone[stage]):6.2f} {unpaired[stage]:19.3f} '
            f'{ratio(now[stage], unpaired[stage]):6.2f}'
        )
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
