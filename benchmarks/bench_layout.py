"""Room-layout speed per frame: the three ``layout_node`` methods and the learned model's stages.

For the first ``--max-frames`` frames with a room annotation under ``--data`` (default: the real
SUN RGB-D samples, then the frames without layout too — timing needs depth only), times in this
process, ``--repeats`` times each, and prints medians (seconds):

* ``heuristic`` / ``planefit`` / ``manhattan``: the whole estimate as the node runs it;
* the manhattan stages: ``points`` (subsampled points + normals), ``hypotheses`` (enumeration),
  ``scores`` (:func:`manhattan_voxel_scores`), ``visibility`` (the observed free voxels; the
  features from them take ~5 ms more), and ``features @ w`` (the reference: every
  hypothesis' 1872 features, then the dot product) with its ratio to ``scores``.

The weights are random (speed does not depend on them). Target (issue): hypotheses + features
+ scoring <= 0.3 s per frame on 2 cores.

    .venv/bin/python benchmarks/bench_layout.py [--data DIR] [--max-frames 8] [--repeats 3]
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path

os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')

import numpy as np

from cog_ros.core.camera import PinholeCamera
from cog_ros.core.cog.scene_features import sunrgbd_rgbd
from cog_ros.core.datasets.sunrgbd_sources import sunrgbd_frame_sources
from cog_ros.core.layout.estimate import estimate_layout
from cog_ros.core.layout.hypotheses import enumerate_layouts
from cog_ros.core.layout.learned import LayoutModel, layout_feature_dim
from cog_ros.core.layout.manhattan_scores import manhattan_voxel_scores
from cog_ros.core.layout.manhattan_voxels import (
    FEATURE_DIM,
    ManhattanVoxelParams,
    layout_points,
    manhattan_voxel_features,
)
from cog_ros.core.layout.plane_fit import PlaneFitParams
from cog_ros.core.layout.room_box import RoomBoxParams
from cog_ros.core.layout.visibility import observed_free_voxels

REPO = Path(__file__).resolve().parents[1]


def _median_s(fn: Callable[[], object], repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def _time_frame(
    depth: np.ndarray,
    camera: PinholeCamera,
    rotation: np.ndarray,
    model: LayoutModel,
    repeats: int,
) -> tuple[int, list[float]]:
    points = layout_points(depth, camera, rotation)
    hyps = enumerate_layouts(points.points_m)
    methods = [partial(estimate_layout, depth, camera, rotation, e)
               for e in (RoomBoxParams(), PlaneFitParams(), model)]  # fmt: skip
    stages = [
        partial(layout_points, depth, camera, rotation),
        partial(enumerate_layouts, points.points_m),
        partial(manhattan_voxel_scores, points, hyps, model.w[:FEATURE_DIM]),
        partial(observed_free_voxels, depth, camera, rotation),
    ]
    times = [_median_s(f, repeats) for f in methods + stages]
    reference = _median_s(
        lambda: manhattan_voxel_features(points, hyps) @ model.w[:FEATURE_DIM], 1
    )
    return len(hyps), [*times, reference]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--data', type=Path, default=REPO.parent / 'shared' / 'data' / 'sunrgbd')
    parser.add_argument('--max-frames', type=int, default=8)
    parser.add_argument('--repeats', type=int, default=3)
    args = parser.parse_args()
    model = LayoutModel(
        np.random.default_rng(0).normal(size=layout_feature_dim(ManhattanVoxelParams()))
    )
    sources = sunrgbd_frame_sources(args.data)
    frames = [(name, sources[name]()) for name in sorted(sources)]
    frames = sorted(frames, key=lambda item: item[1].layout is None)[: args.max_frames]
    columns = (
        'heuristic', 'planefit', 'manhattan', 'points', 'hypotheses', 'scores', 'visibility',
        'phi@w',
    )  # fmt: skip
    print('frame  K  ' + '  '.join(columns) + '  phi@w/scores')
    rows = []
    for name, frame in frames:
        _, depth, camera, rotation = sunrgbd_rgbd(frame)
        count, times = _time_frame(depth, camera, rotation, model, args.repeats)
        rows.append(times)
        print(f'{name} {count} ' + ' '.join(f'{t:.3f}' for t in times)
              + f'  {times[7] / times[5]:.1f}x')  # fmt: skip
    median = [statistics.median(c) for c in zip(*rows, strict=True)]
    print('median ' + ' '.join(f'{c}={t:.3f}' for c, t in zip(columns, median, strict=True)))
    print(f'features @ w / scores: {median[7] / median[5]:.1f}x; '
          f'manhattan per frame {median[2]:.3f} s (target <= 0.3 s)')  # fmt: skip


if __name__ == '__main__':
    main()
