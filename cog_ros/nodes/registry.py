"""The nodes that ``cog-ros replay --nodes`` can run, by name."""

from __future__ import annotations

from dataclasses import dataclass

from cog_ros.nodes import layout_node, scene_flow_node


@dataclass(frozen=True, slots=True)
class NodeEntry:
    factory: type
    replay_namespace: str


NODES: dict[str, NodeEntry] = {
    layout_node.NODE_NAME: NodeEntry(layout_node.LayoutNode, layout_node.REPLAY_NAMESPACE),
    scene_flow_node.NODE_NAME: NodeEntry(
        scene_flow_node.SceneFlowNode, scene_flow_node.REPLAY_NAMESPACE
    ),
}
