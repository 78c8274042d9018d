"""Cascade model files: ``<stem>.npz`` (``weights`` (C, D [+ R]), ``mean`` (D,), ``scale`` (D,),
with an RBF kernel also ``fourier_directions`` (R, D), ``fourier_phases`` (R,), ``gammas``
(C,)) + ``<stem>.json`` (``format``, ``format_version`` (2; version 1, linear only, is read
too), ``categories``, ``feature_dim``, ``fourier_features`` (R, 0 without a kernel),
``feature_params``, ``calibration`` per category, free-form ``metadata``). Never pickled; the
``.npz`` is read with ``allow_pickle=False``. The packaged one is ``models/cog_context``."""

from __future__ import annotations

import json
import zipfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from cog_ros.core.cog.calibration import ScoreCalibration
from cog_ros.core.cog.cascade import CascadeModel
from cog_ros.core.cog.cascade_kernel import FourierFeatures
from cog_ros.core.cog.context import ContextFeatureParams, context_feature_dim
from cog_ros.core.cog.model_io import model_paths, read_versioned_model_json
from cog_ros.core.config import from_mapping, to_flat
from cog_ros.core.errors import ConfigError, DatasetError, InputError

CASCADE_FORMAT_VERSION = 2
CASCADE_FORMAT_NAME = 'cog_ros second-stage context cascade'
CASCADE_STEM = 'cog_context'


def save_cascade_model(path: Path, model: CascadeModel) -> tuple[Path, Path]:
    """Write ``model`` as ``<stem>.npz`` + ``<stem>.json`` (the JSON last, through a temporary
    name, so a reader never pairs new arrays with an old description); returns both paths."""
    npz_path, json_path = model_paths(path)
    npz_path.parent.mkdir(parents=True, exist_ok=True)
    doc = {
        'format': CASCADE_FORMAT_NAME,
        'format_version': CASCADE_FORMAT_VERSION,
        'categories': list(model.categories),
        'feature_dim': int(model.mean.shape[0]),
        'fourier_features': 0 if model.fourier is None else model.fourier.count,
        'feature_params': to_flat(model.feature_params),
        'calibration': {
            c: {'slope': cal.slope, 'offset': cal.offset, 'source': cal.source}
            for c, cal in model.calibration.items()
        },
        'metadata': dict(model.metadata),
    }
    try:
        text = json.dumps(doc, indent=2)
    except (TypeError, ValueError) as exc:
        raise InputError(f'cascade metadata: expected JSON-serialisable values ({exc})') from exc
    partial = json_path.with_name(json_path.name + '.partial')
    with open(npz_path, 'wb') as stream:
        kernel = {}
        if model.fourier is not None:
            kernel = {
                'fourier_directions': model.fourier.directions,
                'fourier_phases': model.fourier.phases,
                'gammas': np.array(model.gammas, np.float64),
            }
        np.savez(stream, weights=model.weights, mean=model.mean, scale=model.scale, **kernel)
    partial.write_text(text + '\n')
    partial.replace(json_path)
    return npz_path, json_path


def load_cascade_model(path: Path) -> CascadeModel:
    """Read a model written by :func:`save_cascade_model` (the ``.npz``, ``.json`` or stem).

    Raises:
        DatasetError: a file is missing or malformed, or of another format or version.
    """
    npz_path, json_path, doc = read_versioned_model_json(
        path, CASCADE_FORMAT_NAME, (1, CASCADE_FORMAT_VERSION)
    )
    categories = doc.get('categories')
    if not isinstance(categories, list) or not all(isinstance(c, str) for c in categories):
        raise DatasetError(f'{json_path}: expected a list of category names, got {categories!r}')
    try:
        feature_params = from_mapping(ContextFeatureParams, doc.get('feature_params', {}))
    except ConfigError as exc:
        raise DatasetError(f'{json_path}: {exc}') from exc
    dim = context_feature_dim(len(categories), feature_params)
    if doc.get('feature_dim') != dim:
        raise DatasetError(
            f'{json_path}: feature_dim {doc.get("feature_dim")!r} does not match '
            f'{len(categories)} categories (expected {dim})'
        )
    count = doc.get('fourier_features', 0)
    if not isinstance(count, int) or count < 0:
        raise DatasetError(f'{json_path}: expected fourier_features >= 0, got {count!r}')
    try:
        with np.load(npz_path, allow_pickle=False) as arrays:
            weights, mean, scale = (
                np.asarray(arrays[k], np.float64) for k in ('weights', 'mean', 'scale')
            )
            kernel = {}
            if count:
                directions, phases = arrays['fourier_directions'], arrays['fourier_phases']
                kernel = {
                    'fourier': FourierFeatures(directions, phases),
                    'gammas': tuple(float(g) for g in arrays['gammas']),
                }
    except (OSError, ValueError, KeyError, zipfile.BadZipFile) as exc:
        raise DatasetError(f'{npz_path}: not a cascade array file ({exc})') from exc
    except InputError as exc:
        raise DatasetError(f'{npz_path}: {exc}') from exc
    if count and kernel['fourier'].count != count:
        raise DatasetError(
            f'{npz_path}: {kernel["fourier"].count} fourier features, the JSON says {count}'
        )
    calibration_doc = doc.get('calibration', {})
    metadata = doc.get('metadata', {})
    if not isinstance(calibration_doc, dict) or not isinstance(metadata, dict):
        raise DatasetError(f'{json_path}: expected objects "calibration" and "metadata"')
    try:
        calibration = {
            c: ScoreCalibration(float(v['slope']), float(v['offset']), str(v.get('source', '')))
            for c, v in calibration_doc.items()
        }
        return CascadeModel(
            tuple(categories), weights, mean, scale, feature_params, calibration, metadata,
            **kernel,
        )  # fmt: skip
    except (InputError, KeyError, TypeError, ValueError) as exc:
        raise DatasetError(f'{npz_path}: {exc}') from exc


def is_cascade_file(npz_path: Path) -> bool:
    """Whether ``npz_path``'s JSON description says it is a cascade (whatever its name: a
    folder scanned for ``cog_*.npz`` detectors may hold ``cog_context_rbf`` next to them)."""
    json_path = Path(npz_path).with_suffix('.json')
    try:
        doc = json.loads(json_path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return False
    return isinstance(doc, dict) and doc.get('format') == CASCADE_FORMAT_NAME


def load_folder_cascade(folder: Path, categories: Sequence[str], *, remedy: str) -> CascadeModel:
    """``<folder>/cog_context``, checked to rescore at least one of ``categories`` (what
    ``detection.stage`` 'full' needs, for the node and the command line alike; detectors of
    categories it was not trained for pass through it with their first-stage confidence).

    Raises:
        DatasetError: ``folder`` is not a folder or holds no cascade (the message ends with
            ``remedy``, the caller's way out), the file is malformed, or it knows none of
            ``categories``.
    """
    folder = Path(folder)
    npz, _ = model_paths(folder / CASCADE_STEM)
    if not folder.is_dir() or not npz.is_file():
        where = (
            f'{folder}: no {CASCADE_STEM}.npz' if folder.is_dir() else f'{folder}: not a folder'
        )
        raise DatasetError(
            f"detection.stage 'full' needs a model folder with the context cascade ({where}); "
            f'train one with `cog-ros train context`, or {remedy}'
        )
    cascade = load_cascade_model(npz)
    if not set(categories) & set(cascade.categories):
        raise DatasetError(
            f'{npz}: the context cascade was trained for {", ".join(cascade.categories)}, none '
            f'of the detectors {", ".join(categories)}; retrain it with `cog-ros train context`, '
            f'or {remedy}'
        )
    return cascade
