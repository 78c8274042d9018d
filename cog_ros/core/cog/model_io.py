"""COG detector model files: ``<stem>.npz`` (arrays) + ``<stem>.json`` (metadata). Never pickled.

The ``.npz`` holds plain numeric arrays only (``w`` (D,), ``template_sizes_m`` (K, 3)), read with
``allow_pickle=False``. The ``.json`` holds ``format_version``, ``category``, ``feature_dim``,
``cog_params``, ``hypothesis_params``, ``calibration`` (slope, offset, source: the score ->
confidence map, :mod:`cog_ros.core.cog.calibration`; format 2, absent in format 1 files, which
get the default map), ``latent_surface`` (format 3: ``{"slices": 7}`` when the ``.npz`` holds
the latent support-surface weights ``surface_w``, :mod:`cog_ros.core.cog.latent_surface`; null
otherwise) and the model's free-form ``metadata`` (training data, date, duality gaps, metrics).
"""

from __future__ import annotations

import json
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from cog_ros.core.cog.calibration import ScoreCalibration
from cog_ros.core.cog.detector import CogModel
from cog_ros.core.cog.hypotheses import HypothesisParams, SizeTemplates
from cog_ros.core.cog.latent_surface import LatentSurface
from cog_ros.core.cog.params import CogParams
from cog_ros.core.config import from_mapping, to_flat
from cog_ros.core.errors import ConfigError, DatasetError, InputError

FORMAT_VERSION = 3
# 1: no calibration (the default one applies); 2: no latent surface
_READABLE_VERSIONS = (1, 2, 3)
FORMAT_NAME = 'cog_ros COG cuboid detector'


def model_paths(path: Path) -> tuple[Path, Path]:
    """(``.npz``, ``.json``) paths of a model given either of them or their common stem."""
    path = Path(path)
    stem = path.with_suffix('') if path.suffix in ('.npz', '.json') else path
    return stem.with_name(stem.name + '.npz'), stem.with_name(stem.name + '.json')


def save_cog_model(path: Path, model: CogModel) -> tuple[Path, Path]:
    """Write ``model`` as ``<stem>.npz`` + ``<stem>.json``; returns both paths."""
    npz_path, json_path = model_paths(path)
    npz_path.parent.mkdir(parents=True, exist_ok=True)
    doc = {
        'format': FORMAT_NAME,
        'format_version': FORMAT_VERSION,
        'category': model.category,
        'feature_dim': model.feature_dim,
        'num_templates': len(model.templates.sizes_m),
        'cog_params': to_flat(model.params),
        'hypothesis_params': to_flat(model.hypothesis_params),
        'calibration': {
            'slope': model.calibration.slope,
            'offset': model.calibration.offset,
            'source': model.calibration.source,
        },
        'latent_surface': None if model.surface is None else {'slices': model.surface.slices},
        'metadata': model.metadata,
    }
    try:
        text = json.dumps(doc, indent=2, allow_nan=True)
    except TypeError as exc:
        raise InputError(f'model.metadata: expected JSON-serialisable values ({exc})') from exc
    arrays = {'w': model.w, 'template_sizes_m': model.templates.sizes_m}
    if model.surface is not None:
        arrays['surface_w'] = model.surface.w
    with open(npz_path, 'wb') as stream:
        np.savez(stream, **arrays)
    json_path.write_text(text + '\n')
    return npz_path, json_path


def read_model_json(npz_path: Path, json_path: Path) -> dict[str, Any]:
    """The JSON object of a model whose two files must both exist (DatasetError if not)."""
    for p in (npz_path, json_path):
        if not p.is_file():
            raise DatasetError(f'{p}: model file not found')
    try:
        doc = json.loads(json_path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise DatasetError(f'{json_path}: not a JSON model description ({exc})') from exc
    if not isinstance(doc, dict):
        raise DatasetError(f'{json_path}: expected a JSON object, got {type(doc).__name__}')
    return doc


def read_versioned_model_json(
    path: Path, name: str, version: int | tuple[int, ...]
) -> tuple[Path, Path, dict[str, Any]]:
    """(``.npz``, ``.json``, JSON object) of the model at ``path`` (either file or the stem);
    DatasetError unless both files exist and the JSON says ``format`` ``name``,
    ``format_version`` ``version`` (one of them, given several)."""
    npz_path, json_path = model_paths(path)
    doc = read_model_json(npz_path, json_path)
    versions = (version,) if isinstance(version, int) else version
    if doc.get('format') != name or doc.get('format_version') not in versions:
        raise DatasetError(
            f'{json_path}: expected {name!r} format_version '
            f'{" or ".join(map(str, versions))}, got '
            f'{doc.get("format")!r} {doc.get("format_version")!r}'
        )
    return npz_path, json_path, doc


def _field(doc: dict[str, Any], key: str, kind: type, where: Path) -> Any:
    if key not in doc or not isinstance(doc[key], kind):
        raise DatasetError(f'{where}: expected a {kind.__name__} {key!r}, got {doc.get(key)!r}')
    return doc[key]


def load_cog_model(path: Path) -> CogModel:
    """Read a model written by :func:`save_cog_model` (``path``: the ``.npz``, ``.json`` or stem).

    Raises:
        DatasetError: a file is missing or malformed, the format version is not supported, or
            the arrays do not match the metadata (feature dimension, template count).
    """
    npz_path, json_path = model_paths(path)
    doc = read_model_json(npz_path, json_path)
    version = doc.get('format_version')
    if version not in _READABLE_VERSIONS:
        raise DatasetError(
            f'{json_path}: expected format_version {FORMAT_VERSION} (or 1, 2), got {version!r}'
        )
    surface_doc = doc.get('latent_surface')
    if surface_doc is not None and not (
        isinstance(surface_doc, dict) and isinstance(surface_doc.get('slices'), int)
    ):
        raise DatasetError(f'{json_path}: expected "latent_surface" null or {{"slices": int}}')
    category = _field(doc, 'category', str, json_path)
    feature_dim = _field(doc, 'feature_dim', int, json_path)
    try:
        params = from_mapping(CogParams, _field(doc, 'cog_params', dict, json_path))
        hyp = from_mapping(HypothesisParams, _field(doc, 'hypothesis_params', dict, json_path))
    except ConfigError as exc:
        raise DatasetError(f'{json_path}: {exc}') from exc
    try:
        with np.load(npz_path, allow_pickle=False) as arrays:
            w = np.asarray(arrays['w'], dtype=np.float64)
            sizes = np.asarray(arrays['template_sizes_m'], dtype=np.float64)
            surface_w = (
                None if surface_doc is None else np.asarray(arrays['surface_w'], np.float64)
            )
    except (OSError, ValueError, KeyError, zipfile.BadZipFile) as exc:
        raise DatasetError(f'{npz_path}: not a COG model array file ({exc})') from exc
    if feature_dim != params.descriptor_dim:
        raise DatasetError(
            f'{json_path}: feature_dim {feature_dim} does not match the cells '
            f'{params.cell_shape} (expected {params.descriptor_dim})'
        )
    if w.shape != (feature_dim,):
        raise DatasetError(
            f'{npz_path}: expected w of shape ({feature_dim},), got {tuple(w.shape)}'
        )
    if sizes.ndim != 2 or sizes.shape[1] != 3 or len(sizes) != doc.get('num_templates'):
        raise DatasetError(
            f'{npz_path}: expected template_sizes_m of shape ({doc.get("num_templates")}, 3), '
            f'got {tuple(sizes.shape)}'
        )
    metadata = doc.get('metadata', {})
    if not isinstance(metadata, dict):
        raise DatasetError(f'{json_path}: expected an object "metadata", got {metadata!r}')
    try:
        calibration = ScoreCalibration()
        if 'calibration' in doc:
            fit = _field(doc, 'calibration', dict, json_path)
            calibration = ScoreCalibration(
                float(fit.get('slope', np.nan)),
                float(fit.get('offset', np.nan)),
                str(fit.get('source', '')),
            )
        surface = None
        if surface_w is not None:
            surface = LatentSurface(surface_w, int(surface_doc['slices']))
        return CogModel(
            category, w, SizeTemplates(category, sizes), params, hyp, metadata, calibration,
            surface,
        )  # fmt: skip
    except (InputError, TypeError, ValueError) as exc:
        raise DatasetError(f'{npz_path}: {exc}') from exc
