"""Scene-flow evaluation inputs: ground truth from KITTI files or a bag, estimates from a results
bag (what the nodes published) or computed in process with scene_flow_node's core and its
packaged parameters (``--method`` picks baseline or cascade)."""

from __future__ import annotations

import json
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from cog_ros.core.config import load_ros_yaml
from cog_ros.core.datasets.kitti import (
    KittiFrame,
    find_kitti_frames,
    read_instance_map,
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
from cog_ros.core.scene_flow.cascade import SceneFlowParams, estimate_scene_flow
from cog_ros.core.scene_flow.node_params import SceneFlowNodeParams
from cog_ros.core.scene_flow.params import StereoParams
from cog_ros.nodes.bagio import read_raw_messages
from cog_ros.nodes.package_files import find_config_file
from cog_ros.tools.convert import KITTI_GT_TOPICS, frame_stamp_ns, select_frames
from msg_adapters.disparity import disparity_msg_to_array
from msg_adapters.flow import image_to_flow
from msg_adapters.header import header_stamp_ns
from msg_adapters.image import image_to_array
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
    """What scene_flow_node published, per dataset frame, and its seconds per frame if known."""
    names = _frame_names(bag)
    if not names:
        raise InputError(
            f'{bag}: no /dataset/frame messages; was it made by cog-ros convert/replay?'
        )
    fields: dict[str, dict[str, np.ndarray]] = {name: {} for name in names.values()}
    topics = {
        f'{namespace}/disparity': 'disparity_0',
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
    estimates = {n: SceneFlowEstimate(**f) for n, f in fields.items() if 'disparity_0' in f}
    if not estimates:
        raise InputError(
            f'{bag}: no {namespace}/disparity messages of the dataset frames; expected the '
            'results bag of `cog-ros replay --nodes scene_flow_node`, not its input'
        )
    return estimates, seconds


def left_images_from_bag(bag: Path, *, namespace: str = '/stereo') -> dict[str, np.ndarray]:
    """The reference left image of every dataset frame in a bag."""
    names = _frame_names(bag)
    images = {}
    for message in read_raw_messages(bag, [f'{namespace}/left/image_rect']):
        msg = message.decode()
        name = names.get(header_stamp_ns(msg))
        if name is not None:
            images[name] = image_to_rgb(msg)
    return images


def node_algorithm_params(method: str) -> SceneFlowParams:
    """scene_flow_node's ``algorithm`` parameters from its packaged config, with ``method``."""
    path = find_config_file('scene_flow_node.yaml')
    params = (
        SceneFlowNodeParams()
        if path is None
        else load_ros_yaml(path, 'scene_flow_node', SceneFlowNodeParams)
    )
    return replace(params.algorithm, method=method)


def check_segmentation_source(source: str | Path, method: str) -> None:
    """InputError unless ``source`` is motion, gt or a folder, and usable with ``method``."""
    if str(source) == 'motion':
        return
    if str(source) != 'gt' and not Path(source).is_dir():
        raise InputError(
            f'--segmentation: expected motion, gt or a folder of <frame>_10.png instance maps, '
            f'got {source}'
        )
    if method != 'cascade':
        raise InputError(f'--segmentation {source} needs --method cascade, got {method}')


def frame_instances(frame: KittiFrame, source: str | Path) -> np.ndarray | None:
    """The instance map the cascade is given for ``frame``: None for motion segmentation, the
    frame's ``obj_map`` for gt, else ``<folder>/<frame>_10.png``."""
    if str(source) == 'motion':
        return None
    if str(source) == 'gt':
        if 'obj_map' not in frame.ground_truth:
            raise InputError(
                f'frame {frame.frame_id}: --segmentation gt needs obj_map/{frame.frame_id}_10.png '
                '(the bundled real KITTI samples have none; synthetic road scenes do)'
            )
        return frame.ground_truth['obj_map'].astype(np.int32)
    return read_instance_map(Path(source) / f'{frame.frame_id}_10.png', frame.left_0.shape[:2])


Job = tuple[Path, str, int, SceneFlowParams, Path | None, str]


def in_process_frame(job: Job) -> tuple[EvalFrame, float]:
    """One frame of :func:`in_process_frames`: ``(root, frame_id, index in the converted bag,
    params, calib, segmentation source)`` -> the frame and its compute seconds."""
    root, frame_id, index, params, calib, segmentation = job
    frame = read_kitti_frame(root, frame_id, calib_fallback=calib)
    instances = frame_instances(frame, segmentation)
    started = time.perf_counter()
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
    return EvalFrame(frame_id, truth, from_core, frame.left_0), seconds


def in_process_counts(job: Job) -> tuple[dict[str, OutlierCount], float]:
    """:func:`in_process_frame` reduced to the frame's outlier counts (small enough to travel
    back from a remote worker) and its compute seconds."""
    frame, seconds = in_process_frame(job)
    return count_scene_flow_frame(frame.ground_truth, frame.estimate), seconds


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
