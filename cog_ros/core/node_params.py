"""Which params dataclass is the schema of which ``config/<node>.yaml``."""

from __future__ import annotations

from cog_ros.core.cog.node_params import CogDetectorNodeParams
from cog_ros.core.layout.node_params import LayoutNodeParams
from cog_ros.core.scene_flow.node_params import SceneFlowNodeParams

NODE_PARAMS: dict[str, type] = {
    'scene_flow_node': SceneFlowNodeParams,
    'layout_node': LayoutNodeParams,
    'cog_detector': CogDetectorNodeParams,
}
