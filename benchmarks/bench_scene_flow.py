"""Benchmark of scene_flow_node's core on the KITTI samples (not a test: prints numbers).

Prints, per stage and variant, the median seconds over repeats and the ratio to the default
configuration measured in the same process, next to its accuracy on every KITTI frame with
ground truth (D1-all for stereo, Fl-all for flow, D1/D2/Fl/SF-all for the whole methods); the
per-stage split of the cascade next to the baseline's time; and the cost of the same work through
the real rclpy node (replay) relative to calling the core directly.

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

import numpy as np

from cog_ros.core.datasets.kitti import find_kitti_frames, read_kitti_frame
from cog_ros.core.metrics.kitti import SceneFlowEstimate, SceneFlowGroundTruth, evaluate_scene_flow
from cog_ros.core.scene_flow.baseline import compute_disparity, compute_optical_flow
from cog_ros.core.scene_flow.cascade import SceneFlowParams, estimate_scene_flow
from cog_ros.core.scene_flow.ego_motion import estimate_ego_motion, rigid_flow
from cog_ros.core.scene_flow.fusion import forward_backward_error, moving_mask
from cog_ros.core.scene_flow.ground import fill_above_ground, fit_ground_plane
from cog_ros.core.scene_flow.params import FlowParams, StereoParams
from cog_ros.core.synthetic.stereo_scenes import StereoSceneParams, render_stereo_scene
from cog_ros.nodes.dds_env import apply_safe_dds_environment
from cog_ros.nodes.replay import replay_bag
from cog_ros.tools.convert import convert_kitti
from cog_ros.tools.evaluate import ground_truth_from_maps

KITTI = Path(__file__).resolve().parents[1].parent / 'shared' / 'data' / 'kitti_scene_flow_2015'


def median_seconds(run, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        started = time.perf_counter()
        run()
        times.append(time.perf_counter() - started)
    return statistics.median(times)


def _score(frames, estimates) -> dict[str, float]:
    rows = [
        (f.frame_id, ground_truth_from_maps(f.ground_truth), e)
        for f, e in zip(frames, estimates, strict=True)
    ]
    return evaluate_scene_flow(rows).mean


def stereo_table(frames, repeats: int) -> None:
    default = StereoParams()
    variants = {
        'grey, P1/P2 24/96 (default)': default,
        'colour pair (previous default)': replace(default, match_on='colour'),
        'grey, P1/P2 8/32 per px': replace(default, p1_px2=8, p2_px2=32),
        'block 7': replace(default, block_size_px=7),
        'mode sgbm': replace(default, mode='sgbm'),
        'mode hh': replace(default, mode='hh'),
        'no left padding': replace(default, pad_left=False),
        '128 disparities': replace(default, num_disparities_px=128),
    }
    base = None
    print(f'{"disparity (one pair)":32s} {"s":>7s} {"ratio":>6s} {"D1-all %":>9s}')
    for name, params in variants.items():
        seconds = median_seconds(
            lambda p=params: compute_disparity(frames[0].left_0, frames[0].right_0, params=p),
            repeats,
        )
        base = base or seconds
        estimates = [
            SceneFlowEstimate(compute_disparity(f.left_0, f.right_0, params=params))
            for f in frames
        ]
        d1 = _score(frames, estimates)['D1-all']
        print(f'{name:32s} {seconds:7.3f} {seconds / base:6.2f} {d1:9.2f}')


def flow_table(frames, repeats: int) -> None:
    default = FlowParams()
    variants = {
        'dis medium, finest 0 (default)': default,
        'dis medium, preset finest (1)': replace(default, dis_finest_scale=-1),
        'dis fast': replace(default, dis_preset='fast', dis_finest_scale=-1),
        'farneback': FlowParams(method='farneback'),
    }
    base = None
    print(f'\n{"optical flow":32s} {"s":>7s} {"ratio":>6s} {"Fl-all %":>9s}')
    for name, params in variants.items():
        seconds = median_seconds(
            lambda p=params: compute_optical_flow(frames[0].left_0, frames[0].left_1, params=p),
            repeats,
        )
        base = base or seconds
        estimates = []
        for f in frames:
            d0 = compute_disparity(f.left_0, f.right_0, params=StereoParams())
            flow = compute_optical_flow(f.left_0, f.left_1, params=params)
            estimates.append(SceneFlowEstimate(d0, None, flow))
        fl = _score(frames, estimates)['Fl-all']
        print(f'{name:32s} {seconds:7.3f} {seconds / base:6.2f} {fl:9.2f}')


def _without_mask_crf(params: SceneFlowParams) -> SceneFlowParams:
    refine = replace(params.objects.refine, crf=False)
    return replace(params, objects=replace(params.objects, refine=refine))


def _one_frame_crf(params: SceneFlowParams) -> SceneFlowParams:
    refine = replace(params.objects.refine, crf_joint=False)
    return replace(params, objects=replace(params.objects, refine=refine))


def method_table(frames, repeats: int) -> None:
    print(f'\n{"method (one frame pair)":32s} {"s":>7s} {"ratio":>6s}  D1 / D2 / Fl / SF-all %')
    base = None
    variants = {
        'baseline': SceneFlowParams(method='baseline'),
        'ego_motion': SceneFlowParams(method='ego_motion'),
        'cascade, 1 pass': SceneFlowParams(iterations=1),
        'cascade, 2 passes (default)': SceneFlowParams(iterations=2),
        'cascade, 2 passes, no mask CRF': _without_mask_crf(SceneFlowParams(iterations=2)),
        'cascade, 2 passes, one-frame mask CRF': _one_frame_crf(SceneFlowParams(iterations=2)),
        'cascade, 2 passes, no silhouette check': replace(
            SceneFlowParams(), silhouette=replace(SceneFlowParams().silhouette, enabled=False)
        ),
        'cascade, 2 passes, no flow CRF': replace(
            SceneFlowParams(),
            flow_refinement=replace(SceneFlowParams().flow_refinement, enabled=False),
        ),
        'cascade, 3 passes': SceneFlowParams(iterations=3),
    }
    for method, params in variants.items():

        def run(f, params=params):
            return estimate_scene_flow(
                f.left_0, f.right_0, f.left_1, f.right_1, f.stereo,
                params=params, rng=np.random.default_rng(0),
            )  # fmt: skip

        seconds = median_seconds(lambda run=run: run(frames[0]), repeats)
        base = base or seconds
        results = [run(f) for f in frames]
        m = _score(
            frames,
            [SceneFlowEstimate(r.disparity_0, r.disparity_1_ref, r.flow) for r in results],
        )
        metrics = ' / '.join(f'{m[k]:.2f}' for k in ('D1-all', 'D2-all', 'Fl-all', 'SF-all'))
        print(f'{method:32s} {seconds:7.3f} {seconds / base:6.2f}  {metrics}')


def procedural_table(n_scenes: int) -> None:
    """Accuracy on the procedural road-like scenes (they have an object map: bg / fg)."""
    scenes = [
        render_stereo_scene(StereoSceneParams(), rng=np.random.default_rng(1000 + i))
        for i in range(n_scenes)
    ]
    keys = ('D1-bg', 'D1-fg', 'D2-bg', 'D2-fg', 'Fl-bg', 'Fl-fg', 'SF-bg', 'SF-fg', 'SF-all')
    print(f'\nprocedural scenes ({n_scenes}, 384x128, 64 disparities) ' + ' '.join(keys))
    for method in ('baseline', 'ego_motion', 'cascade'):
        params = SceneFlowParams(method=method)
        params = replace(params, stereo=replace(params.stereo, num_disparities_px=64))
        rows = []
        for i, sc in enumerate(scenes):
            r = estimate_scene_flow(
                sc.left_0, sc.right_0, sc.left_1, sc.right_1, sc.stereo,
                params=params, rng=np.random.default_rng(i),
            )  # fmt: skip
            estimate = SceneFlowEstimate(r.disparity_0, r.disparity_1_ref, r.flow)
            rows.append((str(i), SceneFlowGroundTruth(**sc.ground_truth), estimate))
        m = evaluate_scene_flow(rows).mean
        print(f'{method:32s} ' + ' '.join(f'{m[k]:5.2f}' for k in keys))


def cascade_stages(frame, repeats: int) -> None:
    params = SceneFlowParams()
    f = frame
    stages = {}
    stages['disparity, both pairs'] = median_seconds(
        lambda: [compute_disparity(a, b, params=params.stereo) for a, b in
                 ((f.left_0, f.right_0), (f.left_1, f.right_1))],
        repeats,
    )  # fmt: skip
    stages['flow, forward'] = median_seconds(
        lambda: compute_optical_flow(f.left_0, f.left_1, params=params.flow), repeats
    )
    d0 = compute_disparity(f.left_0, f.right_0, params=params.stereo)
    forward = compute_optical_flow(f.left_0, f.left_1, params=params.flow)
    stages['flow, backward (cascade)'] = median_seconds(
        lambda: compute_optical_flow(f.left_1, f.left_0, params=params.flow), repeats
    )
    rng = np.random.default_rng(0)
    stages['ego-motion fit (cascade)'] = median_seconds(
        lambda: estimate_ego_motion(d0, forward, f.stereo, params=params.ego_motion, rng=rng),
        repeats,
    )
    motion = estimate_ego_motion(d0, forward, f.stereo, params=params.ego_motion, rng=rng)
    backward = compute_optical_flow(f.left_1, f.left_0, params=params.flow)

    stages['ground plane fit (cascade)'] = median_seconds(
        lambda: fit_ground_plane(d0, params=params.ground, rng=rng), repeats
    )
    plane = fit_ground_plane(d0, params=params.ground, rng=rng)

    def fuse() -> None:  # the hole fill above the ground, the rigid flow, the moving test
        floor = None if plane is None else plane.disparity(d0.shape)
        filled = fill_above_ground(d0, floor, params=params.ground)
        rigid = rigid_flow(filled, f.stereo, motion)
        moving_mask(forward, rigid.flow, forward_backward_error(forward, backward), params.fusion)

    stages['rigid flow + fusion (cascade)'] = median_seconds(fuse, repeats)
    baseline = stages['disparity, both pairs'] + stages['flow, forward']
    print(f'\n{"cascade stage":32s} {"s":>7s} {"/ baseline":>10s}')
    for name, seconds in stages.items():
        print(f'{name:32s} {seconds:7.3f} {seconds / baseline:10.2f}')
    # The same split as the core records it (SceneFlow.stages) for the default cascade.
    recorded: dict[str, list[float]] = {}
    for _ in range(repeats):
        result = estimate_scene_flow(
            f.left_0, f.right_0, f.left_1, f.right_1, f.stereo,
            params=params, rng=np.random.default_rng(0),
        )  # fmt: skip
        for stage in result.stages:
            recorded.setdefault(stage.name, []).append(stage.seconds)
    print(f'\n{"recorded stage (default cascade)":32s} {"s":>7s} {"/ baseline":>10s}')
    for name, times in recorded.items():
        seconds = statistics.median(times)
        print(f'{name:32s} {seconds:7.3f} {seconds / baseline:10.2f}')


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--repeats', type=int, default=5)
    parser.add_argument('--data', type=Path, default=KITTI)
    parser.add_argument('--scenes', type=int, default=10, help='procedural scenes to score')
    args = parser.parse_args()
    frames = [read_kitti_frame(args.data, f) for f in find_kitti_frames(args.data)]
    frames = [f for f in frames if f.left_1 is not None and 'flow_occ' in f.ground_truth]
    if not frames:
        print(f'no KITTI scene-flow frames with ground truth under {args.data}', file=sys.stderr)
        return 1
    frame = frames[0]
    print(
        f'KITTI frames {", ".join(f.frame_id for f in frames)} (timings on {frame.frame_id}, '
        f'{frame.left_0.shape[1]}x{frame.left_0.shape[0]}, median of {args.repeats} runs)\n'
    )
    stereo_table(frames, args.repeats)
    flow_table(frames, args.repeats)
    method_table(frames, args.repeats)
    procedural_table(args.scenes)
    cascade_stages(frame, args.repeats)

    params = SceneFlowParams()
    core = median_seconds(
        lambda: estimate_scene_flow(
            frame.left_0, frame.right_0, frame.left_1, frame.right_1, frame.stereo,
            params=params, rng=np.random.default_rng(0),
        ),
        args.repeats,
    )  # fmt: skip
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
    print(f'\n{"one scene-flow frame (cascade)":32s} {"s":>7s} {"ratio":>6s}')
    print(f'{"core, in process":32s} {core:7.3f} {1.0:6.2f}')
    print(
        f'{"replay through the node":32s} {node:7.3f} {node / core:6.2f}  '
        '(includes node start-up, DDS matching and bag I/O)'
    )
    return 0


if __name__ == '__main__':
    sys.exit(main())
