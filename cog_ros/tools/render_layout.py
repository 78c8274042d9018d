"""``cog-ros render layout``: pictures of the estimated room next to the annotated one.

For every frame with a room annotation under ``--data`` (SUN RGB-D frames, real or synthetic),
runs the ``--method`` estimator as ``cog-ros eval layout`` does and writes ``<frame>.png`` (the
frame name with '/' as '__'): the colour image with the room edges projected into it | a
top-down view of the depth points with the estimated (blue) and annotated (grey, dashed) floor
plans; the title holds the three IoUs. Returns ``eval layout``'s report for the same frames.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from cog_ros.core.cog.scene_features import sunrgbd_rgbd
from cog_ros.core.errors import InputError
from cog_ros.core.layout.estimate import estimate_layout
from cog_ros.core.layout.manhattan_voxels import ManhattanVoxelParams, layout_points
from cog_ros.core.metrics.layout import layout_scores
from cog_ros.core.render import save_png
from cog_ros.core.render_layout import layout_panel
from cog_ros.nodes.layout_estimator import layout_estimator
from cog_ros.tools.eval_detection import frame_loaders
from cog_ros.tools.eval_layout import METRICS, node_layout_params

_DRAWN_POINTS = 20_000


def render_layout_command(
    out: Path,
    *,
    data: Path,
    method: str | None = None,
    model: Path | None = None,
    max_frames: int | None = None,
    progress: bool = False,
) -> dict[str, Any]:
    """Write one picture per annotated frame into ``out``; returns the metrics report."""
    params = node_layout_params(method, model)
    method = params.method
    estimator = layout_estimator(params)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    frames: list[dict[str, Any]] = []
    loaders = frame_loaders(data, max_frames)
    for name, load in tqdm(loaders, desc='render layout', unit='frame', disable=not progress):
        frame = load()
        if frame.layout is None:
            continue
        rgb, depth_m, camera, rotation = sunrgbd_rgbd(frame)
        started = time.perf_counter()
        result = estimate_layout(depth_m, camera, rotation, estimator)
        seconds = time.perf_counter() - started
        if result.layout is None:
            row = {**dict.fromkeys(METRICS, 0.0), 'no_layout': result.reason}
            title = f'{name} | {method}: no room ({result.reason})'
        else:
            scores = layout_scores(result.layout, frame.layout, depth_m, camera, rotation)
            row = {m: round(getattr(scores, m), 4) for m in METRICS}
            title = (
                f'{name} | {method}: free-space {row["free_space_iou"]:.1f}  '
                f'room-3D {row["room_iou_3d"]:.1f}  floor-2D {row["floor_iou_2d"]:.1f}'
            )
        cloud = layout_points(
            depth_m, camera, rotation, params=ManhattanVoxelParams(max_points=_DRAWN_POINTS)
        )
        panel = layout_panel(
            rgb, cloud.points_m, camera, rotation,
            room=result.layout, room_truth=frame.layout, title=title,
        )  # fmt: skip
        save_png(out / f'{name.replace("/", "__")}.png', panel)
        frames.append({'frame': name, **row, 'seconds': round(seconds, 4)})
    if not frames:
        raise InputError(f'{data}: no frame with a room layout annotation (annotation3Dlayout)')
    return {
        **{m: float(np.mean([f[m] for f in frames])) for m in METRICS},
        'method': method,
        'frames': frames,
        'seconds_per_frame': float(np.mean([f['seconds'] for f in frames])),
    }
