"""``make demo``: dataset/procedural frames -> MCAP -> real scene_flow_node -> results -> metrics
and pictures."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from cog_ros.nodes.dds_env import unsafe_dds_settings
from cog_ros.tools.convert import convert_kitti
from cog_ros.tools.run import eval_command, render_command, replay_command

REPO = Path(__file__).resolve().parents[2]
DEMO_BAG = REPO / 'bags' / 'demo_stereo.mcap'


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
        json=out / f'{bag.stem}_metrics.json',
        out=out / f'{bag.stem}_png',
    )
    metrics = eval_command(args)
    render_command(args)
    return metrics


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
    (out / 'summary.json').write_text(json.dumps(summary, indent=2))
    print(
        f'\nAll outputs are in {out.resolve()}: results bags (*.mcap), metrics (*.json), '
        'pictures (*_png/*.png).'
    )
