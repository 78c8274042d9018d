"""SUN RGB-D as preprocessed by VoteNet / mmdetection3d (``extract_rgbd_data_v2.m``).

Layout ``sunrgbd_trainval/{image,depth,calib,label,label_v1}/NNNNNN.*``:

* ``depth/NNNNNN.mat``: MATLAB v5, variable ``instance``, float32 (N, 6) upright points
  (x right, y forward, z up, metres; Rtilt already applied) + RGB in [0, 1];
* ``calib/NNNNNN.txt``: line 1 Rtilt, line 2 K, 9 values each, column-major. Rtilt is the
  toolbox matrix (upright = Rtilt @ (x, z, -y)); K uses MATLAB's 1-based pixel grid;
* ``label*/NNNNNN.txt`` (``label`` = v2 boxes, ``label_v1`` = v1 boxes), one object per line:
  ``class xmin ymin w h cx cy cz sx sy sz ox oy``: 2D box (px), 3D centre (upright, m), half
  sizes and a unit orientation vector (ox, oy).

Box convention (from the toolbox's ``readframeSUNRGBD.m``): ``sx`` is the half size along the
polygon's first edge (basis 1), ``sy`` along the second (basis 2), and (ox, oy) points from the
centre to the middle of the first edge, i.e. along ±basis 2. So the first edge, which the raw
reader's ``Cuboid.from_floor_polygon`` uses as the heading axis, points along (ox, oy) rotated by
+90° (exactly so for counter-clockwise polygons, 180° off for clockwise ones, which is the same
box). VoteNet's ``heading = -atan2(oy, ox)`` with half sizes ``(sy, sx, sz)`` describes the same
box in its clockwise-angle convention.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import scipy.io

from cog_ros.core.camera import PinholeCamera
from cog_ros.core.datasets.sunrgbd import SunRgbdFrame, upright_to_optical
from cog_ros.core.errors import DatasetError, InputError
from cog_ros.core.scene3d import Cuboid

LABEL_FOLDERS = {'v1': 'label_v1', 'v2': 'label'}
_LABEL_FIELDS = 13


@dataclass(frozen=True, slots=True, eq=False)
class ProcessedSunRgbdFrame:
    """One VoteNet-preprocessed SUN RGB-D frame.

    Attributes:
        frame_id: six-digit id, e.g. ``'000001'``.
        rgb: (H, W, 3) uint8 RGB.
        points_upright: (N, 3) float32 upright-frame points, metres.
        point_colors: (N, 3) float32 RGB in [0, 1].
        camera: intrinsics K (1-based pixel convention) with the image size.
        r_tilt: (3, 3) toolbox Rtilt (upright = r_tilt @ (x, z, -y)).
        objects: 3D boxes of the chosen label version, upright frame.
    """

    frame_id: str
    rgb: np.ndarray
    points_upright: np.ndarray
    point_colors: np.ndarray
    camera: PinholeCamera
    r_tilt: np.ndarray
    objects: tuple[Cuboid, ...]


def _trainval_dir(root: Path) -> Path:
    root = Path(root)
    if (root / 'sunrgbd_trainval').is_dir():
        root = root / 'sunrgbd_trainval'
    if not (root / 'depth').is_dir():
        raise DatasetError(f'{root / "depth"}: folder not found (expected sunrgbd_trainval/)')
    return root


def find_processed_frames(root: Path) -> list[str]:
    """Sorted ids having ``depth/<id>.mat`` and ``calib/<id>.txt``.

    ``root`` is ``sunrgbd_trainval/`` or the folder containing it.
    """
    base = _trainval_dir(root)
    return sorted(
        p.stem for p in base.glob('depth/*.mat') if (base / 'calib' / f'{p.stem}.txt').is_file()
    )


def _read_points(path: Path) -> np.ndarray:
    if not path.is_file():
        raise DatasetError(f'{path}: file not found')
    try:
        content = scipy.io.loadmat(str(path), variable_names=['instance'])
    except NotImplementedError as exc:  # v7.3 files are HDF5
        raise DatasetError(f'{path}: MATLAB v7.3 (HDF5) files are not supported') from exc
    except (ValueError, TypeError, OSError, scipy.io.matlab.MatReadError) as exc:
        raise DatasetError(f'{path}: not a readable MATLAB v5 file ({exc})') from exc
    if 'instance' not in content:
        raise DatasetError(f'{path}: expected a variable "instance"')
    instance = np.asarray(content['instance'])
    if instance.ndim != 2 or instance.shape[1] != 6:
        raise DatasetError(f'{path}: "instance" expected shape (N, 6), got {instance.shape}')
    return instance.astype(np.float32, copy=False)


def read_votenet_calib(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """``calib/NNNNNN.txt``: (3, 3) Rtilt and (3, 3) K (1-based pixel grid), both stored as 9
    column-major values on one line each.

    Raises:
        DatasetError: missing file, not 2 lines of 9 numbers, or line 1 not a rotation.
    """
    if not path.is_file():
        raise DatasetError(f'{path}: file not found')
    lines = [line for line in path.read_text().splitlines() if line.strip()]
    try:
        rows = [np.array([float(t) for t in line.split()]) for line in lines]
    except ValueError as exc:
        raise DatasetError(f'{path}: expected numbers ({exc})') from exc
    if len(rows) != 2 or any(r.size != 9 for r in rows):
        raise DatasetError(
            f'{path}: expected 2 lines of 9 numbers (Rtilt, K column-major), got '
            f'{[r.size for r in rows]}'
        )
    r_tilt, k = (r.reshape(3, 3, order='F') for r in rows)
    if np.abs(r_tilt @ r_tilt.T - np.eye(3)).max() > 1e-3:
        raise DatasetError(f'{path}: line 1 is not a rotation matrix: {r_tilt.tolist()}')
    return r_tilt, k


def cuboid_from_votenet(
    category: str,
    center_m: np.ndarray | Sequence[float],
    half_size_m: np.ndarray | Sequence[float],
    heading_rad: float,
) -> Cuboid:
    """A box in VoteNet's convention as a :class:`Cuboid` (the raw reader's convention).

    VoteNet (``sunrgbd_utils.my_compute_box_3d``): corners = ``rotz(-heading) @ (±l, ±w, ±h) +
    centre`` with ``half_size_m = (l, w, h)``, i.e. half size l along the direction at angle
    ``-heading`` and w perpendicular to it. For a toolbox box ``l, w, h = sy, sx, sz`` and
    ``heading = -atan2(oy, ox)``. The same box as a ``Cuboid``: heading axis at ``pi/2 - heading``
    (the annotation polygon's first edge) with size ``2 (w, l, h)``, as the raw reader gives it.

    Raises:
        InputError: not 3 half sizes, a non-finite value or a non-positive size.
    """
    half = np.asarray(half_size_m, dtype=np.float64).reshape(-1)
    if half.size != 3:
        raise InputError(f'half_size_m: expected 3 values (l, w, h), got {half.size}')
    half_l, half_w, half_h = half
    if not math.isfinite(heading_rad):
        raise InputError(f'heading_rad: expected a finite angle, got {heading_rad}')
    yaw = math.pi / 2 - float(heading_rad)
    return Cuboid(
        category=category,
        center_m=center_m,
        size_m=2 * np.array([half_w, half_l, half_h]),
        yaw_rad=math.atan2(math.sin(yaw), math.cos(yaw)),
    )


def _parse_label_line(line: str, path: Path, number: int) -> Cuboid:
    tokens = line.split()
    if len(tokens) != _LABEL_FIELDS:
        raise DatasetError(
            f'{path}:{number}: expected {_LABEL_FIELDS} fields '
            f'(class xmin ymin w h cx cy cz sx sy sz ox oy), got {len(tokens)}'
        )
    try:
        values = np.array([float(t) for t in tokens[1:]])
    except ValueError as exc:
        raise DatasetError(f'{path}:{number}: expected numbers after the class ({exc})') from exc
    center, (sx, sy, sz), (ox, oy) = values[4:7], values[7:10], values[10:12]
    if math.hypot(ox, oy) == 0:
        raise DatasetError(f'{path}:{number}: orientation vector (ox, oy) is zero')
    try:
        return cuboid_from_votenet(tokens[0], center, (sy, sx, sz), -math.atan2(oy, ox))
    except InputError as exc:
        raise DatasetError(f'{path}:{number}: {exc}') from exc


def read_processed_labels(path: Path) -> tuple[Cuboid, ...]:
    """Parse one ``label*/NNNNNN.txt`` file into upright-frame cuboids."""
    path = Path(path)
    if not path.is_file():
        raise DatasetError(f'{path}: file not found')
    return tuple(
        _parse_label_line(line, path, number)
        for number, line in enumerate(path.read_text().splitlines(), start=1)
        if line.strip()
    )


def read_processed_frame(
    root: Path,
    frame_id: str,
    *,
    labels: str = 'v1',
) -> ProcessedSunRgbdFrame:
    """Read frame ``frame_id``; ``labels`` picks ``label_v1/`` ('v1') or ``label/`` ('v2')."""
    if labels not in LABEL_FOLDERS:
        raise InputError(f"labels: expected 'v1' or 'v2', got {labels!r}")
    base = _trainval_dir(root)
    image_path = base / 'image' / f'{frame_id}.jpg'
    if not image_path.is_file():
        raise DatasetError(f'{image_path}: file not found')
    bgr = cv2.imread(str(image_path), cv2.IMREAD_COLOR)
    if bgr is None:
        raise DatasetError(f'{image_path}: cannot decode as an image')
    calib_path = base / 'calib' / f'{frame_id}.txt'
    r_tilt, k = read_votenet_calib(calib_path)
    try:
        camera = PinholeCamera.from_intrinsics(k, bgr.shape[1], bgr.shape[0])
    except InputError as exc:
        raise DatasetError(f'{calib_path}: {exc}') from exc
    instance = _read_points(base / 'depth' / f'{frame_id}.mat')
    return ProcessedSunRgbdFrame(
        frame_id=frame_id,
        rgb=cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB),
        points_upright=np.ascontiguousarray(instance[:, :3]),
        point_colors=np.ascontiguousarray(instance[:, 3:]),
        camera=camera,
        r_tilt=r_tilt,
        objects=read_processed_labels(base / LABEL_FOLDERS[labels] / f'{frame_id}.txt'),
    )


def processed_to_sunrgbd_frame(frame: ProcessedSunRgbdFrame) -> SunRgbdFrame:
    """The raw-layout frame whose depth image back-projects to these points (toolbox rules).

    Each upright point goes back to the optical frame (``upright_to_optical``) and into the pixel
    it came from (K is 1-based); where several land in one pixel the nearest wins. Pixels no point
    maps to are missing depth (0), as in a raw frame. The 8 m clamp of the extraction cannot be
    undone, so clamped far points come back at 8 m.
    """
    camera = frame.camera
    optical = upright_to_optical(frame.points_upright.astype(np.float64), frame.r_tilt)
    z = optical[:, 2]
    with np.errstate(divide='ignore', invalid='ignore'):
        u = np.rint(camera.fx * optical[:, 0] / z + camera.cx - 1).astype(np.int64)
        v = np.rint(camera.fy * optical[:, 1] / z + camera.cy - 1).astype(np.int64)
    keep = (z > 0) & (u >= 0) & (u < camera.width_px) & (v >= 0) & (v < camera.height_px)
    depth_mm = np.zeros((camera.height_px, camera.width_px), dtype=np.uint16)
    order = np.argsort(-z[keep])  # far first, so the nearest point of a pixel is written last
    depth_mm[v[keep][order], u[keep][order]] = np.clip(
        np.rint(z[keep][order] * 1000.0), 1, np.iinfo(np.uint16).max
    ).astype(np.uint16)
    return SunRgbdFrame(
        name=f'processed/{frame.frame_id}',
        sensor='kv2' if camera.width_px == 730 else 'unknown',
        rgb=frame.rgb,
        depth_mm=depth_mm,
        camera=camera,
        r_tilt=frame.r_tilt,
        scene='',
        objects=frame.objects,
        layout=None,
    )
