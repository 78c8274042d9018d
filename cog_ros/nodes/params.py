"""Declare a node's parameters from its params dataclass (one path: YAML -> node -> core)."""

from __future__ import annotations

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
