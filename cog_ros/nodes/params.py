"""Declare a node's parameters from its params dataclass (one path: YAML -> node -> core)."""

from __future__ import annotations

import difflib
from typing import Any, TypeVar

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.node import Node

from cog_ros.core.config import from_flat, iter_param_specs

P = TypeVar('P')


def _descriptor(spec: Any) -> ParameterDescriptor:
    descriptor = ParameterDescriptor(
        description=spec.description + ' (read at start-up)', read_only=True
    )
    if spec.range is not None:
        low, high = spec.range
        if spec.type is float:
            descriptor.floating_point_range = [
                FloatingPointRange(from_value=float(low), to_value=float(high), step=0.0)
            ]
        elif spec.type is int:
            descriptor.integer_range = [
                IntegerRange(from_value=int(low), to_value=int(high), step=1)
            ]
    return descriptor


def declare_params(node: Node, cls: type[P]) -> P:
    """Declare every leaf of ``cls`` as a ROS parameter and build the validated dataclass.

    Values come from ``--params-file`` / ``-p`` / ``parameter_overrides`` when given, else from the
    dataclass defaults; ranges are enforced by rclpy, everything else by the dataclass.
    """
    values: dict[str, Any] = {}
    for spec in iter_param_specs(cls):
        default = list(spec.default) if isinstance(spec.default, tuple) else spec.default
        values[spec.name] = node.declare_parameter(spec.name, default, _descriptor(spec)).value
    return from_flat(cls, values)


def unknown_parameter_overrides(node: Node) -> list[str]:
    """Overrides given to ``node`` (``-p``, ``--params-file``, ``parameter_overrides``) for
    parameters it never declared, as ``name`` or ``name (did you mean X?)``, sorted.

    rclpy keeps such overrides silently; a typo (``sync.typo_size``) would leave the default in
    force without a word. ``qos_overrides.*`` names are rclpy's own and not reported.
    """
    # rclpy has no public accessor for the overrides it was given.
    overrides = getattr(node, '_parameter_overrides', None) or {}
    declared = list(node.list_parameters([], 0).names)
    unknown = []
    for name in sorted(overrides):
        if node.has_parameter(name) or name.startswith('qos_overrides.'):
            continue
        close = difflib.get_close_matches(name, declared, n=1, cutoff=0.6)
        unknown.append(f'{name} (did you mean {close[0]}?)' if close else name)
    return unknown
