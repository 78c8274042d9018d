"""``make demo``: dataset/procedural frames -> MCAP -> real nodes -> results -> metrics and
pictures.

Stereo half: scene_flow_node on the procedural stereo bag (and the KITTI samples when present),
KITTI 2015 metrics, error pictures. Indoor half: cog_detector + layout_node on the synthetic
indoor bag (and the real SUN RGB-D samples with boxes when present), AP at 3D IoU 0.25 of the
boxes the node published against the bag's ground truth, the layout IoUs of the room
layout_node published, pictures of every frame (boxes and room) and PR curves.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from cog_ros.core.datasets.sunrgbd_sources import sunrgbd_frame_sources
from cog_ros.core.errors import InputError
from cog_ros.nodes.dds_env import unsafe_dds_settings
from cog_ros.tools.convert import convert_kitti, convert_sunrgbd
from cog_ros.tools.eval_detection import format_detection_table
from cog_ros.tools.eval_layout import METRICS, format_layout_table
from cog_ros.tools.eval_layout_results import eval_layout_results
from cog_ros.tools.render_detection import render_detection_command
from cog_ros.tools.run import eval_command, render_command, replay_command

REPO = Path(__file__).resolve().parents[2]
DEMO_BAG = REPO / 'bags' / 'demo_stereo.mcap'
DEMO_INDOOR_BAG = REPO / 'bags' / 'demo_indoor.mcap'
INDOOR_NODES = ['cog_detector', 'layout_node']
# The real SUN RGB-D samples with 3D boxes: the seven VoteNet RGB-D frames and the raw kv1
# office frame (its chair and bookshelves). The VoteNet-processed sunrgbd_trainval/00000[1-4]
# are the same scenes as votenet_rgbd/00000[1-4] and are left out, not counted twice.
SUNRGBD_DEMO_FRAMES = (
    *(f'votenet_rgbd/{i:06d}' for i in range(1, 8)),
    'SUNRGBD/kv1/b3dodata/img_0063',
)


def _run_one(title: str, bag: Path, out: Path, data: Path | None) -> dict:
    print(f'\n=== {title} ===')
    results = out / f'{bag.stem}_results.mcap'
    replay_command(bag, results, ['scene_flow_node'], None, 120.0)
    args = argparse.Namespace(
        results=results,
        method=None,
        data=data,
        frames=None,
        calib=None,
        segmentation='motion',
        json=out / f'{bag.stem}_metrics.json',
        out=out / f'{bag.stem}_png',
    )
    metrics = eval_command(args)
    render_command(args)
    return metrics


def _run_indoor(title: str, bag: Path, out: Path) -> dict[str, Any]:
    """cog_detector + layout_node over ``bag``; AP of what the detector published, pictures."""
    print(f'\n=== {title} ===')
    results = out / f'{bag.stem}_results.mcap'
    replay_command(bag, results, INDOOR_NODES, None, 300.0)
    pictures = out / bag.stem
    report = render_detection_command(pictures, results=results)
    print('AP [%] at 3D IoU 0.25 of the boxes cog_detector published (SUN RGB-D toolbox rules)')
    print(format_detection_table(report))
    metrics = out / f'{bag.stem}_metrics.json'
    metrics.write_text(json.dumps(report, indent=2) + '\n')
    print(f'metrics: {metrics}')
    print(f'pictures: {pictures}/*.png (one per frame, pr_<category>.png per category)')
    summary = {'mAP': report['mAP'], 'AP': report['AP'], 'frames': report['frames']}
    try:
        layout = eval_layout_results(results, json_out=out / f'{bag.stem}_layout.json')
    except InputError as error:  # no frame with an annotated room
        print(f'(no room layout scored: {error})')
        return summary
    print('room layout [%] that layout_node published, against the annotated room')
    print(format_layout_table(layout))
    return {**summary, 'layout': {m: layout[m] for m in METRICS}}


def _sunrgbd_frames(root: Path) -> list[str]:
    """The demo's real frames that exist under ``root``."""
    if not root.is_dir():
        return []
    available = sunrgbd_frame_sources(root)
    return [name for name in SUNRGBD_DEMO_FRAMES if name in available]


def run_demo(out: Path, data_root: Path) -> None:
    problems = unsafe_dds_settings()
    if problems:
        raise RuntimeError(f'refusing to start ROS with unsafe DDS settings: {problems}')
    out.mkdir(parents=True, exist_ok=True)
    summary = {
        'procedural': _run_one(
            'procedural stereo frames with exact ground truth (bags/demo_stereo.mcap)',
            DEMO_BAG,
            out,
            None,
        )['mean']
    }
    kitti = data_root / 'kitti_scene_flow_2015'
    if (kitti / 'training' / 'image_2').is_dir():
        bag = out / 'kitti_sample.mcap'
        print(f'\n=== converting real KITTI 2015 frames from {kitti} ===')
        convert_kitti(kitti, bag)
        summary['kitti'] = _run_one(
            'KITTI 2015 training samples (non-commercial data)', bag, out, kitti
        )['mean']
    else:
        print(f'\n(no KITTI samples at {kitti}: only the procedural bag was run)')

    indoor = out / 'indoor'
    indoor.mkdir(exist_ok=True)
    summary['indoor_synthetic'] = _run_indoor(
        'synthetic indoor RGB-D frames with exact boxes (bags/demo_indoor.mcap)',
        DEMO_INDOOR_BAG,
        indoor,
    )
    sunrgbd = data_root / 'sunrgbd'
    frames = _sunrgbd_frames(sunrgbd)
    if frames:
        bag = indoor / 'sunrgbd_sample.mcap'
        print(
            f'\n=== converting {len(frames)} real SUN RGB-D frames with boxes from {sunrgbd} ==='
        )
        convert_sunrgbd(sunrgbd, bag, frames=frames)
        summary['indoor_sunrgbd'] = _run_indoor(
            'SUN RGB-D samples with 3D boxes (research use)', bag, indoor
        )
    else:
        print(f'\n(no SUN RGB-D samples at {sunrgbd}: only the synthetic indoor bag was run)')
    (out / 'summary.json').write_text(json.dumps(summary, indent=2))
    print(
        f'\nAll outputs are in {out.resolve()}: results bags (*.mcap), metrics (*.json), '
        'pictures (*_png/*.png; indoor/*/*.png).'
    )
