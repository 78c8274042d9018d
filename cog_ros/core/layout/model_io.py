"""Layout model files: ``<stem>.npz`` (``w``) + ``<stem>.json`` (format, parameters,
metadata), as for the detector (:mod:`cog_ros.core.cog.model_io`). Never pickled."""

from __future__ import annotations

import json
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from cog_ros.core.cog.model_io import model_paths, read_versioned_model_json
from cog_ros.core.config import from_mapping, to_flat
from cog_ros.core.errors import ConfigError, DatasetError, InputError
from cog_ros.core.layout.hypotheses import LayoutHypothesisParams
from cog_ros.core.layout.learned import LayoutModel, layout_feature_dim
from cog_ros.core.layout.manhattan_voxels import ManhattanVoxelParams
from cog_ros.core.layout.object_layout import object_feature_dim

FORMAT_VERSION = 4  # 2: 45° corner split on the 5 cm lattice; 3: visibility features;
# 4: optional second stage (object-layout features, first-stage weights)
FORMAT_NAME = 'cog_ros Manhattan-voxel room layout'


def save_layout_model(path: Path, model: LayoutModel) -> tuple[Path, Path]:
    """Write ``model`` as ``<stem>.npz`` + ``<stem>.json``; returns both paths."""
    npz_path, json_path = model_paths(path)
    npz_path.parent.mkdir(parents=True, exist_ok=True)
    doc: dict[str, Any] = {
        'format': FORMAT_NAME,
        'format_version': FORMAT_VERSION,
        'feature_dim': int(model.w.shape[0]),
        'context_categories': list(model.context_categories),
        'hypothesis_params': to_flat(model.hypothesis_params),
        'voxel_params': to_flat(model.voxel_params),
        'behind_camera_m': model.behind_camera_m,
        'room_height_m': model.room_height_m,
        'metadata': model.metadata or {},
    }
    try:
        text = json.dumps(doc, indent=2, allow_nan=True)
    except TypeError as exc:
        raise InputError(f'model.metadata: expected JSON-serialisable values ({exc})') from exc
    arrays = {'w': model.w}
    if model.first_w is not None:
        arrays['first_w'] = model.first_w
    with open(npz_path, 'wb') as stream:
        np.savez(stream, **arrays)
    json_path.write_text(text + '\n')
    return npz_path, json_path


def load_layout_model(path: Path) -> LayoutModel:
    """Read a model written by :func:`save_layout_model` (the ``.npz``, ``.json`` or stem).

    Raises:
        DatasetError: a file is missing or malformed, or of another format or version.
    """
    npz_path, json_path, doc = read_versioned_model_json(path, FORMAT_NAME, FORMAT_VERSION)
    try:
        hyp = from_mapping(LayoutHypothesisParams, doc.get('hypothesis_params', {}))
        voxels = from_mapping(ManhattanVoxelParams, doc.get('voxel_params', {}))
    except ConfigError as exc:
        raise DatasetError(f'{json_path}: {exc}') from exc
    try:
        with np.load(npz_path, allow_pickle=False) as arrays:
            w = np.asarray(arrays['w'], dtype=np.float64)
            first_w = arrays['first_w'] if 'first_w' in arrays.files else None
    except (OSError, ValueError, KeyError, zipfile.BadZipFile) as exc:
        raise DatasetError(f'{npz_path}: not a layout model array file ({exc})') from exc
    categories = doc.get('context_categories', [])
    if not isinstance(categories, list) or not all(isinstance(c, str) for c in categories):
        raise DatasetError(f'{json_path}: expected a list of names "context_categories"')
    dim = layout_feature_dim(voxels) + object_feature_dim(categories)
    if w.shape != (dim,):
        raise DatasetError(f'{npz_path}: expected w of shape ({dim},), got {w.shape}')
    if categories and (first_w is None or first_w.shape != (layout_feature_dim(voxels),)):
        raise DatasetError(f'{npz_path}: a second-stage model needs its first-stage "first_w"')
    metadata = doc.get('metadata', {})
    if not isinstance(metadata, dict):
        raise DatasetError(f'{json_path}: expected an object "metadata", got {metadata!r}')
    prior = {}
    for key in ('behind_camera_m', 'room_height_m'):  # 0: absent in older models
        value = doc.get(key, 0.0)
        if isinstance(value, bool) or not isinstance(value, int | float) or not 0 <= value <= 20:
            raise DatasetError(f'{json_path}: expected "{key}" in [0, 20] m, got {value!r}')
        prior[key] = float(value)
    return LayoutModel(
        w, hyp, voxels, metadata, prior['behind_camera_m'], tuple(categories),
        None if first_w is None else np.asarray(first_w, np.float64), prior['room_height_m'],
    )  # fmt: skip
