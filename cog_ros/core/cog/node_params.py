"""Parameters of ``cog_detector`` (the schema of config/cog_detector.yaml)."""

from __future__ import annotations

from dataclasses import dataclass

from cog_ros.core.cog.detection import DetectionParams
from cog_ros.core.cog.support import SMALL_OBJECT_CATEGORIES
from cog_ros.core.config import DiagnosticsParams, SyncParams, param
from cog_ros.core.errors import InputError
from cog_ros.core.gravity import GravityParams

TEN_CATEGORIES = (
    'bathtub',
    'bed',
    'bookshelf',
    'chair',
    'desk',
    'dresser',
    'night_stand',
    'sofa',
    'table',
    'toilet',
)  # the SUN RGB-D 10-category (mAP(10)) benchmark set; one packaged model each
# The other floor-standing ones of the 19 (each with a packaged model), then the small
# objects, searched on the support surfaces of the large ones.
MORE_FLOOR_CATEGORIES = ('box', 'counter', 'door', 'garbage_bin', 'sink')
DEFAULT_CATEGORIES = TEN_CATEGORIES + MORE_FLOOR_CATEGORIES + SMALL_OBJECT_CATEGORIES


@dataclass(frozen=True, slots=True)
class CogDetectorNodeParams:
    sync: SyncParams = SyncParams()
    diagnostics: DiagnosticsParams = DiagnosticsParams()
    gravity: GravityParams = GravityParams()
    model_dir: str = param(
        '', "folder of cog_<category>.npz + .json models; '' = the packaged models/"
    )
    categories: tuple[str, ...] = param(
        DEFAULT_CATEGORIES,
        'categories to detect, one model file each (small objects: after the large ones)',
    )
    detection: DetectionParams = DetectionParams()

    def __post_init__(self) -> None:
        if not self.categories:
            raise InputError('categories: expected at least one category, got none')
