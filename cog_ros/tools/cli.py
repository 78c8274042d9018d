"""The ``cog-ros`` command line: convert, replay, eval, render, synth, train, calibrate, demo.

The parser is :mod:`cog_ros.tools.cli_parser`; here each command is dispatched to its tool."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

from cog_ros.core.errors import CogError, InputError
from cog_ros.tools.cli_parser import build_parser


def _frames(text: str | None) -> list[str] | None:
    return [f.strip() for f in text.split(',') if f.strip()] if text else None


def _executor(args: argparse.Namespace):
    from cog_ros.tools.executor import ExecutorSpec

    return ExecutorSpec.from_cli(args.executor, args.workers, args.scheduler)


def _safe_environment(out_dir: Path) -> None:
    from cog_ros.nodes.dds_env import apply_safe_dds_environment

    # Replay's nodes all live in this process: discovery stays inside it.
    apply_safe_dds_environment(out_dir / 'ros_log', in_process_only=True)


def _synth(args: argparse.Namespace) -> None:
    if args.kind == 'stereo-demo':
        from cog_ros.tools.synth import write_stereo_demo_bag

        write_stereo_demo_bag(args.out, n_frames=args.frames, seed=args.seed)
        print(f'wrote {args.frames} procedural stereo frame(s) to {args.out}')
    elif args.kind == 'indoor-demo':
        from cog_ros.tools.synth import write_indoor_demo_bag

        given = {'n_frames': args.frames, 'seed': args.seed, 'image_scale': args.image_scale}
        names = write_indoor_demo_bag(
            args.out, **{k: v for k, v in given.items() if v is not None}
        )
        print(f'wrote {len(names)} synthetic indoor RGB-D frame(s) to {args.out}')
    elif args.kind == 'indoor':
        from cog_ros.tools.synth_indoor import synth_indoor_command

        synth_indoor_command(
            args.out, args.scenes, args.seed, args.split, True, executor=_executor(args),
            room_type=args.room_type,
        )  # fmt: skip
    elif args.kind == 'road':
        from cog_ros.tools.synth_road import KITTI_ROAD, write_road_dataset

        params = replace(KITTI_ROAD, shadow_gain=args.shadow_gain)
        ids = write_road_dataset(
            args.out, n_frames=args.frames, seed=args.seed, params=params,
            executor=_executor(args),
        )  # fmt: skip
        print(f'wrote {len(ids)} road scene(s) in the KITTI layout to {args.out}')
    elif args.kind == 'stats':
        from cog_ros.tools.synth_report import synth_stats_command

        synth_stats_command(args.root, reference=args.reference, out_json=args.json)
    else:
        from cog_ros.tools.synth_report import contact_sheet_command

        contact_sheet_command(args.root, args.out, count=args.count, seed=args.seed)


def _eval_detection(args: argparse.Namespace) -> None:

    from cog_ros.tools.eval_detection import (
        eval_cog_command,
        format_detection_table,
        node_detection_params,
    )

    overrides = {
        'min_confidence': args.min_confidence,
        'max_detections': args.max_detections,
        'refine_iterations': args.refine_iterations,
        'support_min_confidence': args.support_min_confidence,
        'small_object_search': args.small_object_search,
        'stage': args.stage,
        'time_budget_s': args.time_budget_s,
    }
    detection = replace(
        node_detection_params(), **{k: v for k, v in overrides.items() if v is not None}
    )
    report = eval_cog_command(
        args.data,
        args.model,
        max_frames=args.max_frames,
        json_out=args.json,
        progress=True,
        detection=detection,
        executor=_executor(args),
        strict=args.strict,
    )
    print(format_detection_table(report))
    print(f'report: {args.json}')


def _render_detection(args: argparse.Namespace) -> None:
    from cog_ros.tools.eval_detection import format_detection_table
    from cog_ros.tools.render_detection import render_detection_command

    report = render_detection_command(
        args.out,
        data=args.data,
        results=args.results,
        model=args.model,
        max_frames=args.max_frames,
        progress=True,
    )
    print(format_detection_table(report))
    print(f'pictures: {args.out}')


def _render_layout(args: argparse.Namespace) -> None:
    from cog_ros.tools.eval_layout import format_layout_table
    from cog_ros.tools.render_layout import render_layout_command

    report = render_layout_command(
        args.out, data=args.data, method=args.method, model=args.model,
        max_frames=args.max_frames, progress=True,
    )  # fmt: skip
    print(format_layout_table(report))
    print(f'pictures: {args.out}')


def _training_params(defaults: Any, args: argparse.Namespace) -> Any:
    """``defaults`` with the solver flags given (--rounds, --epochs-per-round, --lam)."""

    given = {'rounds': args.rounds, 'epochs_per_round': args.epochs_per_round, 'lam': args.lam}
    return replace(defaults, **{k: v for k, v in given.items() if v is not None})


def _train_layout(args: argparse.Namespace) -> None:
    from cog_ros.core.layout.learned import LayoutTrainingParams
    from cog_ros.core.layout.manhattan_voxels import ManhattanVoxelParams
    from cog_ros.tools.train_layout import train_layout_command

    training = _training_params(LayoutTrainingParams(), args)
    train_layout_command(
        args.data,
        args.out.with_suffix('') if args.out.suffix == '.npz' else args.out,
        work=args.work,
        max_frames=args.max_frames,
        training=training,
        voxel_params=ManhattanVoxelParams(cubical=args.cubical, visibility=not args.no_visibility),
        executor=_executor(args),
        strict=args.strict,
        resume=args.resume,
        context=args.context,
        first_stage=args.layout_model,
        detector=args.model,
    )


def _train_sceneflow(args: argparse.Namespace) -> None:
    from cog_ros.tools.train_sceneflow import train_sceneflow_command

    found = train_sceneflow_command(
        args.data,
        args.out,
        frames=_frames(args.frames),
        objective=args.objective,
        max_passes=args.passes,
        resume=args.resume,
        executor=_executor(args),
        strict=args.strict,
    )
    print(
        f'{args.objective} {found["start_score"]:.3f} (packaged) -> '
        f'{found["score"]:.3f}: {found["values"]}\nparameters: {args.out}\n'
        f'log: {found["log"]}'
    )


def _train_segmentation(args: argparse.Namespace) -> None:
    from cog_ros.tools.train_segmentation import train_segmentation_command

    log = train_segmentation_command(
        [Path(part) for part in str(args.data).split(',')],
        args.out,
        work=args.work,
        resume=args.resume,
        lam=1e-3 if args.lam is None else args.lam,
        max_epochs=args.epochs_per_round or 15,
        seed=args.seed,
        executor=_executor(args),
        strict=args.strict,
        joint=args.joint,
    )
    print(
        f'{log["segments"]} segments from {log["frames"]} frames; mask IoU '
        f'{log["mask_iou_before"]:.4f} -> {log["mask_iou_after"]:.4f} (training segments); '
        f'weights {[round(w, 3) for w in log["weights"]]}\nparameters: {args.out}'
    )


def _train_context(args: argparse.Namespace) -> None:
    from cog_ros.core.cog.cascade import CascadeTrainingParams
    from cog_ros.tools.train_context import train_context_command

    gammas = () if not args.gammas else tuple(float(g) for g in args.gammas.split(','))
    training = CascadeTrainingParams(
        loss=args.loss,
        lam=1e-2 if args.lam is None else args.lam,
        gammas=gammas,
        fourier_features=args.fourier_features,
    )
    validation = [] if not args.validation else args.validation.split(',')
    log = train_context_command(
        [Path(part) for part in str(args.data).split(',')],
        args.out,
        validation=[Path(part) for part in validation],
        model=args.model,
        work=args.work,
        resume=args.resume,
        training=training,
        max_frames=args.max_frames,
        seed=args.seed,
        executor=_executor(args),
        strict=args.strict,
        progress=True,
        small_objects=not args.no_small_objects,
    )
    for category, count in log['examples'].items():
        chosen = log.get('gammas', {}).get(category)
        aps = log.get('validation_ap', {}).get(category, {})
        kernel = '' if chosen is None or not aps else f'  gamma {chosen:g}, validation AP '
        kernel += ', '.join(f'{g}: {ap}' for g, ap in aps.items())
        print(
            f'{category:14s} {count["true"]:5d} true / {count["false"]:6d} false candidates'
            + kernel
        )
    print(f'{log["frames"]} frames; cascade: {args.out}')


def _train_support(args: argparse.Namespace) -> None:
    from cog_ros.core.metrics.sunrgbd import normalize_category
    from cog_ros.tools.train_support import train_support_command

    wanted = _frames(args.categories)
    log = train_support_command(
        [Path(part) for part in str(args.data).split(',')],
        args.out,
        model=args.model,
        work=args.work,
        resume=args.resume,
        lam=1e-2 if args.lam is None else args.lam,
        rounds=5 if args.rounds is None else args.rounds,
        epochs=30 if args.epochs_per_round is None else args.epochs_per_round,
        max_frames=args.max_frames,
        seed=args.seed,
        categories=None if wanted is None else [normalize_category(c) for c in wanted],
        executor=_executor(args),
        strict=args.strict,
        progress=True,
    )
    for category, entry in log['categories'].items():
        last = entry['cccp_rounds'][-1]
        print(
            f'{category:14s} {entry["positive"]:5d} boxes / {entry["examples"]:5d} examples, '
            f'{len(entry["cccp_rounds"])} CCCP rounds, gap {last["duality_gap"]:.4f}, '
            f'heights {last["height_histogram"]}'
        )
    print(
        f'{log["frames"]} frames; models: {args.out} (retrain its cog_context with `cog-ros '
        'train context --model` on other frames before detection.stage full)'
    )


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        if args.command == 'convert':
            from cog_ros.tools.convert import convert_kitti, convert_sunrgbd

            if args.dataset == 'kitti':
                written = convert_kitti(
                    args.root,
                    args.out,
                    frames=_frames(args.frames),
                    calib=args.calib,
                    segmentation=args.segmentation,
                )
            else:
                if args.segmentation is not None:
                    raise InputError('--segmentation applies to convert kitti')
                written = convert_sunrgbd(args.root, args.out, frames=_frames(args.frames))
            print(f'wrote {len(written)} frame(s) to {args.out}')
        elif args.command == 'replay':
            _safe_environment(args.out.parent if args.out.parent != Path() else Path('.'))
            from cog_ros.tools.run import replay_command

            replay_command(
                args.bag, args.out, _frames(args.nodes) or [], args.params, args.timeout
            )
        elif args.command == 'eval' and args.task == 'detection':
            _eval_detection(args)
        elif args.command == 'eval' and args.task == 'layout':
            from cog_ros.tools.eval_layout import eval_layout_command, format_layout_table

            if args.results is not None:
                from cog_ros.tools.eval_layout_results import eval_layout_results

                print(format_layout_table(eval_layout_results(args.results, json_out=args.json)))
                return 0
            report = eval_layout_command(
                args.data,
                method=args.method,
                model=args.model,
                max_frames=args.max_frames,
                json_out=args.json,
                progress=True,
                executor=_executor(args),
                strict=args.strict,
            )
            print(format_layout_table(report))
        elif args.command == 'eval' and args.task == 'scene':
            from cog_ros.tools.eval_scene import eval_scene_command, format_scene_table

            report = eval_scene_command(
                args.data,
                model=args.model,
                layout_method=args.layout_method,
                layout_model=args.layout_model,
                threshold=args.threshold,
                thresholds=tuple(float(t) for t in (args.thresholds or '').split(',') if t),
                max_frames=args.max_frames,
                json_out=args.json,
                progress=True,
                executor=_executor(args),
                strict=args.strict,
            )
            print(format_scene_table(report))
        elif args.command == 'render' and args.task == 'detection':
            _render_detection(args)
        elif args.command == 'render' and args.task == 'layout':
            _render_layout(args)
        elif args.command in ('eval', 'render'):
            from cog_ros.tools.run import eval_command, render_command

            if args.command == 'eval':
                args.executor = _executor(args)
                eval_command(args)
            else:
                render_command(args)
        elif args.command == 'synth':
            _synth(args)
        elif args.command == 'calibrate':
            from cog_ros.tools.calibrate_cog import calibrate_cog_command

            fits = calibrate_cog_command(
                args.data,
                args.model,
                out=args.out,
                max_frames=args.max_frames,
                stage=args.stage,
                progress=True,
                executor=_executor(args),
            )
            for category, fit in fits.items():
                print(
                    f'{category:14s} slope {fit["slope"]:.3f} offset {fit["offset"]:.3f} '
                    f'({fit["true_positives"]} TP / {fit["false_positives"]} FP)'
                )
        elif args.command == 'train' and args.model_kind == 'layout':
            _train_layout(args)
        elif args.command == 'train' and args.model_kind == 'sceneflow':
            _train_sceneflow(args)
        elif args.command == 'train' and args.model_kind == 'segmentation':
            _train_segmentation(args)
        elif args.command == 'train' and args.model_kind == 'context':
            _train_context(args)
        elif args.command == 'train' and args.model_kind == 'support':
            _train_support(args)
        elif args.command == 'train':
            if not args.categories:
                raise InputError('train cog: --categories is required (e.g. bed,chair)')

            from cog_ros.core.cog.hypotheses import HypothesisParams
            from cog_ros.core.cog.params import CogParams, feature_set_orientation_bins
            from cog_ros.core.cog.support import SMALL_OBJECT_CATEGORIES, small_object_params
            from cog_ros.core.cog.training import TrainingParams
            from cog_ros.core.metrics.sunrgbd import normalize_category
            from cog_ros.tools.train_cog import train_cog_command

            training = _training_params(TrainingParams(feature_set=args.features), args)
            params = CogParams(
                orientation_bins=feature_set_orientation_bins(args.features),
                layout_rbf=args.layout_features,
            )
            hypothesis_params = HypothesisParams()
            wanted = [normalize_category(c) for c in _frames(args.categories) or []]
            small = [c for c in wanted if c in SMALL_OBJECT_CATEGORIES]
            if small and len(small) < len(wanted):
                raise InputError(
                    f'train cog: small-object categories ({", ".join(small)}) search support '
                    'surfaces with their own cells; train them in a command of their own'
                )
            if small:
                params, hypothesis_params = small_object_params(
                    params, hypothesis_params, heading_cells=args.heading_cells
                )
            elif args.heading_cells:
                raise InputError('train cog: --heading-cells is for small-object categories')
            train_cog_command(
                args.data,
                wanted,
                args.out,
                work=args.work,
                resume=args.resume,
                max_frames=args.max_frames,
                seed=args.seed,
                executor=_executor(args),
                strict=args.strict,
                negatives_per_positive=args.negatives_per_positive,
                templates=args.templates,
                solver=args.solver,
                params=params,
                hypothesis_params=hypothesis_params,
                training=training,
                progress=True,
            )
        elif args.command == 'demo':
            _safe_environment(args.out)
            from cog_ros.tools.demo import run_demo

            run_demo(args.out, args.data)
    except CogError as err:
        print(f'cog-ros: error: {err}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        # Outputs are written under temporary names and renamed when complete: nothing to undo.
        print('cog-ros: interrupted', file=sys.stderr)
        return 130
    return 0


if __name__ == '__main__':
    sys.exit(main())
