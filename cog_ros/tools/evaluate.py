"""Scene-flow evaluation inputs: ground truth from KITTI files or a bag, estimates from a results
bag (what the nodes published) or computed in process with scene_flow_node's core and its
packaged parameters (``--method`` picks baseline or cascade)."""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from cog_ros.core.camera import StereoCamera
from cog_ros.core.config import load_ros_yaml
from cog_ros.core.datasets.kitti import (
    find_kitti_frames,
    read_kitti_frame,
)
from cog_ros.core.errors import InputError
from cog_ros.core.metrics.kitti import (
    OutlierCount,
    SceneFlowEstimate,
    SceneFlowGroundTruth,
    count_scene_flow_frame,
)
from cog_ros.core.scene_flow.baseline import compute_disparity
from cog_ros.core.scene_flow.cascade import (
    SceneFlow,
    SceneFlowParams,
    estimate_scene_flow,
    method_stages,
)
from cog_ros.core.scene_flow.node_params import SceneFlowNodeParams
from cog_ros.core.scene_flow.params import StereoParams
from cog_ros.nodes.bagio import read_raw_messages
from cog_ros.nodes.package_files import find_config_file
from cog_ros.tools.convert import KITTI_GT_TOPICS, frame_stamp_ns, select_frames
from cog_ros.tools.executor import Failures
from cog_ros.tools.segmentation_source import check_segmentation_source, frame_instances
from msg_adapters.disparity import disparity_msg_to_array
from msg_adapters.flow import image_to_flow
from msg_adapters.header import header_stamp_ns
from msg_adapters.image import image_to_array
from msg_adapters.instances import image_to_instances
from msg_adapters.rgb import image_to_rgb

STATS_TOPIC = '/replay/stats'


def node_seconds_per_frame(bag: Path, node: str) -> float | None:
    """A node's compute seconds per dataset frame, from a results bag's replay stats."""
    for message in read_raw_messages(bag, [STATS_TOPIC]):
        stats = json.loads(message.decode().data)
        entry = stats.get('nodes', {}).get(node)
        frames = stats.get('dataset_frames') or 0
        if entry is not None and frames:
            return float(entry['busy_s']) / frames
    return None


@dataclass(frozen=True, slots=True, eq=False)
class EvalFrame:
    name: str
    ground_truth: SceneFlowGroundTruth
    estimate: SceneFlowEstimate
    left_image: np.ndarray | None = None
    scene_flow: SceneFlow | None = None  # the core's whole result, when computed in process
    stereo: StereoCamera | None = None  # the frame's cameras, with scene_flow


@dataclass(frozen=True, slots=True)
class FrameCounts:
    """What one in-process frame sends back: the outlier counts of the final estimate and of
    each stage of the method (name, counts, seconds), and its compute seconds."""

    counts: dict[str, OutlierCount]
    seconds: float
    stages: tuple[tuple[str, dict[str, OutlierCount], float], ...]


def ground_truth_from_maps(maps: dict[str, np.ndarray]) -> SceneFlowGroundTruth:
    if 'disp_occ_0' not in maps:
        raise InputError(f'ground truth needs disp_occ_0, have {sorted(maps)}')
    return SceneFlowGroundTruth(**maps)


def _frame_names(bag: Path) -> dict[int, str]:
    return {m.log_time_ns: m.decode().data for m in read_raw_messages(bag, ['/dataset/frame'])}


def ground_truth_from_bag(bag: Path) -> dict[str, SceneFlowGroundTruth]:
    """GT maps of every ``/dataset/frame`` of a converted (or results) bag."""
    names = _frame_names(bag)
    topic_key = {topic: key for key, topic in KITTI_GT_TOPICS.items()}
    maps: dict[str, dict[str, np.ndarray]] = {name: {} for name in names.values()}
    for message in read_raw_messages(bag, list(topic_key)):
        msg = message.decode()
        name = names.get(header_stamp_ns(msg))
        if name is None:
            continue
        key = topic_key[message.topic]
        maps[name][key] = image_to_flow(msg) if key.startswith('flow') else image_to_array(msg)
    return {name: ground_truth_from_maps(m) for name, m in maps.items() if m}


def estimates_from_results_bag(
    bag: Path, *, namespace: str = '/stereo'
) -> tuple[dict[str, SceneFlowEstimate], float | None]:
    """What scene_flow_node published, per dataset frame, and its seconds per frame if known:
    ``disparity_refined`` (the cascade's) as the first-frame disparity where published, else
    ``disparity``."""
    names = _frame_names(bag)
    if not names:
        raise InputError(
            f'{bag}: no /dataset/frame messages; was it made by cog-ros convert/replay?'
        )
    fields: dict[str, dict[str, np.ndarray]] = {name: {} for name in names.values()}
    topics = {
        f'{namespace}/disparity': 'disparity_0',
        f'{namespace}/disparity_refined': 'refined',
        f'{namespace}/disparity_next': 'disparity_1',
        f'{namespace}/flow': 'flow',
    }
    seconds = None
    for message in read_raw_messages(bag, [*topics, STATS_TOPIC]):
        msg = message.decode()
        if message.topic == STATS_TOPIC:
            stats = json.loads(msg.data)
            seconds = stats.get('seconds_per_frame')
            continue
        name = names.get(header_stamp_ns(msg))
        if name is None:
            continue
        key = topics[message.topic]
        fields[name][key] = (
            image_to_flow(msg) if key == 'flow' else disparity_msg_to_array(msg).disparity_px
        )
    for found in fields.values():  # the cascade's own first-frame disparity, when it has one
        if 'refined' in found:
            found['disparity_0'] = found.pop('refined')
    estimates = {n: SceneFlowEstimate(**f) for n, f in fields.items() if 'disparity_0' in f}
    if not estimates:
        raise InputError(
            f'{bag}: no {namespace}/disparity messages of the dataset frames; expected the '
            'results bag of `cog-ros replay --nodes scene_flow_node`, not its input'
        )
    return estimates, seconds


def _per_frame(bag: Path, topic: str, convert) -> dict[str, np.ndarray]:
    """``convert(msg)`` of every ``topic`` message stamped like a dataset frame, by frame name."""
    names = _frame_names(bag)
    found = {}
    for message in read_raw_messages(bag, [topic]):
        msg = message.decode()
        name = names.get(header_stamp_ns(msg))
        if name is not None:
            found[name] = convert(msg)
    return found


def segmentations_from_bag(bag: Path, *, namespace: str = '/stereo') -> dict[str, np.ndarray]:
    """The instance ids scene_flow_node published (``segmentation``) per dataset frame."""
    return _per_frame(bag, f'{namespace}/segmentation', image_to_instances)


def left_images_from_bag(bag: Path, *, namespace: str = '/stereo') -> dict[str, np.ndarray]:
    """The reference left image of every dataset frame in a bag."""
    return _per_frame(bag, f'{namespace}/left/image_rect', image_to_rgb)


def node_algorithm_params(method: str, params_file: Path | None = None) -> SceneFlowParams:
    """scene_flow_node's ``algorithm`` parameters from its packaged config (and a parameter
    file on top, as the node's ``--params-file``, e.g. ``train sceneflow``'s), with ``method``."""
    files = [f for f in (find_config_file('scene_flow_node.yaml'), params_file) if f is not None]
    params = (
        load_ros_yaml(files[0], 'scene_flow_node', SceneFlowNodeParams, *files[1:])
        if files
        else SceneFlowNodeParams()
    )
    return replace(params.algorithm, method=method)


Job = tuple[Path, str, int, SceneFlowParams, Path | None, str]


def in_process_frame(job: Job) -> tuple[EvalFrame, float]:
    """One frame of :func:`in_process_frames`: ``(root, frame_id, index in the converted bag,
    params, calib, segmentation source)`` -> the frame and its compute seconds."""
    root, frame_id, index, params, calib, segmentation = job
    frame = read_kitti_frame(root, frame_id, calib_fallback=calib)
    instances = frame_instances(frame, segmentation)
    started = time.perf_counter()
    result = None
    if frame.left_1 is None or frame.right_1 is None:
        from_core = estimate_stereo_only(frame.left_0, frame.right_0, params.stereo)
    else:
        result = estimate_scene_flow(
            frame.left_0,
            frame.right_0,
            frame.left_1,
            frame.right_1,
            frame.stereo,
            params=params,
            rng=np.random.default_rng(frame_stamp_ns(index)),
            instances=instances,
        )
        from_core = SceneFlowEstimate(result.disparity_0, result.disparity_1_ref, result.flow)
    seconds = time.perf_counter() - started
    truth = ground_truth_from_maps(frame.ground_truth)
    return (
        EvalFrame(
            frame_id,
            truth,
            from_core,
            frame.left_0,
            scene_flow=result,
            stereo=frame.stereo,
        ),
        seconds,
    )


def stage_estimates(
    params: SceneFlowParams, result: SceneFlow | None, final: SceneFlowEstimate, seconds: float
) -> tuple[tuple[str, SceneFlowEstimate, float], ...]:
    """(stage, estimate after it, its seconds) for every stage ``params`` runs. A stage the core
    did not reach (no ego-motion found; a stereo-only frame) repeats the final estimate at 0 s:
    that is what the frame's pipeline delivers after that stage."""
    ran = {} if result is None else {stage.name: stage for stage in result.stages}
    rows = []
    for name in method_stages(params.method, params.iterations):
        stage = ran.get(name)
        if stage is not None:
            estimate = SceneFlowEstimate(stage.disparity_0, stage.disparity_1_ref, stage.flow)
            rows.append((name, estimate, stage.seconds))
        else:  # a stereo-only frame spends all its time in the initializer
            spent = seconds if result is None and name == 'initializer' else 0.0
            rows.append((name, final, spent))
    return tuple(rows)


def in_process_counts(job: Job) -> FrameCounts:
    """:func:`in_process_frame` reduced to outlier counts (small enough to travel back from a
    remote worker): the final estimate's, each stage's, and the compute seconds."""
    frame, seconds = in_process_frame(job)
    truth, params = frame.ground_truth, job[3]
    stages = tuple(
        (name, count_scene_flow_frame(truth, estimate), stage_seconds)
        for name, estimate, stage_seconds in stage_estimates(
            params, frame.scene_flow, frame.estimate, seconds
        )
    )
    return FrameCounts(count_scene_flow_frame(truth, frame.estimate), seconds, stages)


def in_process_final_counts(job: Job) -> FrameCounts:
    """:func:`in_process_counts` without the per-stage counts (for searches that score only
    what the pipeline delivers)."""
    frame, seconds = in_process_frame(job)
    return FrameCounts(count_scene_flow_frame(frame.ground_truth, frame.estimate), seconds, ())


def counted_frames(
    pool: Any,
    jobs: Sequence[Job],
    failures: Failures,
    *,
    count: Callable[[Job], FrameCounts] = in_process_counts,
    disable_progress: bool | None = True,
) -> list[tuple[str, FrameCounts]]:
    """``count`` of every job on the executor ``pool``, in job order, as (frame, counts); a
    frame that cannot be read is left out (and recorded or raised by ``failures``).
    ``disable_progress``: tqdm's ``disable`` (None: a bar only on a terminal)."""
    results = pool.imap(count, jobs)
    bar = tqdm(results, total=len(jobs), desc='scene flow', unit='frame', disable=disable_progress)
    return [(job[1], r) for job, r in zip(jobs, bar, strict=True) if failures.ok(job[1], r)]


def in_process_jobs(
    root: Path,
    frames: Sequence[str] | None,
    *,
    params: SceneFlowParams,
    calib: Path | None,
    segmentation: str | Path = 'motion',
) -> list[Job]:
    """The jobs of :func:`in_process_frame` for the selected KITTI frames, in bag order."""
    check_segmentation_source(segmentation, params.method)
    selected = select_frames(find_kitti_frames(root), frames)
    source = str(segmentation)
    return [(Path(root), f, i, params, calib, source) for i, f in enumerate(selected)]


def in_process_frames(
    root: Path,
    frames: Sequence[str] | None,
    *,
    params: SceneFlowParams,
    calib: Path | None = None,
    segmentation: str | Path = 'motion',
) -> Iterator[tuple[EvalFrame, float]]:
    """Run the node's core in process on KITTI frames; yields each frame and its compute
    seconds. Each frame's RANSAC is seeded with the stamp ``convert kitti`` gives it, as the
    node seeds it, so a replay of the converted frames computes the same numbers.
    ``segmentation``: motion (the cascade's own), gt (``obj_map``) or a folder of instance maps."""
    jobs = in_process_jobs(root, frames, params=params, calib=calib, segmentation=segmentation)
    for job in jobs:
        yield in_process_frame(job)


def estimate_stereo_only(
    left: np.ndarray, right: np.ndarray, params: StereoParams
) -> SceneFlowEstimate:
    return SceneFlowEstimate(compute_disparity(left, right, params=params))
