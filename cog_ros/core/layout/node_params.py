"""Parameters of ``layout_node`` (the schema of config/layout_node.yaml)."""

from __future__ import annotations

from dataclasses import dataclass

from cog_ros.core.config import DiagnosticsParams, SyncParams, param
from cog_ros.core.layout.room_box import RoomBoxParams


@dataclass(frozen=True, slots=True)
class LayoutNodeParams:
    sync: SyncParams = SyncParams()
    diagnostics: DiagnosticsParams = DiagnosticsParams()
    room: RoomBoxParams = RoomBoxParams()
    use_imu: bool = param(True, 'gravity from the imu topic; false: from the two angles below')
    camera_pitch_deg: float = param(
        0.0, 'without imu: camera tilt below the horizon (positive = looking down)', (-90, 90)
    )
    camera_roll_deg: float = param(
        0.0, 'without imu: camera roll about its optical axis', (-90, 90)
    )
    max_imu_age_s: float = param(
        1.0, 'an imu orientation older than this (vs the depth stamp) is not used', (0.0, 3600.0)
    )
