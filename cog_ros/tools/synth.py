"""``cog-ros synth stereo-demo`` and ``synth indoor-demo``: the small procedural demo bags
shipped in ``bags/``."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from cog_ros.core.synthetic.indoor.generate import synthesize_indoor_frame
from cog_ros.core.synthetic.stereo_scenes import StereoSceneParams, render_stereo_scene
from cog_ros.nodes.bagio import McapWriter
from cog_ros.tools.convert import frame_stamp_ns, write_stereo_frame, write_sunrgbd_frame_messages

DEMO_SEED = 20181205
DEMO_FRAMES = 3
# The first seed from 20181205 up whose six frames show every packaged category (rechecked by
# test_cli.py whenever the generator changes).
INDOOR_DEMO_SEED = 20181207
INDOOR_DEMO_FRAMES = 6
INDOOR_DEMO_IMAGE_SCALE = 0.5
# Cycled; chosen (2026-12-18, for the 19 packaged categories) so that every category of the
# packaged models is in the bag.
INDOOR_DEMO_ROOMS = ('dining_room', 'bathroom', 'living_room', 'classroom', 'office', 'bedroom')


def write_stereo_demo_bag(
    out: Path, *, n_frames: int = DEMO_FRAMES, seed: int = DEMO_SEED
) -> None:
    """Procedural stereo frames with exact ground truth, in the same layout as KITTI bags."""
    rng = np.random.default_rng(seed)
    with McapWriter(out) as writer:
        for index in range(n_frames):
            scene = render_stereo_scene(StereoSceneParams(), rng=rng)
            write_stereo_frame(writer, scene, f'synthetic_{index:03d}', frame_stamp_ns(index))


def write_indoor_demo_bag(
    out: Path,
    *,
    n_frames: int = INDOOR_DEMO_FRAMES,
    seed: int = INDOOR_DEMO_SEED,
    image_scale: float = INDOOR_DEMO_IMAGE_SCALE,
) -> list[str]:
    """Synthetic indoor RGB-D frames (``cog-ros synth indoor``'s generator, frame i of dataset
    ``seed`` as the room type ``INDOOR_DEMO_ROOMS[i]``, rendered at ``image_scale``) with
    exact boxes and layout, in the layout of ``cog-ros convert sunrgbd`` bags (written by the
    same function). Returns the frame names."""
    names = []
    with McapWriter(out) as writer:
        for index in range(n_frames):
            room_type = INDOOR_DEMO_ROOMS[index % len(INDOOR_DEMO_ROOMS)]
            frame = synthesize_indoor_frame(
                seed, index, room_type=room_type, image_scale=image_scale
            ).frame
            write_sunrgbd_frame_messages(writer, frame, frame.name, frame_stamp_ns(index))
            names.append(frame.name)
    return names
