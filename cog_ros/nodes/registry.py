"""The nodes that ``cog-ros replay --nodes`` can run, by name."""

from __future__ import annotations

from dataclasses import dataclass

from cog_ros.nodes import cog_detector, layout_node, scene_flow_node


@dataclass(frozen=True, slots=True)
class NodeEntry:
    factory: type
    replay_namespace: str


NODES: dict[str, NodeEntry] = {
    cog_detector.NODE_NAME: NodeEntry(cog_detector.CogDetectorNode, cog_detector.REPLAY_NAMESPACE),
    layout_node.NODE_NAME: NodeEntry(layout_node.LayoutNode, layout_node.REPLAY_NAMESPACE),
    scene_flow_node.NODE_NAME: NodeEntry(
        scene_flow_node.SceneFlowNode, scene_flow_node.REPLAY_NAMESPACE
    ),
}
