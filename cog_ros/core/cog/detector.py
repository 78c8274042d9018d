"""First-stage COG cuboid detector of one category: model, detection and training (Sec. 3.2.2).

Training (:func:`train_cog_model`, in memory; :mod:`cog_ros.core.cog.training` for datasets):
the n-slack S-SVM of Eq. 3.1 with an empty output added to the label space
(:mod:`cog_ros.core.cog.mining`), solved by mining rounds over all windows and BCFW on on-disk
working sets (:mod:`cog_ros.core.cog.working_set`).

Detection: score every floor-standing window of every (yaw, size) grid with ``w · φ``, keep the
best ``pre_nms`` overall, then greedy 3D NMS (as ``nms_3d``, stopping at ``max_detections``).
"""

from __future__ import annotations

import tempfile
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from cog_ros.core.cog.calibration import ScoreCalibration
from cog_ros.core.cog.hypotheses import (
    HypothesisParams,
    SizeTemplates,
    scene_floor_z,
)
from cog_ros.core.cog.latent_surface import LatentSurface
from cog_ros.core.cog.params import CogParams
from cog_ros.core.cog.scene_features import SceneFeatures, prepare_sunrgbd_scene
from cog_ros.core.cog.training import (
    TrainingFrame,
    TrainingOutcome,
    TrainingParams,
    train_category,
)
from cog_ros.core.datasets.sunrgbd import SunRgbdFrame
from cog_ros.core.errors import InputError
from cog_ros.core.metrics.sunrgbd import normalize_category
from cog_ros.core.scene3d import Cuboid


@dataclass(frozen=True, slots=True, eq=False)
class CogModel:
    """A trained first-stage detector of one category.

    Attributes:
        category: normalised category name.
        w: (D,) float64 weights (D = ``params.descriptor_dim``).
        templates: the window sizes.
        params: feature tunables the model was trained with.
        hypothesis_params: window placement tunables.
        metadata: JSON-serialisable training description (data, date, gaps, metrics).
        calibration: score -> confidence (:mod:`cog_ros.core.cog.calibration`) of the
            model's final score (with ``surface``: the latent-surface score).
        surface: latent support-surface weights rescoring the model's best boxes
            (:mod:`cog_ros.core.cog.latent_surface`); None: the first-stage score alone.
    """

    category: str
    w: np.ndarray
    templates: SizeTemplates
    params: CogParams = CogParams()
    hypothesis_params: HypothesisParams = HypothesisParams()
    metadata: dict[str, Any] = field(default_factory=dict)
    calibration: ScoreCalibration = ScoreCalibration()
    surface: LatentSurface | None = None

    @property
    def on_supports(self) -> bool:
        """A small-object model: its windows stand on support surfaces, not on the floor."""
        return self.hypothesis_params.placement == 'support'

    def __post_init__(self) -> None:
        w = np.array(self.w, dtype=np.float64).reshape(-1)
        if w.shape != (self.params.descriptor_dim,):
            raise InputError(
                f'w: expected {self.params.descriptor_dim} weights (cells '
                f'{self.params.cell_shape}), got {w.shape[0]}'
            )
        if not np.all(np.isfinite(w)):
            raise InputError('w: expected finite weights')
        if self.surface is not None and self.params.heading_cells not in (
            0,
            self.params.cells_per_axis,
        ):
            raise InputError('surface: latent support surfaces need cubic cells (heading_cells 0)')
        if self.surface is not None and self.surface.cells_per_axis != self.params.cells_per_axis:
            raise InputError(
                f'surface: expected slices of {self.params.cells_per_axis}² cells, got '
                f'{self.surface.cells_per_axis}²'
            )
        w.setflags(write=False)
        object.__setattr__(self, 'w', w)
        object.__setattr__(self, 'category', normalize_category(self.category))

    @property
    def feature_dim(self) -> int:
        return self.params.descriptor_dim


@dataclass(frozen=True, slots=True, eq=False)
class AnnotatedScene:
    """A prepared training image: features, its GT boxes (any categories), its floor height."""

    scene: SceneFeatures
    boxes: tuple[Cuboid, ...]
    floor_z_m: float


def annotate_frame(
    frame: SunRgbdFrame,
    *,
    params: CogParams = CogParams(),
    hypothesis_params: HypothesisParams = HypothesisParams(),
    rng: np.random.Generator | None = None,
    use_layout_floor: bool = True,
) -> AnnotatedScene:
    """Prepare a SUN RGB-D frame (floor from its layout when known)."""
    scene = prepare_sunrgbd_scene(frame, params=params, rng=rng)
    layout_z = frame.layout.floor_z_m if use_layout_floor and frame.layout is not None else None
    floor = scene_floor_z(
        scene, layout_floor_z_m=layout_z, quantile=hypothesis_params.floor_quantile
    )
    return AnnotatedScene(scene, tuple(frame.objects), floor)


def train_cog_model(
    scenes: Sequence[AnnotatedScene],
    category: str,
    *,
    templates: SizeTemplates | None = None,
    params: CogParams = CogParams(),
    hypothesis_params: HypothesisParams = HypothesisParams(),
    training: TrainingParams = TrainingParams(),
    directory: Path | None = None,
    seed: int = 0,
) -> tuple[CogModel, TrainingOutcome]:
    """Train the detector of ``category`` on prepared scenes held in memory (frames without
    the category are its negatives); templates default to quantiles of its GT boxes. The
    solver state goes to ``directory`` (None: a temporary folder). For datasets on disk use
    ``cog-ros train cog`` (:mod:`cog_ros.tools.train_cog`), which streams cached frames."""
    category = normalize_category(category)
    frames = [
        TrainingFrame(
            str(k),
            tuple(b for b in s.boxes if normalize_category(b.category) == category),
            lambda s=s: (s.scene, s.floor_z_m),
        )
        for k, s in enumerate(scenes)
    ]
    boxes = [b for f in frames for b in f.truths]
    if not boxes:
        raise InputError(f'scenes: expected at least one {category!r} box, got none')
    if templates is None:
        templates = SizeTemplates.from_boxes(category, boxes)
    with tempfile.TemporaryDirectory(prefix='cog_train_') as tmp:
        outcome = train_category(
            frames,
            category,
            templates,
            Path(tmp) if directory is None else Path(directory),
            params=params,
            hypothesis_params=hypothesis_params,
            training=training,
            seed=seed,
        )
    model = CogModel(category, outcome.w, templates, params, hypothesis_params, outcome.log)
    return model, outcome
