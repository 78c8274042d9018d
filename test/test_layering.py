"""Imports flow one way: cog_ros.core <- msg_adapters <- cog_ros.nodes <- cog_ros.tools."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
ROS_MODULES = (
    'rclpy',
    'sensor_msgs',
    'stereo_msgs',
    'visualization_msgs',
    'geometry_msgs',
    'std_msgs',
    'builtin_interfaces',
    'rcl_interfaces',
    'tf2_msgs',
    'rosbags',
)
FORBIDDEN = {
    'cog_ros/core': (*ROS_MODULES, 'msg_adapters', 'cog_ros.nodes', 'cog_ros.tools'),
    'msg_adapters': ('rclpy', 'rosbags', 'cog_ros.nodes', 'cog_ros.tools'),
    'cog_ros/nodes': ('cog_ros.tools',),
}


def _imports(path: Path) -> list[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    names = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names += [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.append(node.module)
    return names


@pytest.mark.parametrize('layer', sorted(FORBIDDEN))
def test_layer_imports(layer: str) -> None:
    files = sorted((REPO / layer).rglob('*.py'))
    assert files, f'no python files under {layer}'
    offences = [
        f'{path.relative_to(REPO)} imports {name}'
        for path in files
        for name in _imports(path)
        if any(name == bad or name.startswith(bad + '.') for bad in FORBIDDEN[layer])
    ]
    assert offences == []
