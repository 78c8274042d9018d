"""``cog-ros train segmentation``: the segmentation refinement CRF's weights learned by S-SVM.

Thesis §4.2.1 learns λ1..λ7 of its refinement CRF (and §4.3 λ8..λ11 of its temporal terms) with
a structural SVM, the loss being the fraction of the box's pixels labelled wrongly. The examples
here are what the CRF sees in the node: every moving segment the packaged cascade hands to the
refinement (after GrabCut), with the disparity it has then, on KITTI-layout frames that carry an
``obj_map`` (``cog-ros synth road``). A segment's truth is the annotated instance it overlaps
most (none: all background); its temporal link is the cascade's second-frame segmentation at
each pixel's flow match (:mod:`cog_ros.core.scene_flow.second_frame`).

With ``--joint`` the CRF is learned as the joint two-frame model of
:mod:`cog_ros.core.scene_flow.joint_segmentation` (λ shared by both frames, the temporal terms
pairwise): each segment also stores the second frame's crop, its initial segmentation and
the links, and its second-frame truth is the true first-frame mask moved by the true flow
(:func:`moved_truth`); only segments with a second-frame segmentation near their moved box
take part.

Step 1 runs the cascade on every frame (the CRF itself, the recovery and the per-segment stereo
off: they come after the refinement and do not change what it sees) and stores each segment's
crop in ``WORK/examples/<frame>.npz`` (written whole, then renamed), so ``--resume`` skips the
frames done. Step 2 trains (minutes) and writes ``OUT``, a parameter YAML for
``--params-file`` / ``replay --params`` holding ``objects.refine.crf`` and ``crf_weights``, and
``OUT.log.json``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from tqdm import tqdm

from cog_ros.core.config import from_flat, to_flat
from cog_ros.core.datasets.kitti import find_kitti_frames, read_kitti_frame
from cog_ros.core.errors import DatasetError, InputError
from cog_ros.core.scene_flow.cascade import SceneFlowParams, estimate_scene_flow
from cog_ros.core.scene_flow.joint_segmentation import (
    JointProblem,
    joint_problem,
    second_frame,
    solve_joint,
    train_joint_weights,
)
from cog_ros.core.scene_flow.masks import mask_box
from cog_ros.core.scene_flow.second_frame import second_frame_cue
from cog_ros.core.scene_flow.segment_crf import (
    CrfProblem,
    CrfSettings,
    SecondFrameCue,
    crf_problem,
    solve_crf,
    train_crf_weights,
)
from cog_ros.tools.convert import frame_stamp_ns
from cog_ros.tools.evaluate import node_algorithm_params
from cog_ros.tools.executor import ExecutorSpec, Failures, open_executor
from cog_ros.tools.reports import write_json_report
from cog_ros.tools.train_sceneflow import write_scene_flow_params

Job = tuple[Path, str, int, SceneFlowParams, Path]
JOINT_KEYS = (
    'image2', 'initial2', 'disparity2', 'truth2', 'linked', 'link_first', 'link_second'
)  # fmt: skip


def collection_params(params: SceneFlowParams) -> SceneFlowParams:
    """``params`` with the CRF, the recovery and the per-segment stereo off (module doc)."""
    flat = to_flat(params)
    flat.update({'objects.refine.crf': False, 'recovery.enabled': False})
    flat['segment_stereo.enabled'] = False
    return from_flat(SceneFlowParams, flat)


def collect_frame(job: Job) -> int:
    """Step 1 for one frame (module doc); returns its number of segments."""
    root, frame_id, index, params, out = job
    frame = read_kitti_frame(root, frame_id)
    truth_map = (frame.ground_truth or {}).get('obj_map')
    if truth_map is None or frame.left_1 is None:
        raise DatasetError(f'{root}/{frame_id}: needs both pairs and an obj_map')
    result = estimate_scene_flow(
        frame.left_0, frame.right_0, frame.left_1, frame.right_1, frame.stereo,
        params=params, rng=np.random.default_rng(frame_stamp_ns(index)),
    )  # fmt: skip
    margin = params.objects.refine.margin_px
    settings = params.objects.refine.crf_settings
    arrays: dict[str, np.ndarray] = {}
    cue, frame_2 = None, None
    if result.moving_next is not None:
        flow = result.stages[0].flow
        cue = second_frame_cue(
            result.moving_next, flow, frame.left_0, frame.left_1,
            sigma_img=params.objects.refine.crf_sigma_img,
        )  # fmt: skip
        frame_2 = second_frame(frame.left_1, result.disparity_1, result.moving_next, flow, cue)
    for k, obj in enumerate(result.objects):
        ids, counts = np.unique(truth_map[obj.mask], return_counts=True)
        counts[ids == 0] = 0
        truth = truth_map == ids[np.argmax(counts)] if counts.max() > 0 else obj.mask & False
        rows, cols = mask_box(obj.mask, margin)
        arrays[f'image_{k}'] = frame.left_0[rows, cols]
        arrays[f'mask_{k}'] = obj.mask[rows, cols]
        arrays[f'disparity_{k}'] = result.disparity_0[rows, cols]
        arrays[f'truth_{k}'] = truth[rows, cols]
        if cue is not None:
            arrays[f'second_{k}'] = cue.segmentation[rows, cols]
            arrays[f'cost_{k}'] = cue.match_cost[rows, cols]
        joint = None if frame_2 is None else joint_problem(
            frame.left_0, obj.mask, result.disparity_0, frame_2, settings
        )  # fmt: skip
        true_flow = frame.ground_truth.get('flow_occ')
        if joint is not None and true_flow is not None:
            assert joint.first.rows == rows and joint.first.cols == cols
            box = (joint.second.rows, joint.second.cols)
            moved = moved_truth(truth, true_flow)
            arrays[f'image2_{k}'] = frame.left_1[box]
            arrays[f'initial2_{k}'] = joint.second.initial
            arrays[f'disparity2_{k}'] = result.disparity_1[box]
            arrays[f'truth2_{k}'] = moved[box]
            arrays[f'linked_{k}'] = joint.first.second_frame
            arrays[f'link_first_{k}'] = joint.link_first
            arrays[f'link_second_{k}'] = joint.link_second
    out.parent.mkdir(parents=True, exist_ok=True)
    partial = out.with_name(f'.{out.name}.partial.npz')
    np.savez_compressed(partial, **arrays)
    os.replace(partial, out)
    return len(result.objects)


def load_examples(path: Path) -> list[dict[str, np.ndarray]]:
    """The segments stored by :func:`collect_frame` in ``path``."""
    with np.load(path) as stored:
        count = sum(1 for key in stored.files if key.startswith('mask_'))
        keys = ('image', 'mask', 'disparity', 'truth', 'second', 'cost', *JOINT_KEYS)
        return [
            {key: stored[f'{key}_{k}'] for key in keys if f'{key}_{k}' in stored.files}
            for k in range(count)
        ]


def _problem(example: dict[str, np.ndarray], settings: CrfSettings) -> CrfProblem:
    cue = None
    if 'second' in example:
        cue = SecondFrameCue(example['second'], example['cost'])
    return crf_problem(
        example['image'], example['mask'], example['disparity'], settings, second_frame=cue
    )


def moved_truth(truth: np.ndarray, true_flow: np.ndarray) -> np.ndarray:
    """The (H, W) bool second-frame truth of a segment: its true first-frame pixels moved by the
    true flow (``true_flow``, NaN invalid), gaps of one pixel closed (the generator writes no
    second-frame object map; an object's own occlusions are ignored)."""
    h, w = truth.shape
    rows, cols = np.nonzero(truth)
    with np.errstate(invalid='ignore'):
        qx = np.rint(cols + true_flow[rows, cols, 0])
        qy = np.rint(rows + true_flow[rows, cols, 1])
        ok = (qx >= 0) & (qx < w) & (qy >= 0) & (qy < h)
    moved = np.zeros((h, w), np.uint8)
    moved[qy[ok].astype(int), qx[ok].astype(int)] = 1
    return cv2.morphologyEx(moved, cv2.MORPH_CLOSE, np.ones((3, 3), np.uint8)).astype(bool)


def _joint_problem(example: dict[str, np.ndarray], settings: CrfSettings) -> JointProblem:
    first = crf_problem(
        example['image'], example['mask'], example['disparity'], settings,
        second_frame=SecondFrameCue(example['linked'], example['cost']),
    )  # fmt: skip
    h, w = example['initial2'].shape
    second = crf_problem(
        example['image2'], example['initial2'], example['disparity2'], settings,
        box=(slice(0, h), slice(0, w)),
    )  # fmt: skip
    link_first = example['link_first']
    cost = example['cost'].ravel()[link_first].astype(np.float64)
    return JointProblem(first, second, link_first, example['link_second'], cost)


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    union = np.count_nonzero(a | b)
    return 1.0 if union == 0 else np.count_nonzero(a & b) / union


def train_segmentation_command(
    data: Sequence[Path],
    out: Path,
    *,
    work: Path | None = None,
    resume: bool = False,
    lam: float = 1e-3,
    max_epochs: int = 15,
    seed: int = 0,
    executor: ExecutorSpec | None = None,
    strict: bool = False,
    progress: bool = True,
    joint: bool = False,
) -> dict[str, Any]:
    """Collect, train, write (module doc); returns the log's contents."""
    work = Path(work) if work is not None else out.with_name(out.name + '.work')
    if work.exists() and any(work.iterdir()) and not resume:
        raise InputError(f'{work} exists: pass --resume to continue, or remove it')
    packaged = node_algorithm_params('cascade')
    params = collection_params(packaged)
    refine = packaged.objects.refine
    jobs: list[Job] = []
    for root in data:
        frames = find_kitti_frames(root)
        if not frames:
            raise InputError(f'{root}: no KITTI-layout frames found')
        tag = hashlib.sha1(str(Path(root).resolve()).encode()).hexdigest()[:8]
        for index, frame_id in enumerate(frames):
            target = work / 'examples' / f'{Path(root).name}_{tag}_{frame_id}.npz'
            jobs.append((Path(root), frame_id, index, params, target))
    todo = [job for job in jobs if not job[4].exists()]
    failures = Failures(strict, tqdm.write)
    with open_executor(executor or ExecutorSpec(workers=1)) as pool:
        results = pool.imap(collect_frame, todo)
        bar = tqdm(results, total=len(todo), desc='segments', unit='frame', disable=not progress)
        for job, result in zip(todo, bar, strict=True):
            failures.ok(job[1], result)
    examples = [e for job in jobs if job[4].exists() for e in load_examples(job[4])]
    if not examples:
        raise InputError(f'{", ".join(map(str, data))}: no moving segment to learn from')
    settings = refine.crf_settings
    if joint:
        examples = [e for e in examples if 'link_first' in e]
        if not examples:
            raise InputError('--joint: no segment has a second-frame segmentation to learn from')
    bar = tqdm(total=max_epochs, desc='S-SVM', unit='epoch', disable=not progress)

    def on_epoch(epoch: int, gap: float) -> None:
        bar.update(1)
        bar.set_postfix({'gap': f'{gap:.4f}'})

    rng = np.random.default_rng(seed)
    if joint:
        problems = [_joint_problem(e, settings) for e in examples]
        truths = [(e['truth'], e['truth2']) for e in examples]
        weights, result = train_joint_weights(
            [(p, t1, t2) for p, (t1, t2) in zip(problems, truths, strict=True)], lam=lam,
            max_epochs=max_epochs, rng=rng, on_epoch=on_epoch,
        )  # fmt: skip
        before = [_iou(p.first.initial, t[0]) for p, t in zip(problems, truths, strict=True)]
        after = [
            _iou(solve_joint(p, weights)[0], t[0]) for p, t in zip(problems, truths, strict=True)
        ]
    else:
        problems = [_problem(e, settings) for e in examples]
        truths = [e['truth'][p.rows, p.cols] for e, p in zip(examples, problems, strict=True)]
        weights, result = train_crf_weights(
            list(zip(problems, truths, strict=True)), lam=lam, max_epochs=max_epochs, rng=rng,
            on_epoch=on_epoch,
        )  # fmt: skip
        before = [_iou(p.initial, t) for p, t in zip(problems, truths, strict=True)]
        after = [_iou(solve_crf(p, weights), t) for p, t in zip(problems, truths, strict=True)]
    bar.close()
    values = {
        'objects.refine.crf': True,
        'objects.refine.crf_joint': joint,
        'objects.refine.crf_weights': [float(w) for w in weights],
    }
    write_scene_flow_params(out, values, 'cog-ros train segmentation: the refinement CRF')
    log = {
        'data': [str(Path(root).resolve()) for root in data],
        'frames': len(jobs),
        'segments': len(examples),
        'joint': joint,
        'lam': lam,
        'epochs': result.epochs,
        'duality_gaps': result.duality_gaps.tolist(),
        'weights': values['objects.refine.crf_weights'],
        'settings': dataclasses.asdict(settings),
        'mask_iou_before': float(np.mean(before)),
        'mask_iou_after': float(np.mean(after)),
    }
    write_json_report(out.with_name(out.name + '.log.json'), log)
    return log
