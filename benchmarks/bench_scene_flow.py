"""Benchmark of the scene-flow baseline on the KITTI samples (not a test: prints numbers).

Prints the median seconds of each stage and variant over repeats, with the ratio to the default
configuration measured in the same process, and the cost of running the same work through the
real rclpy node (replay) relative to calling the core directly.

    .venv/bin/python benchmarks/bench_scene_flow.py [--repeats 5]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

from cog_ros.core.datasets.kitti import find_kitti_frames, read_kitti_frame
from cog_ros.core.scene_flow.baseline import (
    compute_disparity,
    compute_optical_flow,
    estimate_baseline_scene_flow,
)
from cog_ros.core.scene_flow.params import BaselineSceneFlowParams, FlowParams, StereoParams
from cog_ros.nodes.dds_env import apply_safe_dds_environment
from cog_ros.nodes.replay import replay_bag
from cog_ros.tools.convert import convert_kitti

KITTI = Path(__file__).resolve().parents[1].parent / 'shared' / 'data' / 'kitti_scene_flow_2015'


def median_seconds(run, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        started = time.perf_counter()
        run()
        times.append(time.perf_counter() - started)
    return statistics.median(times)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--repeats', type=int, default=5)
    parser.add_argument('--data', type=Path, default=KITTI)
    args = parser.parse_args()
    frames = [read_kitti_frame(args.data, f) for f in find_kitti_frames(args.data)]
    frames = [f for f in frames if f.left_1 is not None]
    if not frames:
        print(f'no KITTI scene-flow frames under {args.data}', file=sys.stderr)
        return 1
    frame = frames[0]
    print(
        f'KITTI frame {frame.frame_id}, {frame.left_0.shape[1]}x{frame.left_0.shape[0]}, '
        f'median of {args.repeats} runs\n'
    )
    stereo_default = StereoParams()
    stereo_variants = {
        'sgbm_3way (default)': stereo_default,
        'sgbm': replace(stereo_default, mode='sgbm'),
        'hh': replace(stereo_default, mode='hh'),
        'no left padding': replace(stereo_default, pad_left=False),
        '128 disparities': replace(stereo_default, num_disparities_px=128),
    }
    base = None
    print(f'{"disparity (one pair)":28s} {"s":>8s} {"ratio":>7s}')
    for name, params in stereo_variants.items():
        seconds = median_seconds(
            lambda p=params: compute_disparity(frame.left_0, frame.right_0, params=p), args.repeats
        )
        base = base or seconds
        print(f'{name:28s} {seconds:8.3f} {seconds / base:7.2f}')
    flow_variants = {
        'dis medium (default)': FlowParams(),
        'dis fast': FlowParams(dis_preset='fast'),
        'farneback': FlowParams(method='farneback'),
        'deepflow': FlowParams(method='deepflow'),
    }
    base = None
    print(f'\n{"optical flow":28s} {"s":>8s} {"ratio":>7s}')
    for name, params in flow_variants.items():
        seconds = median_seconds(
            lambda p=params: compute_optical_flow(frame.left_0, frame.left_1, params=p),
            max(1, args.repeats if params.method != 'deepflow' else 1),
        )
        base = base or seconds
        print(f'{name:28s} {seconds:8.3f} {seconds / base:7.2f}')

    params = BaselineSceneFlowParams()
    core = median_seconds(
        lambda: estimate_baseline_scene_flow(
            frame.left_0, frame.right_0, frame.left_1, frame.right_1, params=params
        ),
        args.repeats,
    )
    with tempfile.TemporaryDirectory() as tmp:
        apply_safe_dds_environment(Path(tmp) / 'log', in_process_only=True)
        bag = Path(tmp) / 'k.mcap'
        convert_kitti(args.data, bag, frames=[frame.frame_id], progress=False)
        replays = []
        for index in range(args.repeats):
            report = replay_bag(
                bag, Path(tmp) / f'r{index}.mcap', ['scene_flow_node'], progress=False
            )
            replays.append(report.seconds)
    node = statistics.median(replays)
    print(f'\n{"one scene-flow frame":28s} {"s":>8s} {"ratio":>7s}')
    print(f'{"core, in process":28s} {core:8.3f} {1.0:7.2f}')
    print(
        f'{"replay through the node":28s} {node:8.3f} {node / core:7.2f}  '
        '(includes node start-up, DDS matching and bag I/O)'
    )
    return 0


if __name__ == '__main__':
    sys.exit(main())
