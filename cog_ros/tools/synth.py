"""``cog-ros synth stereo-demo``: the small procedural demo bag shipped in ``bags/``."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from cog_ros.core.synthetic.stereo_scenes import StereoSceneParams, render_stereo_scene
from cog_ros.nodes.bagio import McapWriter
from cog_ros.tools.convert import frame_stamp_ns, write_stereo_frame

DEMO_SEED = 20181205
DEMO_FRAMES = 3


def write_stereo_demo_bag(
    out: Path, *, n_frames: int = DEMO_FRAMES, seed: int = DEMO_SEED
) -> None:
    """Procedural stereo frames with exact ground truth, in the same layout as KITTI bags."""
    rng = np.random.default_rng(seed)
    with McapWriter(out) as writer:
        for index in range(n_frames):
            scene = render_stereo_scene(StereoSceneParams(), rng=rng)
            write_stereo_frame(writer, scene, f'synthetic_{index:03d}', frame_stamp_ns(index))
