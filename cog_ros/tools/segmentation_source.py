"""Where the cascade's instance maps come from (``--segmentation`` of ``eval sceneflow``,
``render sceneflow`` and ``convert kitti``): its own motion segments, the ground-truth
``obj_map``, or a folder of instance maps from any segmenter."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from cog_ros.core.datasets.kitti import KittiFrame, read_instance_map
from cog_ros.core.errors import InputError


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
