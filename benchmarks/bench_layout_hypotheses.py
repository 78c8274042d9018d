"""Layout hypotheses (thesis Sec. 3.5.1): how many, how fast, and how good the best one can be.

For each frame with a room annotation under ``--data`` (default: the real SUN RGB-D samples),
prints the number of hypotheses, the enumeration and per-hypothesis free-space IoU times, the
*oracle* (the hypothesis with the largest free-space IoU: the S-SVM's training target) on all
three metrics, and the heuristic room box of ``layout_node`` on the same frame; then medians of
the times and means of the metrics. ``--frustum-only`` counts voxels behind observed surfaces too.

    .venv/bin/python benchmarks/bench_layout_hypotheses.py [--data DIR] [--max-frames 30]
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import numpy as np

from cog_ros.core.cog.scene_features import sunrgbd_rgbd
from cog_ros.core.datasets.sunrgbd_sources import sunrgbd_frame_sources
from cog_ros.core.layout.hypotheses import enumerate_layouts, hypothesis_free_space_ious
from cog_ros.core.layout.room_box import estimate_room_box_from_depth
from cog_ros.core.metrics.layout import (
    floor_iou_2d,
    free_space_iou,
    room_iou_3d,
    visible_voxels,
)

REPO = Path(__file__).resolve().parents[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--data', type=Path, default=REPO.parent / 'shared' / 'data' / 'sunrgbd')
    parser.add_argument('--max-frames', type=int, default=30)
    parser.add_argument('--frustum-only', action='store_true')
    args = parser.parse_args()
    sources = sunrgbd_frame_sources(args.data)
    rows = []
    print('frame  K  t_enum_s  t_iou_s | oracle fs / 3D / 2D | heuristic fs / 3D / 2D')
    for name in sorted(sources):
        if len(rows) >= args.max_frames:
            break
        frame = sources[name]()
        if frame.layout is None:
            continue
        _, depth, camera, rotation = sunrgbd_rgbd(frame)
        points = camera.backproject(depth).reshape(-1, 3)
        points = points[np.all(np.isfinite(points), axis=1)] @ rotation.T
        t0 = time.perf_counter()
        hyps = enumerate_layouts(points)
        t_enum = time.perf_counter() - t0
        seen = np.full_like(depth, np.nan) if args.frustum_only else depth
        voxels = visible_voxels(seen, camera, rotation)
        t0 = time.perf_counter()
        ious = hypothesis_free_space_ious(hyps, voxels, frame.layout)
        t_iou = time.perf_counter() - t0
        best = hyps.layout(int(np.argmax(ious)))
        heuristic = estimate_room_box_from_depth(depth, camera, rotation).layout
        scores = [
            value
            for room in (best, heuristic)
            for value in (
                free_space_iou(voxels, room, frame.layout),
                room_iou_3d(room, frame.layout),
                floor_iou_2d(room, frame.layout),
            )
        ]
        rows.append((len(hyps), t_enum, t_iou, *scores))
        print(
            f'{name} {len(hyps)} {t_enum:.3f} {t_iou:.3f} | '
            + ' / '.join(f'{v:.1f}' for v in scores[:3])
            + ' | '
            + ' / '.join(f'{v:.1f}' for v in scores[3:])
        )
    table = np.array(rows)
    print(
        f'\n{len(rows)} frames: hypotheses median {statistics.median(table[:, 0]):.0f}; '
        f'enumeration median {statistics.median(table[:, 1]) * 1e3:.0f} ms, per-hypothesis '
        f'free-space IoU median {statistics.median(table[:, 2]) * 1e3:.0f} ms'
    )
    mean = table.mean(axis=0)
    print(f'oracle    free-space {mean[3]:.1f}  room 3D {mean[4]:.1f}  floor 2D {mean[5]:.1f}')
    print(f'heuristic free-space {mean[6]:.1f}  room 3D {mean[7]:.1f}  floor 2D {mean[8]:.1f}')


if __name__ == '__main__':
    main()
