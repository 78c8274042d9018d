"""Every SUN RGB-D frame under a folder, raw layout or VoteNet-processed, by name."""

from __future__ import annotations

from collections.abc import Callable
from functools import partial
from pathlib import Path

from cog_ros.core.datasets.sunrgbd import SunRgbdFrame, find_sunrgbd_frames, read_sunrgbd_frame
from cog_ros.core.datasets.sunrgbd_processed import (
    find_processed_frames,
    processed_to_sunrgbd_frame,
    read_processed_frame,
)
from cog_ros.core.errors import DatasetError


def _read_processed(trainval: Path, frame_id: str) -> SunRgbdFrame:
    return processed_to_sunrgbd_frame(read_processed_frame(trainval, frame_id))


def sunrgbd_frame_sources(root: Path) -> dict[str, Callable[[], SunRgbdFrame]]:
    """``{name: loader}`` for the raw frame folders under ``root`` (name = the folder's path
    relative to ``root``), then the frames of every ``sunrgbd_trainval/`` folder (name =
    ``<its path>/<id>``; their points become depth images, see ``processed_to_sunrgbd_frame``).

    Raises:
        DatasetError: nothing of either kind under ``root``.
    """
    root = Path(root)
    sources: dict[str, Callable[[], SunRgbdFrame]] = {}
    for folder in find_sunrgbd_frames(root):
        name = folder.relative_to(root).as_posix() if folder != root else folder.name
        sources[name] = partial(read_sunrgbd_frame, folder)
    for trainval in sorted(p for p in root.rglob('sunrgbd_trainval') if p.is_dir()):
        prefix = trainval.relative_to(root).as_posix()
        for frame_id in find_processed_frames(trainval):
            sources[f'{prefix}/{frame_id}'] = partial(_read_processed, trainval, frame_id)
    if not sources:
        raise DatasetError(
            f'{root}: no SUN RGB-D frame folder (image/, depth/, intrinsics.txt) and no '
            'VoteNet-processed sunrgbd_trainval/ folder'
        )
    return sources
