"""Parameters of ``cog_detector`` (the schema of config/cog_detector.yaml)."""

from __future__ import annotations

from dataclasses import dataclass

from cog_ros.core.config import DiagnosticsParams, SyncParams, param
from cog_ros.core.errors import InputError
from cog_ros.core.gravity import GravityParams


@dataclass(frozen=True, slots=True)
class CogDetectorNodeParams:
    sync: SyncParams = SyncParams()
    diagnostics: DiagnosticsParams = DiagnosticsParams()
    gravity: GravityParams = GravityParams()
    model_dir: str = param(
        '', "folder of cog_<category>.npz + .json models; '' = the packaged models/"
    )
    categories: tuple[str, ...] = param(
        ('bed', 'chair', 'bookshelf', 'dresser', 'night_stand'),
        'categories to detect, one model file each',
    )
    max_detections: int = param(5, 'at most this many boxes per category and frame', (1, 1000))
    nms_iou: float = param(
        0.25, 'boxes of one category overlapping more than this are merged', (0, 1)
    )
    min_score: float = param(
        -1e9, 'drop boxes scoring below this (S-SVM scores are not probabilities)', (-1e12, 1e12)
    )

    def __post_init__(self) -> None:
        if not self.categories:
            raise InputError('categories: expected at least one category, got none')
