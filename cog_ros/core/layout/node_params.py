"""Parameters of ``layout_node`` (the schema of config/layout_node.yaml)."""

from __future__ import annotations

from dataclasses import dataclass

from cog_ros.core.config import DiagnosticsParams, SyncParams
from cog_ros.core.gravity import GravityParams
from cog_ros.core.layout.room_box import RoomBoxParams


@dataclass(frozen=True, slots=True)
class LayoutNodeParams:
    sync: SyncParams = SyncParams()
    diagnostics: DiagnosticsParams = DiagnosticsParams()
    room: RoomBoxParams = RoomBoxParams()
    gravity: GravityParams = GravityParams()
