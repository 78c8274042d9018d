"""SUN RGB-D raw frames in the official per-frame layout: reader, writer and toolbox geometry.

A frame folder ``SUNRGBD/<sensor>/<subset>/<frame>/`` holds ``image/*.jpg``, ``depth/*.png``
(optionally ``depth_bfx/*.png``), ``intrinsics.txt``, ``extrinsics/*.txt``, ``scene.txt`` and,
when annotated, ``annotation3Dfinal/index.json`` and ``annotation3Dlayout/index.json``.

Conventions of the SUN RGB-D toolbox (``readframeSUNRGBD.m``, ``read3dPoints.m``):

* depth PNG: uint16 rotated left by 3 bits; ``depth_mm = (d >> 3) | (d << 13)``, 0 = missing.
* ``extrinsics/*.txt`` is ``[E | 0]`` with E a tilt rotation of optical coordinates (y down).
  The toolbox converts it to ``Rtilt = T E Tᵀ``, ``T = [[1,0,0],[0,0,1],[0,-1,0]]``, which maps
  ``(x, z, -y)`` to the upright frame (x right, y forward, z up). ``SunRgbdFrame.r_tilt`` is that
  converted matrix, the same one VoteNet's ``calib/*.txt`` files store.
* ``intrinsics.txt`` K is used with MATLAB's 1-based pixel grid (first pixel centre at u = 1);
  a 0-based (ROS) consumer would subtract 1 from cx and cy.
* annotation coordinates (X, Y, Z) are gravity-aligned with Y down: upright = (X, Z, -Y), so a
  box polygon (X, Z) is the floor-plane (x, y) and its height range is ``[-Ymax, -Ymin]``.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import cv2
import numpy as np

from cog_ros.core.camera import PinholeCamera
from cog_ros.core.errors import DatasetError, InputError, check_dtype, check_shape
from cog_ros.core.gravity import LEVEL_FROM_OPTICAL
from cog_ros.core.scene3d import Cuboid, RoomLayout

SENSORS = ('kv1', 'kv2', 'realsense', 'xtion')
TOOLBOX_MAX_DEPTH_M = 8.0
# (x, y, z) optical -> (x, z, -y), the toolbox's pre-tilt camera frame.
_T = LEVEL_FROM_OPTICAL
# readframeSUNRGBD.m drops these "objects".
_SKIPPED_CATEGORIES = frozenset({'wall', 'floor', 'ceiling'})
_ROTATION_TOL = 1e-3


@dataclass(frozen=True, slots=True, eq=False)
class SunRgbdFrame:
    """One SUN RGB-D frame.

    Attributes:
        name: id such as ``'kv1/b3dodata/img_0063'`` (from the sensor folder on), else the
            folder name.
        sensor: ``kv1``, ``kv2``, ``realsense``, ``xtion`` or ``'unknown'``.
        rgb: (H, W, 3) uint8 RGB.
        depth_mm: (H, W) uint16 decoded depth in millimetres, 0 = missing.
        camera: intrinsics K (toolbox 1-based pixel convention), size W x H.
        r_tilt: (3, 3) toolbox Rtilt: upright = r_tilt @ (x, z, -y) of optical (x, y, z).
        scene: scene label (``office``); empty when ``scene.txt`` is absent.
        objects: 3D boxes of ``annotation3Dfinal`` in the upright frame.
        layout: room of ``annotation3Dlayout`` (upright frame) or None.
        annotated: whether the frame has a 3D box annotation at all (False: ``objects`` is
            empty because nothing was annotated, not because the scene is empty).
    """

    name: str
    sensor: str
    rgb: np.ndarray
    depth_mm: np.ndarray
    camera: PinholeCamera
    r_tilt: np.ndarray
    scene: str = ''
    objects: tuple[Cuboid, ...] = ()
    layout: RoomLayout | None = None
    annotated: bool = True

    def __post_init__(self) -> None:
        h, w = self.camera.height_px, self.camera.width_px
        check_shape('rgb', self.rgb, (h, w, 3))
        check_dtype('rgb', self.rgb, [np.uint8])
        check_shape('depth_mm', self.depth_mm, (h, w))
        check_dtype('depth_mm', self.depth_mm, [np.uint16])
        r_tilt = np.array(self.r_tilt, dtype=np.float64)
        check_shape('r_tilt', r_tilt, (3, 3))
        if np.abs(r_tilt @ r_tilt.T - np.eye(3)).max() > _ROTATION_TOL:
            raise InputError(f'r_tilt: expected a rotation matrix, got {r_tilt.tolist()}')
        r_tilt.setflags(write=False)
        object.__setattr__(self, 'r_tilt', r_tilt)
        object.__setattr__(self, 'objects', tuple(self.objects))


class UprightPoints(NamedTuple):
    """Depth pixels back-projected to the upright frame.

    Attributes:
        points_m: (N, 3) float64 upright-frame points.
        pixel_index: (N,) int64 row-major index of each point's pixel (``v * W + u``).
    """

    points_m: np.ndarray
    pixel_index: np.ndarray


def decode_sunrgbd_depth(raw: np.ndarray) -> np.ndarray:
    """Stored uint16 PNG values -> depth in millimetres (16-bit rotate right by 3)."""
    check_dtype('raw', raw, [np.uint16])
    return (raw >> 3) | (raw << 13)


def encode_sunrgbd_depth(depth_mm: np.ndarray) -> np.ndarray:
    """Depth in millimetres -> the uint16 values SUN RGB-D stores (exact inverse of decode)."""
    check_dtype('depth_mm', depth_mm, [np.uint16])
    return (depth_mm << 3) | (depth_mm >> 13)


def optical_to_upright(points: np.ndarray, r_tilt: np.ndarray) -> np.ndarray:
    """(N, 3) optical-frame points -> (N, 3) upright points, ``r_tilt @ (x, z, -y)``."""
    points = np.asarray(points, dtype=np.float64)
    check_shape('points', points, (None, 3))
    return points @ _T.T @ np.asarray(r_tilt).T


def r_world_camera_from_r_tilt(r_tilt: np.ndarray) -> np.ndarray:
    """(3, 3) optical camera frame -> upright (z-up) frame of a SUN RGB-D frame: ``r_tilt @ T``."""
    return np.asarray(r_tilt, dtype=np.float64) @ _T


def upright_to_optical(points: np.ndarray, r_tilt: np.ndarray) -> np.ndarray:
    """(N, 3) upright points -> (N, 3) optical-frame points (inverse of optical_to_upright)."""
    points = np.asarray(points, dtype=np.float64)
    check_shape('points', points, (None, 3))
    return points @ np.asarray(r_tilt) @ _T


def gravity_from_r_tilt(r_tilt: np.ndarray) -> np.ndarray:
    """(3,) unit gravity direction ("down", upright -z) expressed in the optical frame.

    An accelerometer at rest reads the opposite: ``+9.81 * -gravity``.
    """
    down = upright_to_optical(np.array([[0.0, 0.0, -1.0]]), r_tilt)[0]
    return down / np.linalg.norm(down)


def depth_mm_to_upright_points(
    depth_mm: np.ndarray,
    camera: PinholeCamera,
    r_tilt: np.ndarray,
    *,
    max_depth_m: float | None = TOOLBOX_MAX_DEPTH_M,
    first_pixel_index: int = 1,
) -> UprightPoints:
    """Back-project valid depth pixels like the toolbox's ``read3dPoints``.

    ``x = (u - cx) z / fx``, ``y = (v - cy) z / fy`` on a pixel grid starting at
    ``first_pixel_index`` (1 = MATLAB, what the annotations and VoteNet point clouds use), then
    ``P = r_tilt @ (x, z, -y)``. Depths beyond ``max_depth_m`` are clamped to it (toolbox
    behaviour); None disables the clamp. Missing pixels (0) give no point.
    """
    check_shape('depth_mm', depth_mm, (camera.height_px, camera.width_px))
    check_dtype('depth_mm', depth_mm, [np.uint16])
    index = np.flatnonzero(depth_mm.reshape(-1) > 0)
    v, u = np.divmod(index, camera.width_px)
    z = depth_mm.reshape(-1)[index].astype(np.float64) / 1000.0
    if max_depth_m is not None:
        z = np.minimum(z, max_depth_m)
    x = (u + first_pixel_index - camera.cx) * z / camera.fx
    y = (v + first_pixel_index - camera.cy) * z / camera.fy
    points = optical_to_upright(np.column_stack([x, y, z]), r_tilt)
    return UprightPoints(points_m=points, pixel_index=index.astype(np.int64))


def read_rgbd_images(rgb_path: Path, depth_path: Path) -> tuple[np.ndarray, np.ndarray]:
    """A colour image and its registered SUN RGB-D depth PNG.

    Returns:
        (H, W, 3) uint8 RGB and (H, W) uint16 depth in millimetres (0 = missing), decoded from
        the bit-rotated PNG (:func:`decode_sunrgbd_depth`).

    Raises:
        DatasetError: a file is missing or undecodable, the depth is not single-channel uint16,
            or the two sizes differ.
    """
    for path in (rgb_path, depth_path):
        if not Path(path).is_file():
            raise DatasetError(f'{path}: file not found')
    bgr = cv2.imread(str(rgb_path), cv2.IMREAD_COLOR)
    if bgr is None:
        raise DatasetError(f'{rgb_path}: cannot decode as an image')
    raw = cv2.imread(str(depth_path), cv2.IMREAD_UNCHANGED)
    if raw is None or raw.dtype != np.uint16 or raw.ndim != 2:
        found = 'undecodable' if raw is None else f'{raw.dtype.name} {raw.shape}'
        raise DatasetError(f'{depth_path}: expected a single-channel uint16 PNG, got {found}')
    if raw.shape != bgr.shape[:2]:
        raise DatasetError(
            f'{depth_path}: depth size {raw.shape[::-1]} differs from image size '
            f'{bgr.shape[1::-1]} of {rgb_path}'
        )
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), decode_sunrgbd_depth(raw)


def _is_frame_folder(path: Path) -> bool:
    return (
        (path / 'image').is_dir()
        and (path / 'depth').is_dir()
        and (path / 'intrinsics.txt').is_file()
    )


def find_sunrgbd_frames(root: Path) -> list[Path]:
    """Sorted frame folders under root (each holds ``image/``, ``depth/``, ``intrinsics.txt``)."""
    root = Path(root)
    if not root.is_dir():
        raise DatasetError(f'{root}: SUN RGB-D root folder not found')
    found = []
    for dirpath, dirnames, _ in os.walk(root):
        dirnames.sort()
        if _is_frame_folder(Path(dirpath)):
            found.append(Path(dirpath))
            dirnames.clear()  # frame folders do not nest
    return sorted(found)


def _name_and_sensor(folder: Path) -> tuple[str, str]:
    parts = folder.absolute().parts
    for i in range(len(parts) - 2, -1, -1):
        if parts[i] in SENSORS:
            return '/'.join(parts[i:]), parts[i]
    return folder.name, 'unknown'


def _sorted_files(folder: Path, pattern: str) -> list[Path]:
    if not folder.is_dir():
        raise DatasetError(f'{folder}: folder not found')
    files = sorted(folder.glob(pattern))
    if not files:
        raise DatasetError(f'{folder}: no {pattern} file')
    return files


def _read_numbers(path: Path, what: str) -> np.ndarray:
    if not path.is_file():
        raise DatasetError(f'{path}: file not found (expected {what})')
    tokens = path.read_text().split()
    try:
        return np.array([float(t) for t in tokens], dtype=np.float64)
    except ValueError as exc:
        raise DatasetError(f'{path}: expected {what}, found non-numeric text ({exc})') from exc


def _read_rotation(path: Path) -> np.ndarray:
    values = _read_numbers(path, 'a 3x4 [Rtilt | 0] matrix')
    if values.size not in (9, 12):
        raise DatasetError(f'{path}: expected 12 numbers (3x4 [Rtilt | 0]), got {values.size}')
    e = values.reshape(3, -1)[:, :3]
    if np.abs(e @ e.T - np.eye(3)).max() > _ROTATION_TOL:
        raise DatasetError(f'{path}: expected a rotation matrix, got {e.tolist()}')
    return _T @ e @ _T.T


def _read_json(path: Path) -> dict[str, Any]:
    try:
        doc = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise DatasetError(f'{path}: malformed JSON ({exc.msg} at line {exc.lineno})') from exc
    if not isinstance(doc, dict) or not isinstance(doc.get('objects'), list):
        raise DatasetError(f'{path}: expected a JSON object with an "objects" list')
    return doc


def _polygon(obj: dict[str, Any], path: Path, index: int) -> tuple[np.ndarray, float, float]:
    try:
        poly = obj['polygon'][0]
        xy = np.column_stack(
            [np.asarray(poly['X'], dtype=np.float64), np.asarray(poly['Z'], dtype=np.float64)]
        )
        y_min, y_max = float(poly['Ymin']), float(poly['Ymax'])
    except (KeyError, IndexError, TypeError, ValueError) as exc:
        raise DatasetError(
            f'{path}: object {index}: expected polygon[0] with equal-length X, Z lists and '
            f'numbers Ymin, Ymax ({type(exc).__name__}: {exc})'
        ) from exc
    return xy, y_min, y_max


def _category(name: object) -> str:
    # "chair:office chair" -> "chair", as readframeSUNRGBD.m splits class and label names.
    return str(name).split(':', 1)[0].rstrip(' _').strip()


def _parse_objects(doc: dict[str, Any], path: Path) -> tuple[Cuboid, ...]:
    cuboids = []
    for index, obj in enumerate(doc['objects']):
        if not isinstance(obj, dict) or not obj.get('polygon'):
            continue
        category = _category(obj.get('name', ''))
        if category in _SKIPPED_CATEGORIES:
            continue
        xy, y_min, y_max = _polygon(obj, path, index)
        if xy.shape != (4, 2):
            raise DatasetError(
                f'{path}: object {index} ({category}): expected 4 box corners, got {len(xy)}'
            )
        try:
            cuboids.append(Cuboid.from_floor_polygon(category, xy, -y_max, -y_min))
        except InputError as exc:
            raise DatasetError(f'{path}: object {index} ({category}): {exc}') from exc
    return tuple(cuboids)


def _parse_layout(doc: dict[str, Any], path: Path) -> RoomLayout | None:
    candidates = [
        (i, o) for i, o in enumerate(doc['objects']) if isinstance(o, dict) and o.get('polygon')
    ]
    rooms = [(i, o) for i, o in candidates if _category(o.get('name', '')) == 'room']
    chosen = rooms or candidates
    if not chosen:
        return None
    index, obj = chosen[0]
    xy, y_min, y_max = _polygon(obj, path, index)
    try:
        return RoomLayout(floor_polygon_xy_m=xy, floor_z_m=-y_max, ceiling_z_m=-y_min)
    except InputError as exc:
        raise DatasetError(f'{path}: room object {index}: {exc}') from exc


def _extrinsics_path(folder: Path, docs: list[dict[str, Any] | None]) -> Path:
    named = [d.get('extrinsics') for d in docs if d is not None]
    for name in named:
        if isinstance(name, str) and (folder / name).is_file():
            return folder / name
    return _sorted_files(folder, '*.txt')[-1]


def read_sunrgbd_frame(folder: Path, *, depth: str = 'raw') -> SunRgbdFrame:
    """Read one frame folder; ``depth='bfx'`` takes the hole-filled ``depth_bfx/`` map."""
    if depth not in ('raw', 'bfx'):
        raise InputError(f"depth: expected 'raw' or 'bfx', got {depth!r}")
    folder = Path(folder)
    rgb_path = _sorted_files(folder / 'image', '*.jpg')[0]
    depth_path = _sorted_files(folder / ('depth' if depth == 'raw' else 'depth_bfx'), '*.png')[0]
    k_path = folder / 'intrinsics.txt'
    k = _read_numbers(k_path, 'a 3x3 intrinsic matrix K')
    if k.size != 9:
        raise DatasetError(f'{k_path}: expected 9 numbers (3x3 K), got {k.size}')
    rgb, depth_mm = read_rgbd_images(rgb_path, depth_path)
    try:
        camera = PinholeCamera.from_intrinsics(k.reshape(3, 3), rgb.shape[1], rgb.shape[0])
    except InputError as exc:
        raise DatasetError(f'{k_path}: {exc}') from exc
    boxes_path = folder / 'annotation3Dfinal' / 'index.json'
    layout_path = folder / 'annotation3Dlayout' / 'index.json'
    boxes_doc = _read_json(boxes_path) if boxes_path.is_file() else None
    layout_doc = _read_json(layout_path) if layout_path.is_file() else None
    r_tilt = _read_rotation(_extrinsics_path(folder / 'extrinsics', [boxes_doc, layout_doc]))
    scene_path = folder / 'scene.txt'
    name, sensor = _name_and_sensor(folder)
    return SunRgbdFrame(
        name=name,
        sensor=sensor,
        rgb=rgb,
        depth_mm=depth_mm,
        camera=camera,
        r_tilt=r_tilt,
        scene=scene_path.read_text().strip() if scene_path.is_file() else '',
        objects=_parse_objects(boxes_doc, boxes_path) if boxes_doc is not None else (),
        annotated=boxes_doc is not None,
        layout=_parse_layout(layout_doc, layout_path) if layout_doc is not None else None,
    )


def _box_polygon(cuboid: Cuboid) -> dict[str, Any]:
    # Corner order makes edge 0->1 the heading axis, so from_floor_polygon gives back the yaw.
    (hx, hy), (ax, ay) = cuboid.size_m[:2] / 2, cuboid.axes_xy()
    signs = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], dtype=np.float64)
    corners = cuboid.center_m[:2] + signs[:, :1] * hx * ax + signs[:, 1:] * hy * ay
    return {
        'Ymin': -cuboid.z_max_m,
        'Ymax': -cuboid.z_min_m,
        'rectangle': True,
        'X': corners[:, 0].tolist(),
        'Z': corners[:, 1].tolist(),
    }


def _annotation_doc(
    name: str, objects: list[dict[str, Any]], extrinsics: str, image_name: str
) -> dict[str, Any]:
    return {
        'date': '',
        'name': name,
        'frames': [{}],
        'objects': objects,
        'extrinsics': extrinsics,
        'conflictList': [None],
        'fileList': [image_name],
    }


def _write_text(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)


def _write_image(path: Path, image: np.ndarray, params: list[int]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), image, params):
        raise DatasetError(f'{path}: cannot write image')


def write_sunrgbd_frame(
    folder: Path,
    frame: SunRgbdFrame,
    *,
    jpeg_quality: int = 95,
    extrinsics_name: str = '20150101000000.txt',
) -> None:
    """Write ``frame`` in the official per-frame layout into a new (or empty) ``folder``.

    Depth round-trips exactly (bit-rotated uint16 PNG); RGB is JPEG (lossy). Numbers are written
    with 17 significant digits, so K, Rtilt, boxes and layout read back to within rounding.
    """
    folder = Path(folder)
    if folder.exists() and any(folder.iterdir()):
        raise InputError(f'{folder}: expected a new or empty folder')
    stem = frame.name.rsplit('/', 1)[-1] or 'frame'
    image_name = f'{stem}.jpg'

    def fmt(rows: np.ndarray) -> str:
        return ''.join(' '.join(format(float(v), '.17g') for v in row) + '\n' for row in rows)

    _write_image(
        folder / 'image' / image_name,
        cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2BGR),
        [cv2.IMWRITE_JPEG_QUALITY, int(jpeg_quality)],
    )
    _write_image(folder / 'depth' / f'{stem}.png', encode_sunrgbd_depth(frame.depth_mm), [])
    _write_text(folder / 'intrinsics.txt', fmt(frame.camera.k))
    e = _T.T @ frame.r_tilt @ _T
    _write_text(folder / 'extrinsics' / extrinsics_name, fmt(np.hstack([e, np.zeros((3, 1))])))
    _write_text(folder / 'scene.txt', frame.scene)
    if frame.objects:
        objects = [{'name': c.category, 'polygon': [_box_polygon(c)]} for c in frame.objects]
        doc = _annotation_doc(frame.name, objects, extrinsics_name, image_name)
        _write_text(folder / 'annotation3Dfinal' / 'index.json', json.dumps(doc, indent=4))
    if frame.layout is not None:
        lay = frame.layout
        room = {
            'name': 'room',
            'polygon': [
                {
                    'Ymin': -lay.ceiling_z_m,
                    'Ymax': -lay.floor_z_m,
                    'rectangle': False,
                    'X': lay.floor_polygon_xy_m[:, 0].tolist(),
                    'Z': lay.floor_polygon_xy_m[:, 1].tolist(),
                }
            ],
        }
        doc = _annotation_doc(frame.name, [room], extrinsics_name, image_name)
        _write_text(folder / 'annotation3Dlayout' / 'index.json', json.dumps(doc, indent=4))


def resized_camera(camera: PinholeCamera, width_px: int, height_px: int) -> PinholeCamera:
    """The camera of the image resized (stretched) to ``width_px`` x ``height_px``.

    Pixel areas scale, so with SUN RGB-D's 1-based pixel centres ``c' = (c - 0.5) s + 0.5``
    and ``f' = f s`` per axis (``s`` = new size / old size), as ``cv2.resize`` maps pixels;
    plain ``c s`` would be off by ``(s - 1) / 2`` pixels.
    """
    sx, sy = width_px / camera.width_px, height_px / camera.height_px
    scale = np.array([[sx, 0.0, 0.5 - 0.5 * sx], [0.0, sy, 0.5 - 0.5 * sy], [0.0, 0.0, 1.0]])
    return PinholeCamera.from_intrinsics(scale @ camera.k, width_px, height_px)


def zero_based_camera(camera: PinholeCamera) -> PinholeCamera:
    """The camera with the principal point moved to 0-based pixel centres (ROS, OpenCV).

    SUN RGB-D's K assumes MATLAB's first pixel centre at (1, 1); sensor_msgs/CameraInfo and every
    ROS consumer put it at (0, 0), so cx and cy drop by one pixel.
    """
    shift = np.array([[1.0, 0.0, -1.0], [0.0, 1.0, -1.0], [0.0, 0.0, 1.0]])
    k = shift @ camera.k
    p = shift @ camera.p
    return PinholeCamera(
        width_px=camera.width_px,
        height_px=camera.height_px,
        k=k,
        p=p,
        r=camera.r,
        d=camera.d,
        distortion_model=camera.distortion_model,
    )
