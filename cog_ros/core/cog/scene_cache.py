"""Prepared scene features on disk: one ``.npz`` per frame, exact round trip, never pickled.

Preparing a frame (normals above all) costs about a second; training visits every frame once
per mining round and for every category, so :class:`SceneFeatures` are written once and read
back bit-identical (plain numeric arrays, ``allow_pickle=False``). The file carries a format
version and the :class:`CogParams` fields that shape a prepared scene (``params.SCENE_FIELDS``:
models differing only in their cell counts share a cache), so a cache built with other
settings is never used by mistake.
"""

from __future__ import annotations

import json
import os
import zipfile
from pathlib import Path

import numpy as np

from cog_ros.core.camera import PinholeCamera
from cog_ros.core.cog.params import CogParams, scene_key
from cog_ros.core.cog.point_index import BucketGridIndex
from cog_ros.core.cog.scene_features import SceneFeatures
from cog_ros.core.errors import DatasetError

SCENE_CACHE_VERSION = 1
_ARRAYS = (
    'points_m',
    'pixel_uv',
    'normals',
    'gradient',
    'gradient_magnitude',
    'cog_terms',
    'normal_azimuth_rad',
    'normal_band',
)


def _params_text(params: CogParams) -> str:
    return json.dumps(dict(scene_key(params)), sort_keys=True)


def save_scene_features(path: Path, scene: SceneFeatures, *, params: CogParams) -> Path:
    """Write ``scene`` to ``path`` (``.npz``) under a temporary name, renamed when complete."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    cam = scene.camera
    arrays = {name: getattr(scene, name) for name in _ARRAYS}
    arrays.update(
        version=np.array(SCENE_CACHE_VERSION),
        params=np.array(_params_text(params)),
        camera_size=np.array([cam.width_px, cam.height_px]),
        camera_k=cam.k,
        camera_p=cam.p,
        camera_r=cam.r,
        camera_d=cam.d,
        camera_model=np.array(cam.distortion_model),
        r_upright_optical=scene.r_upright_optical,
        point_weight=np.array(scene.point_weight),
        index_origin_m=scene.index.origin_m,
        index_cell_m=np.array(scene.index.cell_m),
        index_shape=np.array(scene.index.shape),
        index_starts=scene.index.starts,
    )
    tmp = path.with_name(f'.{path.name}.{os.getpid()}.tmp')
    with open(tmp, 'wb') as f:
        np.savez(f, **arrays)
    os.replace(tmp, path)
    return path


def cached_point_count(path: Path) -> int:
    """The number of points in a file written by :func:`save_scene_features` (reads only the
    ``points_m`` member's header).

    Raises:
        DatasetError: missing or unreadable.
    """
    try:
        with zipfile.ZipFile(path) as archive, archive.open('points_m.npy') as member:
            major, _ = np.lib.format.read_magic(member)
            read_header = (
                np.lib.format.read_array_header_1_0
                if major == 1
                else np.lib.format.read_array_header_2_0
            )
            shape, _, _ = read_header(member)
    except (OSError, ValueError, KeyError, zipfile.BadZipFile) as exc:
        raise DatasetError(f'{path}: not a readable scene-feature cache ({exc})') from exc
    return int(shape[0])


def load_scene_features(path: Path, *, params: CogParams) -> SceneFeatures:
    """Read a file written by :func:`save_scene_features` with the same ``params``.

    Raises:
        DatasetError: missing, unreadable, another format version or other feature params.
    """
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {key: z[key] for key in z.files}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise DatasetError(f'{path}: not a readable scene-feature cache ({exc})') from exc
    missing = {'version', 'params', *_ARRAYS} - set(data)
    if missing:
        raise DatasetError(f'{path}: scene-feature cache lacks {sorted(missing)}')
    version = int(data['version'])
    if version != SCENE_CACHE_VERSION:
        raise DatasetError(
            f'{path}: expected scene-cache format {SCENE_CACHE_VERSION}, got {version}'
        )
    if str(data['params']) != _params_text(params):
        raise DatasetError(f'{path}: prepared with other feature parameters ({data["params"]})')
    width, height = (int(v) for v in data['camera_size'])
    camera = PinholeCamera(
        width,
        height,
        data['camera_k'],
        data['camera_p'],
        data['camera_r'],
        data['camera_d'],
        str(data['camera_model']),
    )
    index = BucketGridIndex(
        data['index_origin_m'],
        float(data['index_cell_m']),
        tuple(int(v) for v in data['index_shape']),
        data['index_starts'],
    )
    arrays = {name: data[name] for name in _ARRAYS}
    for value in (*arrays.values(), data['r_upright_optical']):
        value.setflags(write=False)
    return SceneFeatures(
        **arrays,
        camera=camera,
        r_upright_optical=data['r_upright_optical'],
        point_weight=float(data['point_weight']),
        index=index,
        orientation_bins=params.orientation_bins,
    )
