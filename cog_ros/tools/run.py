"""The replay, eval and render commands (shared by the CLI and the demo)."""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path
from statistics import median

import numpy as np
from tqdm import tqdm

from cog_ros.core.datasets.kitti import read_kitti_frame
from cog_ros.core.errors import InputError
from cog_ros.core.metrics.kitti import (
    SceneFlowReport,
    evaluate_scene_flow,
    format_stage_table,
    format_table,
    report_from_counts,
)
from cog_ros.core.render import result_panel, save_png, segmentation_panel
from cog_ros.core.scene_flow.cascade import SceneFlowParams
from cog_ros.core.scene_flow.object_motion import object_arrows_px, segmentation_image
from cog_ros.nodes.replay import replay_bag
from cog_ros.tools.evaluate import (
    EvalFrame,
    counted_frames,
    estimates_from_results_bag,
    ground_truth_from_bag,
    ground_truth_from_maps,
    in_process_frames,
    in_process_jobs,
    left_images_from_bag,
    node_algorithm_params,
    segmentations_from_bag,
)
from cog_ros.tools.executor import ExecutorSpec, Failures, open_executor
from cog_ros.tools.reports import write_json_report


def replay_command(
    bag: Path, out: Path, nodes: list[str], params: Path | None, timeout_s: float
) -> None:
    report = replay_bag(bag, out, nodes, params_file=params, timeout_s=timeout_s)
    print(
        f'replayed {report.messages_in} messages in {report.seconds:.1f} s '
        f'({report.passthrough} copied through); outputs: {dict(report.messages_out)}'
    )
    for node, rejected in report.rejected.items():
        if rejected:
            print(f'  {node} dropped inputs: {dict(rejected)}')
    print(f'results: {out}')


def _algorithm_params(args: argparse.Namespace) -> SceneFlowParams:
    """The node's packaged algorithm parameters with ``--method`` (and ``--iterations``)."""
    params = node_algorithm_params(args.method, getattr(args, 'params', None))
    iterations = getattr(args, 'iterations', None)
    if iterations is None:
        return params
    if args.method != 'cascade':
        raise InputError(f'--iterations needs --method cascade, got {args.method}')
    return replace(params, iterations=iterations)


def collect_frames(args: argparse.Namespace) -> tuple[list[EvalFrame], float | None]:
    """Ground truth + estimates for the eval/render commands."""
    frames = [f.strip() for f in args.frames.split(',')] if args.frames else None
    if args.method is not None:
        if args.data is None:
            raise InputError(f'--method {args.method} needs --data KITTI_ROOT')
        params = _algorithm_params(args)
        pairs = list(
            in_process_frames(
                args.data, frames, params=params, calib=args.calib, segmentation=args.segmentation
            )
        )
        return [f for f, _ in pairs], median(s for _, s in pairs) if pairs else None
    chosen = (getattr(args, 'iterations', None), getattr(args, 'params', None))
    if args.segmentation != 'motion' or chosen != (None, None):
        raise InputError(
            '--segmentation, --iterations and --params apply to --method; a results bag holds '
            'what the node computed with its own inputs and parameters'
        )
    estimates, seconds = estimates_from_results_bag(args.results)
    if args.data is not None:
        names = frames or sorted(estimates)
        result = []
        for name in names:
            frame = read_kitti_frame(args.data, name, calib_fallback=args.calib)
            if name not in estimates:
                raise InputError(f'{args.results}: no estimate for frame {name}')
            result.append(
                EvalFrame(
                    name, ground_truth_from_maps(frame.ground_truth), estimates[name], frame.left_0
                )
            )
        return result, seconds
    truths = ground_truth_from_bag(args.results)
    images = left_images_from_bag(args.results)
    names = frames or sorted(estimates)
    missing = [n for n in names if n not in truths or n not in estimates]
    if missing:
        raise InputError(f'{args.results}: no ground truth or estimate for frames {missing}')
    return [EvalFrame(n, truths[n], estimates[n], images.get(n)) for n in names], seconds


def _eval_in_process(args: argparse.Namespace) -> tuple[SceneFlowReport, float | None, list, list]:
    """``--method``: the frames on ``args.executor``, only their outlier counts sent back.
    Returns the report, the median seconds per frame, the failed frames and the per-stage rows
    (stage, devkit means over the frames, median seconds of that stage)."""
    if args.data is None:
        raise InputError(f'--method {args.method} needs --data KITTI_ROOT')
    frames = [f.strip() for f in args.frames.split(',')] if args.frames else None
    params = _algorithm_params(args)
    jobs = in_process_jobs(
        args.data, frames, params=params, calib=args.calib, segmentation=args.segmentation
    )
    failures = Failures(getattr(args, 'strict', False), tqdm.write)
    with open_executor(getattr(args, 'executor', None) or ExecutorSpec(workers=1)) as pool:
        results = counted_frames(pool, jobs, failures, disable_progress=None)
    if not results:
        raise InputError(f'{args.data}: no frame could be evaluated')
    counted = [(name, result.counts) for name, result in results]
    seconds = [result.seconds for _, result in results]
    stage_counts: dict[str, list] = {}
    stage_seconds: dict[str, list[float]] = {}
    for frame_name, result in results:
        for name, counts, stage_s in result.stages:
            stage_counts.setdefault(name, []).append((frame_name, counts))
            stage_seconds.setdefault(name, []).append(stage_s)
    stages = [
        (name, report_from_counts(rows).mean, median(stage_seconds[name]))
        for name, rows in stage_counts.items()
    ]
    return report_from_counts(counted), median(seconds), failures.failed, stages


def eval_command(args: argparse.Namespace) -> dict:
    failed: list = []
    stages: list = []
    if args.method is not None:
        report, seconds, failed, stages = _eval_in_process(args)
    else:
        frames, seconds = collect_frames(args)
        report = evaluate_scene_flow([(f.name, f.ground_truth, f.estimate) for f in frames])
    print(format_table(report))
    if stages:
        print(format_stage_table(stages))
    if seconds is not None:
        print(f'seconds per frame: {seconds:.3f}')
    result = report.to_json_dict(seconds if seconds is not None else float('nan'))
    if args.method is not None:
        result['failed_frames'] = failed
        result['segmentation'] = str(args.segmentation)
        result['stages'] = [
            {'stage': name, 'mean': mean, 'seconds_per_frame': stage_s}
            for name, mean, stage_s in stages
        ]
    if args.json is not None:
        write_json_report(args.json, result, allow_nan=True)
        print(f'metrics: {args.json}')
    return result


def render_command(args: argparse.Namespace) -> list[Path]:
    """One PNG per frame: image, disparity, flow and their errors; below them the cascade's
    segmentation with an arrow per object's own motion (in process), or the segmentation the
    node published (results bag), when there is one."""
    frames, _ = collect_frames(args)
    segmentations = {} if args.results is None else segmentations_from_bag(args.results)
    args.out.mkdir(parents=True, exist_ok=True)
    written = []
    for frame in frames:
        gt, est = frame.ground_truth, frame.estimate
        image = frame.left_image
        if image is None:
            image = np.zeros((*gt.disp_occ_0.shape, 3), dtype=np.uint8)
        panel = result_panel(
            image,
            disparity_px=est.disparity_0,
            disparity_gt_px=gt.disp_occ_0,
            flow_px=est.flow,
            flow_gt_px=gt.flow_occ,
        )
        motion = _motion_panel(frame, image, segmentations.get(frame.name))
        if motion is not None:
            panel = np.concatenate([panel, motion], axis=0)
        path = args.out / f'{frame.name}.png'
        save_png(path, panel)
        written.append(path)
    print(f'pictures: {", ".join(str(p) for p in written)}')
    return written


def _motion_panel(
    frame: EvalFrame, image: np.ndarray, published: np.ndarray | None
) -> np.ndarray | None:
    result = frame.scene_flow
    if result is not None and result.ego_motion is not None and frame.stereo is not None:
        ids = segmentation_image(result.objects, image.shape[:2])
        arrows = object_arrows_px(result.objects, result.ego_motion, frame.stereo)
        title = f'segmentation: {len(result.objects)} moving objects, arrows = own motion'
        return segmentation_panel(image, ids, arrows_px=arrows, title=title)
    if published is not None and published.shape == image.shape[:2]:
        count = len(np.unique(published[published > 0]))
        return segmentation_panel(image, published, title=f'segmentation: {count} objects')
    return None
