"""Parameters of ``scene_flow_node`` (the schema of config/scene_flow_node.yaml)."""

from __future__ import annotations

from dataclasses import dataclass

from cog_ros.core.config import DiagnosticsParams, SyncParams, param
from cog_ros.core.scene_flow.cascade import SceneFlowParams


@dataclass(frozen=True, slots=True)
class SceneFlowNodeParams:
    sync: SyncParams = SyncParams()
    diagnostics: DiagnosticsParams = DiagnosticsParams()
    algorithm: SceneFlowParams = SceneFlowParams()
    max_frame_gap_s: float = param(
        0.5,
        'flow is computed only between consecutive stereo frames closer than this',
        (0.0, 3600.0),
    )
    publish_color: bool = param(True, 'also publish rgb8 views: disparity_color and flow_color')
    use_segmentation: bool = param(
        False,
        'also subscribe to left/segmentation (instance ids of the left image: mono8, 16UC1 or '
        '32SC1, 0 = no object), synchronized with the stereo set; the cascade then fits one '
        'motion per instance instead of per moving segment',
    )
