"""``cog-ros render detection``: pictures of 3D detections next to the ground truth, and PR
curves.

Two sources, as ``render sceneflow`` has: ``--data`` runs the node's pipeline in process on
SUN RGB-D frames (what ``cog-ros eval detection`` scores), ``--results`` reads what
``cog_detector`` (and ``layout_node``, when it ran) published in a ``cog-ros replay`` results
bag, with the bag's ``/ground_truth/cuboids`` and ``/ground_truth/layout``.

Writes ``<frame>.png`` per frame (the frame name with '/' as '__'; colour image with the
projected boxes | top-down view, :func:`cog_ros.core.render_detection.detection_panel`) and
``pr_<category>.png`` per category (precision vs recall over all frames at the IoU threshold),
and returns the AP numbers in the form of ``eval detection``'s report (``AP``, ``mAP``,
``categories``, ``frames``, ``seconds_per_frame``, ``iou_threshold``).
"""

from __future__ import annotations

import time
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from cog_ros.core.camera import PinholeCamera
from cog_ros.core.cog.detection import DetectionParams
from cog_ros.core.cog.pipeline import detect_sunrgbd_frame
from cog_ros.core.cog.scene_features import sunrgbd_rgbd
from cog_ros.core.cog.support import SMALL_OBJECT_CATEGORIES
from cog_ros.core.errors import InputError
from cog_ros.core.metrics.sunrgbd import SUNRGBD_10_CLASSES, normalize_category
from cog_ros.core.render import save_png
from cog_ros.core.render_detection import detection_panel
from cog_ros.core.render_pr import pr_curve_image
from cog_ros.core.scene3d import Cuboid, RoomLayout
from cog_ros.nodes.bagio import bag_topics, messages_by_log_time
from cog_ros.tools.eval_detection import (
    ap_summary,
    frame_loaders,
    load_models,
    load_stage_cascade,
    mean_ap,
    node_detection_params,
    node_params,
    packaged_model_dir,
)
from cog_ros.tools.evaluate import node_seconds_per_frame
from msg_adapters.camera_info import camera_info_to_pinhole
from msg_adapters.imu import imu_to_r_world_camera
from msg_adapters.markers import marker_array_to_cuboids, marker_array_to_room
from msg_adapters.rgb import image_to_rgb

IOU_THRESHOLD = 0.25


@dataclass(frozen=True, slots=True, eq=False)
class DetectionFrame:
    """One frame to draw and score.

    Attributes:
        name: dataset frame name.
        rgb: (H, W, 3) uint8 colour image.
        camera: its 0-based camera.
        r_upright_optical: (3, 3) optical -> upright (gravity-aligned) rotation.
        detections: detected cuboids (upright frame, ``score`` = confidence).
        ground_truth: annotated cuboids (upright frame).
        room: the estimated room (``layout_node``), if any.
        room_truth: the annotated room, if any.
        seconds: time spent reading the frame and detecting (None when not measured here).
        scored: whether the frame counts towards the AP (False for a dataset frame without any
            box annotation: unlabelled, not empty; as ``eval detection`` skips it).
    """

    name: str
    rgb: np.ndarray
    camera: PinholeCamera
    r_upright_optical: np.ndarray
    detections: tuple[Cuboid, ...]
    ground_truth: tuple[Cuboid, ...]
    room: RoomLayout | None = None
    room_truth: RoomLayout | None = None
    seconds: float | None = None
    scored: bool = True


def frames_from_data(
    data: Path,
    model: Path | None = None,
    *,
    max_frames: int | None = None,
    detection: DetectionParams | None = None,
    progress: bool = False,
) -> tuple[Iterator[DetectionFrame], list[str]]:
    """The node's pipeline on the SUN RGB-D frames under ``data`` (the first ``max_frames`` by
    name), one frame at a time, and the models' categories."""
    detection = node_detection_params() if detection is None else detection
    source = packaged_model_dir() if model is None else Path(model)
    models = load_models(source)
    cascade = load_stage_cascade(source, detection, models)
    loaders = frame_loaders(data, max_frames)

    def frames() -> Iterator[DetectionFrame]:
        for name, load in tqdm(loaders, desc='detect', unit='frame', disable=not progress):
            start = time.perf_counter()
            frame = load()
            boxes = tuple(detect_sunrgbd_frame(frame, models, params=detection, cascade=cascade))
            _, _, camera, r_upright_optical = sunrgbd_rgbd(frame)
            yield DetectionFrame(
                name=name,
                rgb=frame.rgb,
                camera=camera,
                r_upright_optical=r_upright_optical,
                detections=boxes,
                ground_truth=frame.objects,
                room_truth=frame.layout,
                seconds=time.perf_counter() - start,
                scored=frame.annotated,
            )

    return frames(), [normalize_category(m.category) for m in models]


def _frame_topics(namespace: str) -> dict[str, str]:
    return {
        '/dataset/frame': 'name',
        f'{namespace}/color/image_raw': 'rgb',
        f'{namespace}/color/camera_info': 'info',
        f'{namespace}/imu': 'imu',
        f'{namespace}/cuboids': 'cuboids',
        f'{namespace}/room': 'room',
        '/ground_truth/cuboids': 'truth',
        '/ground_truth/layout': 'room_truth',
    }


def _decoded_frame(messages: dict[str, Any]) -> DetectionFrame:
    """A frame from its decoded messages; boxes the node published in the optical frame are
    rotated back with the frame's IMU orientation, as the node rotated them out."""
    r_world_camera = imu_to_r_world_camera(messages['imu'])
    r_box = r_world_camera.T
    cuboids, truth = messages.get('cuboids'), messages.get('truth')
    room, room_truth = messages.get('room'), messages.get('room_truth')
    detections = [] if cuboids is None else marker_array_to_cuboids(cuboids, r_frame_box=r_box)
    return DetectionFrame(
        name=messages['name'].data,
        rgb=image_to_rgb(messages['rgb']),
        camera=camera_info_to_pinhole(messages['info']),
        r_upright_optical=r_world_camera,
        detections=tuple(detections),
        ground_truth=() if truth is None else tuple(marker_array_to_cuboids(truth)),
        room=None if room is None else marker_array_to_room(room, r_frame_room=r_box),
        room_truth=None if room_truth is None else marker_array_to_room(room_truth),
    )


def frames_from_results_bag(bag: Path, *, namespace: str = '/camera') -> Iterator[DetectionFrame]:
    """What the nodes published per dataset frame of a results bag, one frame at a time.

    A frame's messages share its log time (``cog-ros convert`` stamps frame i at (i + 1) s, and
    replay records each output at the time of the input that caused it).

    Raises:
        InputError: the bag has no ``/dataset/frame`` or no ``<namespace>/cuboids`` topic.
    """
    topics = _frame_topics(namespace)
    present = bag_topics(bag)
    missing = [t for t in ('/dataset/frame', f'{namespace}/cuboids') if t not in present]
    if missing:
        raise InputError(
            f'{bag}: no {" or ".join(missing)} messages; expected the results of '
            '`cog-ros replay --nodes cog_detector` on a `cog-ros convert sunrgbd` bag'
        )
    return _results_frames(bag, topics)


def _results_frames(bag: Path, topics: dict[str, str]) -> Iterator[DetectionFrame]:
    for messages in messages_by_log_time(bag, topics):
        yield _decoded_frame(messages)


def png_name(frame_name: str) -> str:
    """``votenet_rgbd/000001`` -> ``votenet_rgbd__000001.png``."""
    return frame_name.replace('/', '__') + '.png'


def render_detection_frames(
    frames: Iterable[DetectionFrame],
    out: Path,
    categories: Iterable[str],
    *,
    iou_threshold: float = IOU_THRESHOLD,
    height_px: int = 480,
) -> dict[str, Any]:
    """Write the per-frame panels and per-category PR curves under ``out``; the AP report
    (``seconds_per_frame``: mean of the frames' ``seconds``, None when none was measured).

    Categories of ``categories`` are scored even without GT or detections (AP null without GT);
    detections of other categories are drawn but not scored. Frames not ``scored`` are drawn
    and listed as ``skipped_unannotated``.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    detections: dict[str, list[Cuboid]] = {}
    truth: dict[str, list[Cuboid]] = {}
    seconds: list[float] = []
    drawn: set[str] = set()
    for frame in frames:
        if frame.name in drawn:
            raise InputError(f'frame {frame.name!r} appears twice')
        drawn.add(frame.name)
        if frame.scored:
            detections[frame.name] = list(frame.detections)
            truth[frame.name] = list(frame.ground_truth)
        if frame.seconds is not None:
            seconds.append(frame.seconds)
        panel = detection_panel(
            frame.rgb,
            frame.camera,
            frame.r_upright_optical,
            detections=frame.detections,
            ground_truth=frame.ground_truth,
            room=frame.room,
            room_truth=frame.room_truth,
            title=frame.name,
            height_px=height_px,
        )
        save_png(out / png_name(frame.name), panel)
    if not drawn:
        raise InputError('no frames to render')
    categories = list(dict.fromkeys(normalize_category(c) for c in categories))
    aps, details, results = ap_summary(detections, truth, categories, iou_threshold)
    for category, result in results.items():
        save_png(out / f'pr_{category}.png', pr_curve_image(result, iou_threshold=iou_threshold))
    return {
        'mAP': mean_ap(aps),
        'mAP10': mean_ap(aps, SUNRGBD_10_CLASSES),
        'mAP_small': mean_ap(aps, SMALL_OBJECT_CATEGORIES),
        'AP': aps,
        'frames': len(detections),
        'skipped_unannotated': sorted(drawn - set(detections)),
        'iou_threshold': iou_threshold,
        'seconds_per_frame': float(np.mean(seconds)) if seconds else None,
        'categories': details,
        'pictures': str(out),
    }


def render_detection_command(
    out: Path,
    *,
    data: Path | None = None,
    results: Path | None = None,
    model: Path | None = None,
    max_frames: int | None = None,
    progress: bool = False,
) -> dict[str, Any]:
    """``cog-ros render detection``: pictures and the AP report, from ``data`` (in process) or
    from a ``results`` bag; ``seconds_per_frame`` is the detector's time per frame (None when
    unknown)."""
    if (data is None) == (results is None):
        raise InputError('give exactly one of --data DIR and --results OUT.mcap')
    if results is not None:
        if model is not None or max_frames is not None:
            raise InputError('--model and --max-frames go with --data, not --results')
        report = render_detection_frames(
            frames_from_results_bag(results), out, node_params().categories
        )
        seconds = node_seconds_per_frame(results, 'cog_detector')
        report['source'] = str(Path(results).resolve())
    else:
        assert data is not None
        frames, categories = frames_from_data(
            data, model, max_frames=max_frames, progress=progress
        )
        report = render_detection_frames(frames, out, categories)
        seconds = report['seconds_per_frame']
        report['source'] = str(Path(data).resolve())
    report['seconds_per_frame'] = seconds
    return report
