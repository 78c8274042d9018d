"""KITTI 2015 scene flow frames: rectified colour stereo pairs at t=10/11, calibration and GT.

Layout (``data_scene_flow.zip`` with ``data_scene_flow_calib.zip`` merged in) under
``<root>/training`` or ``<root>/testing``: ``image_2/`` (left), ``image_3/`` (right) as
``<id>_10.png`` and ``<id>_11.png``; ``calib_cam_to_cam/<id>.txt``; GT ``disp_occ_0``,
``disp_noc_0``, ``disp_occ_1``, ``disp_noc_1``, ``flow_occ``, ``flow_noc`` and ``obj_map`` as
``<id>_10.png`` (training only, each optional here). Encodings: :mod:`.kitti_png`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from cog_ros.core.camera import PinholeCamera, StereoCamera
from cog_ros.core.datasets.kitti_png import read_kitti_disparity_png, read_kitti_flow_png
from cog_ros.core.errors import DatasetError, InputError

DISPARITY_KEYS = ('disp_occ_0', 'disp_noc_0', 'disp_occ_1', 'disp_noc_1')
FLOW_KEYS = ('flow_occ', 'flow_noc')
GROUND_TRUTH_KEYS = (*DISPARITY_KEYS, *FLOW_KEYS, 'obj_map')
# Rectified projections of the colour cameras, relative to cam 0 as stored by KITTI.
_LEFT_KEY, _RIGHT_KEY = 'P_rect_02', 'P_rect_03'


@dataclass(frozen=True, slots=True, eq=False)
class KittiFrame:
    """One KITTI 2015 scene-flow frame.

    Attributes:
        frame_id: six-digit id, e.g. ``'000002'``.
        left_0, right_0: (H, W, 3) uint8 RGB rectified colour pair at t=10 (cams 2 and 3).
        left_1, right_1: the pair at t=11, or None when the ``_11`` images are missing.
        stereo: rectified pair with the left camera as reference (see read_kitti_frame).
        ground_truth: the present GT maps among GROUND_TRUTH_KEYS, in the left t=10 frame:
            disparities (H, W) float32 px and flows (H, W, 2) float32 (u, v) px, NaN where
            invalid; ``obj_map`` (H, W) uint8 (0 = background).
    """

    frame_id: str
    left_0: np.ndarray
    right_0: np.ndarray
    left_1: np.ndarray | None
    right_1: np.ndarray | None
    stereo: StereoCamera
    ground_truth: dict[str, np.ndarray] = field(default_factory=dict)


def _split_dir(root: Path) -> Path:
    root = Path(root)
    if (root / 'image_2').is_dir():
        return root
    if (root / 'training' / 'image_2').is_dir():
        return root / 'training'
    raise DatasetError(
        f'{root}: expected a KITTI 2015 folder with image_2/ (or training/image_2/)'
    )


def find_kitti_frames(root: Path) -> list[str]:
    """Sorted ids with an ``image_2/<id>_10.png`` or an ``image_3/<id>_10.png``.

    ``root`` is the dataset folder containing ``training/`` or a split folder itself. A frame
    with only one of the two images is listed, so that reading it fails naming the missing
    file (:func:`read_kitti_frame`) instead of the frame being skipped without a word.
    """
    base = _split_dir(root)
    ids = {
        p.name[: -len('_10.png')]
        for d in ('image_2', 'image_3')
        for p in base.glob(f'{d}/*_10.png')
    }
    return sorted(ids)


def read_kitti_calib_cam_to_cam(path: Path) -> dict[str, np.ndarray]:
    """Parse a ``calib_cam_to_cam`` file into ``{key: (n,) float64}``.

    Lines are ``key: v1 v2 ...``; lines whose values are not all numbers (``calib_time``) are
    skipped. Raises DatasetError when the file is missing or neither P_rect_02 nor P_rect_03
    can be found.
    """
    path = Path(path)
    if not path.is_file():
        raise DatasetError(f'{path}: calibration file not found')
    calib: dict[str, np.ndarray] = {}
    for line in path.read_text().splitlines():
        key, sep, rest = line.partition(':')
        if not sep:
            continue
        try:
            calib[key.strip()] = np.array([float(t) for t in rest.split()], dtype=np.float64)
        except ValueError:
            continue
    if _LEFT_KEY not in calib and _RIGHT_KEY not in calib:
        raise DatasetError(
            f'{path}: no {_LEFT_KEY} / {_RIGHT_KEY} lines; is this a calib_cam_to_cam file?'
        )
    return calib


def _projection(calib: dict[str, np.ndarray], key: str, path: Path) -> np.ndarray:
    if key not in calib:
        raise DatasetError(f'{path}: missing key {key} (expected a 3x4 rectified projection)')
    values = calib[key]
    if values.size != 12:
        raise DatasetError(f'{path}: {key} expected 12 numbers (3x4), got {values.size}')
    return values.reshape(3, 4)


def stereo_from_calib(
    calib: dict[str, np.ndarray],
    width_px: int,
    height_px: int,
    *,
    path: Path = Path('calib'),
) -> StereoCamera:
    """The colour pair (cams 2, 3) re-expressed with the left camera as reference.

    KITTI's ``P_rect_0x`` project from rectified cam-0 coordinates, so cam 2 has
    ``p[0, 3] = f * 0.06 m`` and ~mm ``p[1, 3]``, ``p[2, 3]`` offsets. The left camera here gets
    ``p[:, 3] = 0`` and the right ``p[0, 3] = -f * B`` with
    ``B = (P_rect_02[0, 3] - P_rect_03[0, 3]) / f``; the mm-scale Ty/Tz of cams 2/3 relative
    to cam 0 are dropped (they are a shift of the reference origin, not of the pair).
    """
    p_left, p_right = _projection(calib, _LEFT_KEY, path), _projection(calib, _RIGHT_KEY, path)
    k = p_left[:, :3]
    if not np.allclose(p_right[:, :3], k, rtol=1e-6, atol=1e-6):
        raise DatasetError(
            f'{path}: {_LEFT_KEY} and {_RIGHT_KEY} have different intrinsics; not rectified?'
        )
    focal = k[0, 0]
    baseline = (p_left[0, 3] - p_right[0, 3]) / focal
    left = np.hstack([k, np.zeros((3, 1))])
    right = left.copy()
    right[0, 3] = -focal * baseline
    try:
        return StereoCamera(
            left=PinholeCamera(width_px=width_px, height_px=height_px, k=k, p=left),
            right=PinholeCamera(width_px=width_px, height_px=height_px, k=k, p=right),
        )
    except InputError as exc:
        raise DatasetError(f'{path}: {exc}') from exc


def _read_rgb(path: Path) -> np.ndarray:
    if not path.is_file():
        raise DatasetError(f'{path}: file not found')
    bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if bgr is None:
        raise DatasetError(f'{path}: cannot decode as an image')
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def _read_obj_map(path: Path) -> np.ndarray:
    raw = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if raw is None or raw.dtype != np.uint8 or raw.ndim != 2:
        found = 'undecodable' if raw is None else f'{raw.dtype.name} {raw.shape}'
        raise DatasetError(f'{path}: expected a single-channel uint8 PNG, got {found}')
    return raw


def read_instance_map(path: Path, shape: tuple[int, int]) -> np.ndarray:
    """An instance-id PNG (8- or 16-bit, one channel, 0 = no object; KITTI's ``obj_map`` or a
    segmenter's output) of an image of ``shape`` (H, W), as int32."""
    path = Path(path)
    if not path.is_file():
        raise DatasetError(f'{path}: file not found (an instance map per frame is needed)')
    raw = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if raw is None or raw.ndim != 2 or raw.dtype not in (np.uint8, np.uint16):
        found = 'undecodable' if raw is None else f'{raw.dtype.name} {raw.shape}'
        raise DatasetError(f'{path}: expected a single-channel 8- or 16-bit PNG, got {found}')
    if raw.shape != tuple(shape):
        raise DatasetError(
            f'{path}: size {raw.shape[::-1]} differs from the image size {tuple(shape)[::-1]}'
        )
    return raw.astype(np.int32)


def _read_ground_truth(base: Path, frame_id: str, shape: tuple[int, int]) -> dict[str, np.ndarray]:
    readers = {
        **dict.fromkeys(DISPARITY_KEYS, read_kitti_disparity_png),
        **dict.fromkeys(FLOW_KEYS, read_kitti_flow_png),
        'obj_map': _read_obj_map,
    }
    ground_truth = {}
    for key in GROUND_TRUTH_KEYS:
        path = base / key / f'{frame_id}_10.png'
        if not path.is_file():
            continue
        value = readers[key](path)
        if value.shape[:2] != shape:
            raise DatasetError(
                f'{path}: size {value.shape[1::-1]} differs from the image size {shape[::-1]}'
            )
        ground_truth[key] = value
    return ground_truth


def read_kitti_frame(
    root: Path,
    frame_id: str,
    *,
    calib_fallback: Path | None = None,
) -> KittiFrame:
    """Read frame ``frame_id`` (images, calibration, present GT).

    The camera size is that of the images (``S_rect`` can be off by a pixel for some drives).
    When ``calib_cam_to_cam/<id>.txt`` is missing, ``calib_fallback`` (a calib_cam_to_cam file,
    e.g. of the same recording day) is used if given; otherwise DatasetError.
    """
    base = _split_dir(root)
    images = {}
    for name, folder, t in (
        ('left_0', 'image_2', 10),
        ('right_0', 'image_3', 10),
        ('left_1', 'image_2', 11),
        ('right_1', 'image_3', 11),
    ):
        path = base / folder / f'{frame_id}_{t}.png'
        if t == 10 and not path.is_file():
            raise DatasetError(f'{path}: file not found (frame {frame_id} needs both t=10 images)')
        images[name] = _read_rgb(path) if t == 10 or path.is_file() else None
    if (images['left_1'] is None) != (images['right_1'] is None):
        missing = 'image_2' if images['left_1'] is None else 'image_3'
        raise DatasetError(
            f'{base / missing / f"{frame_id}_11.png"}: file not found '
            '(the other t=11 image exists)'
        )
    shape = images['left_0'].shape[:2]
    for name, image in images.items():
        if image is not None and image.shape[:2] != shape:
            raise DatasetError(
                f'{base}: frame {frame_id}: {name} is {image.shape[1::-1]}, '
                f'left_0 is {shape[::-1]}'
            )
    calib_path = base / 'calib_cam_to_cam' / f'{frame_id}.txt'
    if not calib_path.is_file():
        if calib_fallback is None:
            raise DatasetError(
                f'{calib_path}: calibration file not found; pass a calib_cam_to_cam file of '
                'the same recording day as fallback (--calib)'
            )
        calib_path = Path(calib_fallback)
    calib = read_kitti_calib_cam_to_cam(calib_path)
    return KittiFrame(
        frame_id=frame_id,
        stereo=stereo_from_calib(calib, shape[1], shape[0], path=calib_path),
        ground_truth=_read_ground_truth(base, frame_id, shape),
        **images,
    )
