"""SUN RGB-D frames of the VoteNet / mmdetection3d index as RGB-D images (``votenet_rgbd/``).

Layout of a folder (``../shared/data/sunrgbd/votenet_rgbd/PROVENANCE.md``), ``NNNNNN`` the
six-digit ``sunrgbd_trainval`` index:

* ``image/NNNNNN.jpg``: colour, 8-bit;
* ``depth/NNNNNN.png``: raw sensor depth, uint16 in the SUN RGB-D bit-rotated encoding
  (:func:`~cog_ros.core.datasets.sunrgbd.decode_sunrgbd_depth`), 0 = missing;
  ``depth_bfx/NNNNNN.png``: the toolbox's hole-filled depth, same encoding;
* ``calib/NNNNNN.txt``: Rtilt and K as in ``sunrgbd_trainval/calib``
  (:func:`~cog_ros.core.datasets.sunrgbd_processed.read_votenet_calib`; K 1-based);
* ``votenet_v1/NNNNNN_bbox.npy`` (optional): float (K, 8) boxes ``cx cy cz l w h heading class``
  in VoteNet's v1 convention
  (:func:`~cog_ros.core.datasets.sunrgbd_processed.cuboid_from_votenet`), class ids indexing
  :data:`VOTENET_V1_CLASSES`. A frame without the file reads with
  ``objects=()``; only VoteNet's 10 classes are annotated, so other furniture is unlabelled.
* ``votenet_v1/NNNNNN_pc.npz``: VoteNet's 50k-point sample of the same frame (not read here).

The source stored the Asus Xtion frames (:data:`XTION_FRAME_IDS`) stretched from 640x480 to
730x530 while their K is for 640x480; the reader rescales K to the stored image size
(:func:`~cog_ros.core.datasets.sunrgbd.resized_camera`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from cog_ros.core.camera import PinholeCamera
from cog_ros.core.datasets.sunrgbd import SunRgbdFrame, read_rgbd_images, resized_camera
from cog_ros.core.datasets.sunrgbd_processed import cuboid_from_votenet, read_votenet_calib
from cog_ros.core.errors import DatasetError, InputError
from cog_ros.core.metrics.sunrgbd import SUNRGBD_10_CLASSES
from cog_ros.core.scene3d import Cuboid

# VoteNet's v1 class ids (sunrgbd_utils.type2class): 0 bed ... 9 bathtub.
VOTENET_V1_CLASSES: tuple[str, ...] = SUNRGBD_10_CLASSES
# PROVENANCE.md: the sensor of each frame; the Xtion frames' K is for XTION_CALIB_SIZE_PX.
KV2_FRAME_IDS = frozenset(f'{i:06d}' for i in (*range(1, 8), *range(11, 16)))
XTION_FRAME_IDS = frozenset(f'{i:06d}' for i in range(2839, 2854))
XTION_CALIB_SIZE_PX = (640, 480)
_BOX_FIELDS = 8
_FOLDERS = ('image', 'depth', 'calib')


def is_votenet_rgbd_folder(path: Path) -> bool:
    """Whether ``path`` holds ``image/``, ``calib/`` and PNG depth maps in ``depth/`` (the
    ``.mat`` point files of ``sunrgbd_trainval/depth`` do not count)."""
    path = Path(path)
    return (
        all((path / name).is_dir() for name in _FOLDERS)
        and next((path / 'depth').glob('*.png'), None) is not None
    )


def find_votenet_rgbd_folders(root: Path) -> list[Path]:
    """Sorted ``votenet_rgbd``-layout folders at or under ``root``."""
    root = Path(root)
    found = {p.parent for p in root.rglob('calib') if is_votenet_rgbd_folder(p.parent)}
    return sorted(found)


def find_votenet_rgbd_frames(folder: Path) -> list[str]:
    """Sorted frame ids with a file in ``image/``, ``depth/`` or ``calib/``.

    A frame missing one of its files is listed, and reading it raises a DatasetError naming
    the file, rather than being skipped.
    """
    folder = Path(folder)
    if not is_votenet_rgbd_folder(folder):
        raise DatasetError(f'{folder}: expected image/, depth/*.png and calib/ (votenet_rgbd)')
    patterns = {'image': '*.jpg', 'depth': '*.png', 'calib': '*.txt'}
    return sorted({p.stem for name, glob in patterns.items() for p in (folder / name).glob(glob)})


def read_votenet_boxes(path: Path) -> tuple[Cuboid, ...]:
    """Upright-frame cuboids of one ``NNNNNN_bbox.npy`` (VoteNet v1 boxes with class ids).

    Raises:
        DatasetError: unreadable file, not a (K, 8) numeric array, a class id that is not one
            of the 10 v1 classes, or an invalid box; the message names the file (and box).
    """
    path = Path(path)
    if not path.is_file():
        raise DatasetError(f'{path}: file not found')
    try:
        boxes = np.load(path, allow_pickle=False)
    except (OSError, ValueError, EOFError) as exc:
        raise DatasetError(f'{path}: not a readable .npy array ({exc})') from exc
    if not isinstance(boxes, np.ndarray) or not np.issubdtype(boxes.dtype, np.number):
        raise DatasetError(f'{path}: expected a numeric (K, {_BOX_FIELDS}) .npy array')
    if boxes.size == 0:
        return ()
    if boxes.ndim != 2 or boxes.shape[1] != _BOX_FIELDS:
        raise DatasetError(
            f'{path}: expected shape (K, {_BOX_FIELDS}) '
            f'(cx cy cz l w h heading class), got {boxes.shape}'
        )
    cuboids = []
    for index, row in enumerate(boxes.astype(np.float64)):
        class_id = row[7]
        if not (class_id == np.round(class_id) and 0 <= class_id < len(VOTENET_V1_CLASSES)):
            raise DatasetError(
                f'{path}: box {index}: expected a class id 0..{len(VOTENET_V1_CLASSES) - 1}, '
                f'got {class_id}'
            )
        try:
            cuboids.append(
                cuboid_from_votenet(
                    VOTENET_V1_CLASSES[int(class_id)], row[:3], row[3:6], float(row[6])
                )
            )
        except InputError as exc:
            raise DatasetError(f'{path}: box {index}: {exc}') from exc
    return tuple(cuboids)


def _sensor(frame_id: str) -> str:
    if frame_id in XTION_FRAME_IDS:
        return 'xtion'
    return 'kv2' if frame_id in KV2_FRAME_IDS else 'unknown'


def read_votenet_rgbd_frame(folder: Path, frame_id: str, *, depth: str = 'raw') -> SunRgbdFrame:
    """Read frame ``frame_id`` of a ``votenet_rgbd`` folder.

    Args:
        folder: the folder holding ``image/``, ``depth/``, ``calib/`` (and ``votenet_v1/``).
        frame_id: six-digit index, e.g. ``'000001'``.
        depth: ``'raw'`` (``depth/``, sensor depth with holes) or ``'bfx'`` (``depth_bfx/``).

    Returns:
        The frame named ``<folder name>/<frame_id>``; K 1-based, rescaled to the stored image
        size for the Xtion frames; ``objects`` from ``votenet_v1/<id>_bbox.npy`` or ``()``.

    Raises:
        InputError: ``depth`` is neither 'raw' nor 'bfx'.
        DatasetError: a missing or malformed file (named in the message).
    """
    if depth not in ('raw', 'bfx'):
        raise InputError(f"depth: expected 'raw' or 'bfx', got {depth!r}")
    folder = Path(folder)
    rgb, depth_mm = read_rgbd_images(
        folder / 'image' / f'{frame_id}.jpg',
        folder / ('depth' if depth == 'raw' else 'depth_bfx') / f'{frame_id}.png',
    )
    calib_path = folder / 'calib' / f'{frame_id}.txt'
    r_tilt, k = read_votenet_calib(calib_path)
    height, width = depth_mm.shape
    calib_size = XTION_CALIB_SIZE_PX if frame_id in XTION_FRAME_IDS else (width, height)
    try:
        camera = resized_camera(PinholeCamera.from_intrinsics(k, *calib_size), width, height)
    except InputError as exc:
        raise DatasetError(f'{calib_path}: {exc}') from exc
    boxes_path = folder / 'votenet_v1' / f'{frame_id}_bbox.npy'
    return SunRgbdFrame(
        name=f'{folder.name}/{frame_id}',
        sensor=_sensor(frame_id),
        rgb=rgb,
        depth_mm=depth_mm,
        camera=camera,
        r_tilt=r_tilt,
        objects=read_votenet_boxes(boxes_path) if boxes_path.is_file() else (),
        annotated=boxes_path.is_file(),
    )
