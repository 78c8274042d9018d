"""Every SUN RGB-D frame under a folder by name: raw layout, VoteNet-processed, VoteNet RGB-D."""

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
from cog_ros.core.datasets.sunrgbd_votenet_rgbd import (
    find_votenet_rgbd_folders,
    find_votenet_rgbd_frames,
    read_votenet_rgbd_frame,
)
from cog_ros.core.errors import DatasetError


def _read_processed(trainval: Path, frame_id: str) -> SunRgbdFrame:
    return processed_to_sunrgbd_frame(read_processed_frame(trainval, frame_id))


def _relative_name(folder: Path, root: Path) -> str:
    return folder.relative_to(root).as_posix() if folder != root else folder.name


def sunrgbd_frame_sources(root: Path) -> dict[str, Callable[[], SunRgbdFrame]]:
    """``{name: loader}`` for every SUN RGB-D frame under ``root``, in this order:

    * raw frame folders (name = the folder's path relative to ``root``);
    * the frames of every ``sunrgbd_trainval/`` folder (name = ``<its path>/<id>``; their points
      become depth images, see ``processed_to_sunrgbd_frame``);
    * the frames of every ``votenet_rgbd``-layout folder (image/, depth/*.png, calib/; name =
      ``<its path>/<id>``, e.g. ``votenet_rgbd/000001``; raw depth, see
      ``read_votenet_rgbd_frame``).

    A folder that is ``root`` itself is named by its own name. Names are unique.

    Raises:
        DatasetError: no frame of any kind under ``root``, or two frames with one name.
    """
    root = Path(root)
    sources: dict[str, Callable[[], SunRgbdFrame]] = {}

    def add(name: str, loader: Callable[[], SunRgbdFrame]) -> None:
        if name in sources:
            raise DatasetError(f'{root}: two SUN RGB-D frames are both named {name!r}')
        sources[name] = loader

    for folder in find_sunrgbd_frames(root):
        add(_relative_name(folder, root), partial(read_sunrgbd_frame, folder))
    for trainval in sorted(p for p in root.rglob('sunrgbd_trainval') if p.is_dir()):
        prefix = trainval.relative_to(root).as_posix()
        for frame_id in find_processed_frames(trainval):
            add(f'{prefix}/{frame_id}', partial(_read_processed, trainval, frame_id))
    for folder in find_votenet_rgbd_folders(root):
        prefix = _relative_name(folder, root)
        for frame_id in find_votenet_rgbd_frames(folder):
            add(f'{prefix}/{frame_id}', partial(read_votenet_rgbd_frame, folder, frame_id))
    if not sources:
        raise DatasetError(
            f'{root}: no SUN RGB-D frame folder (image/, depth/, intrinsics.txt), no '
            'VoteNet-processed sunrgbd_trainval/ folder and no votenet_rgbd folder (image/, '
            'depth/*.png, calib/)'
        )
    return sources
