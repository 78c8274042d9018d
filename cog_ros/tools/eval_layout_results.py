"""``cog-ros eval layout --results BAG``: the room-layout metrics of what ``layout_node``
published during a ``cog-ros replay`` of a ``cog-ros convert sunrgbd`` bag.

Per dataset frame (its messages share a log time) the published ``<namespace>/room`` is read
back into the upright frame with the frame's IMU orientation (as the node rotated it out), and
scored against ``/ground_truth/layout`` on the frame's own depth image and camera_info — the
same three metrics as ``eval layout --data``. A frame the node published no room for scores 0
(``no_layout``); frames without a room annotation are listed as ``skipped_unannotated``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from cog_ros.core.config import to_flat
from cog_ros.core.errors import InputError
from cog_ros.core.metrics.layout import FreeSpaceParams, layout_scores
from cog_ros.nodes.bagio import bag_topics, messages_by_log_time
from cog_ros.tools.eval_layout import METRICS
from cog_ros.tools.evaluate import node_seconds_per_frame
from cog_ros.tools.reports import write_json_report
from msg_adapters.camera_info import camera_info_to_pinhole
from msg_adapters.image import depth_image_to_metres
from msg_adapters.imu import imu_to_r_world_camera
from msg_adapters.markers import marker_array_to_room


def eval_layout_results(
    bag: Path,
    *,
    namespace: str = '/camera',
    json_out: Path | None = None,
    free_space: FreeSpaceParams = FreeSpaceParams(),
) -> dict[str, Any]:
    """The report of ``eval layout`` (module docstring) for a results bag."""
    room_topic = f'{namespace}/room'
    present = bag_topics(bag)
    missing = [t for t in ('/dataset/frame', room_topic) if t not in present]
    if missing:
        raise InputError(
            f'{bag}: no {" or ".join(missing)} messages; expected the results of '
            '`cog-ros replay --nodes layout_node` on a `cog-ros convert sunrgbd` bag'
        )
    topics = {
        '/dataset/frame': 'name',
        f'{namespace}/depth/image_raw': 'depth',
        f'{namespace}/depth/camera_info': 'info',
        f'{namespace}/imu': 'imu',
        room_topic: 'room',
        '/ground_truth/layout': 'truth',
    }
    frames: list[dict[str, Any]] = []
    unannotated: list[str] = []
    for messages in messages_by_log_time(bag, topics):
        name = messages['name'].data
        if 'truth' not in messages:
            unannotated.append(name)
            continue
        if 'room' not in messages:
            frames.append({'frame': name, **dict.fromkeys(METRICS, 0.0),
                           'no_layout': 'layout_node published no room'})  # fmt: skip
            continue
        r_upright_optical = imu_to_r_world_camera(messages['imu'])
        room = marker_array_to_room(messages['room'], r_frame_room=r_upright_optical.T)
        scores = layout_scores(
            room,
            marker_array_to_room(messages['truth']),
            depth_image_to_metres(messages['depth']),
            camera_info_to_pinhole(messages['info']),
            r_upright_optical,
            params=free_space,
        )
        frames.append({'frame': name, **{m: round(getattr(scores, m), 4) for m in METRICS}})
    if not frames:
        raise InputError(f'{bag}: no frame with a /ground_truth/layout annotation')
    report: dict[str, Any] = {
        **{m: float(np.mean([f[m] for f in frames])) for m in METRICS},
        'method': 'layout_node (published)',
        'frames': frames,
        'seconds_per_frame': node_seconds_per_frame(bag, 'layout_node'),
        'skipped_unannotated': unannotated,
        'results': str(Path(bag).resolve()),
        'free_space_params': to_flat(free_space),
    }
    if json_out is not None:
        write_json_report(json_out, report)
    return report
