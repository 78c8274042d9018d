"""Layout training examples on disk: one ``.npz`` per frame (no pickle), written atomically, so
``cog-ros train layout --resume`` rebuilds only the frames a stopped run had not reached.

A cache folder holds one ``<frame name, / as __>.npz`` per frame and ``manifest.json``: the
fingerprint of the examples (data folder, the parameters they depend on) and per frame name
``"ok"`` or ``"unannotated"``. A cache made for another fingerprint is never read; runs on other
subsets of the same data (``--max-frames``) share it.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from cog_ros.core.cog.working_set import atomic_save_npz
from cog_ros.core.errors import DatasetError
from cog_ros.core.layout.hypotheses import LayoutHypotheses
from cog_ros.core.layout.learned import LayoutExample
from cog_ros.core.layout.manhattan_voxels import LayoutPoints
from cog_ros.core.layout.object_layout import ObjectContext

_HYPOTHESIS_ARRAYS = ('yaw_rad', 'orientation', 'u0_m', 'u1_m', 'v0_m', 'v1_m', 'point_fraction')
_HYPOTHESIS_SCALARS = ('floor_z_m', 'ceiling_z_m', 'step_m')


def save_example(path: Path, example: LayoutExample) -> None:
    hyps = example.hyps
    arrays: dict[str, np.ndarray] = {
        'name': np.array(example.name),
        'points_m': example.points.points_m,
        'normals': example.points.normals,
        'loss': example.loss,
        'target': np.array(example.target),
        'target_iou': np.array(example.target_iou),
        'visibility': example.visibility,
        'behind_camera_m': np.array(example.behind_camera_m),
        'room_height_m': np.array(example.room_height_m),
        **{f'hyp_{k}': getattr(hyps, k) for k in _HYPOTHESIS_ARRAYS},
        **{f'hyp_{k}': np.array(getattr(hyps, k)) for k in _HYPOTHESIS_SCALARS},
    }
    if example.objects is not None and example.first_scores is not None:
        arrays['ctx_categories'] = np.array(example.objects.categories)
        arrays.update({f'ctx_{k}': v for k, v in example.objects.arrays().items()})
        arrays['first_scores'] = example.first_scores
    atomic_save_npz(Path(path), arrays)


def load_example(path: Path) -> LayoutExample:
    try:
        with np.load(path, allow_pickle=False) as z:
            hyps = LayoutHypotheses(
                *(z[f'hyp_{k}'] for k in _HYPOTHESIS_ARRAYS),
                *(float(z[f'hyp_{k}']) for k in _HYPOTHESIS_SCALARS),
            )
            objects, first_scores = None, None
            if 'ctx_categories' in z.files:
                objects = ObjectContext(
                    tuple(str(c) for c in z['ctx_categories']), z['ctx_present'],
                    z['ctx_xy_m'], z['ctx_yaw_rad'], z['ctx_score'],
                )  # fmt: skip
                first_scores = z['first_scores']
            return LayoutExample(
                str(z['name']),
                LayoutPoints(z['points_m'], z['normals']),
                hyps,
                z['loss'],
                int(z['target']),
                float(z['target_iou']),
                z['visibility'],
                float(z['behind_camera_m']),
                objects,
                first_scores,
                float(z['room_height_m']),
            )
    except (OSError, ValueError, KeyError, EOFError) as exc:
        raise DatasetError(f'{path}: not a cached layout example ({exc})') from exc


class ExampleCache:
    """The cache folder of one training run (module docstring)."""

    def __init__(self, directory: Path, fingerprint: dict[str, Any], *, resume: bool) -> None:
        self.directory = Path(directory)
        self.fingerprint = fingerprint
        self.status: dict[str, str] = {}
        manifest = self._read_manifest() if resume else None
        if manifest is not None and manifest.get('fingerprint') == fingerprint:
            self.status = dict(manifest.get('frames', {}))
        else:
            self.directory.mkdir(parents=True, exist_ok=True)
            for old in self.directory.glob('*.npz'):
                old.unlink()
            self._write_manifest()

    def _read_manifest(self) -> dict[str, Any] | None:
        try:
            return json.loads((self.directory / 'manifest.json').read_text())
        except (OSError, ValueError):
            return None

    def _write_manifest(self) -> None:
        path = self.directory / 'manifest.json'
        tmp = path.with_name(f'.{path.name}.{os.getpid()}.tmp')
        tmp.write_text(json.dumps({'fingerprint': self.fingerprint, 'frames': self.status}))
        os.replace(tmp, path)

    def _path(self, name: str) -> Path:
        return self.directory / f'{name.replace("/", "__")}.npz'

    def known(self, name: str) -> bool:
        return name in self.status

    def load(self, name: str) -> LayoutExample | None:
        """The cached example of frame ``name`` (None: the frame has no room annotation)."""
        if self.status[name] == 'unannotated':
            return None
        return load_example(self._path(name))

    def store(self, name: str, example: LayoutExample | None, *, flush: bool = True) -> None:
        if example is not None:
            save_example(self._path(name), example)
        self.status[name] = 'ok' if example is not None else 'unannotated'
        if flush:
            self._write_manifest()

    def flush(self) -> None:
        self._write_manifest()
