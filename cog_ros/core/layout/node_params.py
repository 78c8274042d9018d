"""Parameters of ``layout_node`` (the schema of config/layout_node.yaml)."""

from __future__ import annotations

from dataclasses import dataclass

from cog_ros.core.config import DiagnosticsParams, SyncParams, param
from cog_ros.core.errors import InputError
from cog_ros.core.gravity import GravityParams
from cog_ros.core.layout.estimate import LAYOUT_METHODS
from cog_ros.core.layout.plane_fit import PlaneFitParams
from cog_ros.core.layout.room_box import RoomBoxParams


@dataclass(frozen=True, slots=True)
class DetectionContextParams:
    """``cog_detector``'s boxes as the second-stage layout's context (thesis 3.5.2)."""

    use: bool = param(
        False,
        "subscribe to 'cuboids' (cog_detector's MarkerArray) and, with method manhattan, use "
        "the latest boxes as a second-stage model's context (model_file '': the packaged "
        'models/layout_context)',
    )
    max_age_s: float = param(
        2.0,
        'boxes stamped this close to the depth frame are used (the detector lags the depth)',
        (0.0, 3600.0),
    )


@dataclass(frozen=True, slots=True)
class LayoutNodeParams:
    sync: SyncParams = SyncParams()
    diagnostics: DiagnosticsParams = DiagnosticsParams()
    method: str = param(
        'manhattan',
        "'manhattan' (the learned model), 'heuristic' (room.*) or 'planefit' (planefit.*)",
    )
    model_file: str = param(
        '', "method manhattan: the model (.npz + .json); '' = the packaged models/layout_manhattan"
    )
    room: RoomBoxParams = RoomBoxParams()
    planefit: PlaneFitParams = PlaneFitParams()
    gravity: GravityParams = GravityParams()
    detections: DetectionContextParams = DetectionContextParams()

    def __post_init__(self) -> None:
        if self.method not in LAYOUT_METHODS:
            raise InputError(
                f'method: expected one of {", ".join(LAYOUT_METHODS)}, got {self.method!r}'
            )
