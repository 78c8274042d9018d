"""Parameter dataclasses <-> mappings and ROS parameter YAML, without ROS.

Each node has one frozen params dataclass (nested per stage). The same dataclass is the schema for
``config/<node>.yaml`` (read here with PyYAML, unknown keys rejected) and for the parameters the
node declares (``cog_ros.nodes.params`` walks :func:`iter_param_specs`). Nested dataclasses become
dotted ROS parameter names (``stereo.max_disparity_px``), as rclpy does for nested YAML.

Field metadata may carry ``description`` (str) and ``range`` ((min, max), inclusive); use
:func:`param` to write both.
"""

from __future__ import annotations

import dataclasses
import typing
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

import yaml

from cog_ros.core.errors import ConfigError, InputError

P = TypeVar('P')

_SCALARS = (bool, int, float, str)


def param(default: Any, description: str, range: tuple[float, float] | None = None) -> Any:
    """A dataclass field with a default, a description and an optional inclusive range."""
    metadata: dict[str, Any] = {'description': description}
    if range is not None:
        metadata['range'] = range
    return dataclasses.field(default=default, metadata=metadata)


@dataclass(frozen=True, slots=True)
class ParamSpec:
    """One leaf parameter: dotted name, Python type, default, description, range."""

    name: str
    type: type
    default: Any
    description: str
    range: tuple[float, float] | None


def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _leaf_type(annotation: Any, where: str) -> type:
    if annotation in _SCALARS:
        return annotation
    origin = typing.get_origin(annotation)
    if origin is tuple:
        args = typing.get_args(annotation)
        if len(args) == 2 and args[1] is Ellipsis and args[0] in _SCALARS:
            return tuple
    raise TypeError(f'{where}: unsupported parameter type {annotation!r}')


def iter_param_specs(cls: type, prefix: str = '') -> Iterator[ParamSpec]:
    """Yield the leaf parameters of a (nested) params dataclass, depth first."""
    hints = _hints(cls)
    for f in dataclasses.fields(cls):
        name = prefix + f.name
        annotation = hints[f.name]
        if dataclasses.is_dataclass(annotation):
            yield from iter_param_specs(annotation, name + '.')
            continue
        default = f.default
        if default is dataclasses.MISSING:
            raise TypeError(f'{name}: every parameter needs a default')
        yield ParamSpec(
            name=name,
            type=_leaf_type(annotation, name),
            default=default,
            description=str(f.metadata.get('description', '')),
            range=f.metadata.get('range'),
        )


def _coerce(value: Any, annotation: Any, where: str) -> Any:
    leaf = _leaf_type(annotation, where)
    if leaf is tuple:
        (item_type, _) = typing.get_args(annotation)
        if not isinstance(value, list | tuple):
            raise ConfigError(f'{where}: expected a list of {item_type.__name__}, got {value!r}')
        return tuple(_coerce(v, item_type, f'{where}[{i}]') for i, v in enumerate(value))
    # ROS parameter types are strict: 1 is an integer, 1.0 a double, true a bool.
    if leaf is float and isinstance(value, float):
        return value
    if leaf is int and isinstance(value, int) and not isinstance(value, bool):
        return value
    if leaf is bool and isinstance(value, bool):
        return value
    if leaf is str and isinstance(value, str):
        return value
    hint = ' (write floats with a decimal point, e.g. 1.0)' if leaf is float else ''
    raise ConfigError(
        f'{where}: expected {leaf.__name__}, got {type(value).__name__} {value!r}{hint}'
    )


def from_mapping(cls: type[P], mapping: Mapping[str, Any], *, where: str = '') -> P:
    """Build a params dataclass from a nested mapping; missing keys keep their defaults.

    Raises:
        ConfigError: unknown keys (names the allowed ones) or values of the wrong type.
    """
    if not isinstance(mapping, Mapping):
        raise ConfigError(f'{where or cls.__name__}: expected a mapping, got {mapping!r}')
    hints = _hints(cls)
    names = [f.name for f in dataclasses.fields(cls)]
    unknown = sorted(set(mapping) - set(names))
    if unknown:
        raise ConfigError(
            f'{where or cls.__name__}: unknown parameter(s) {unknown}; allowed: {sorted(names)}'
        )
    values: dict[str, Any] = {}
    for name, value in mapping.items():
        key = f'{where}.{name}' if where else name
        annotation = hints[name]
        if dataclasses.is_dataclass(annotation):
            values[name] = from_mapping(annotation, value, where=key)
        else:
            values[name] = _coerce(value, annotation, key)
    try:
        return cls(**values)
    except ConfigError:
        raise
    except InputError as err:  # a dataclass's own check: say where the bad value sits
        raise ConfigError(f'{where}: {err}' if where else str(err)) from err


def from_flat(cls: type[P], flat: Mapping[str, Any]) -> P:
    """Build a params dataclass from dotted names (``{'stereo.block_size_px': 5}``)."""
    nested: dict[str, Any] = {}
    for dotted, value in flat.items():
        node = nested
        *parents, leaf = dotted.split('.')
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = list(value) if isinstance(value, tuple) else value
    return from_mapping(cls, nested)


def to_flat(params: Any, prefix: str = '') -> dict[str, Any]:
    """Dotted-name mapping of a params dataclass instance (inverse of :func:`from_flat`)."""
    flat: dict[str, Any] = {}
    for f in dataclasses.fields(params):
        value = getattr(params, f.name)
        if dataclasses.is_dataclass(value):
            flat.update(to_flat(value, f'{prefix}{f.name}.'))
        else:
            flat[prefix + f.name] = value
    return flat


def read_ros_params_yaml(path: Path, node_name: str) -> dict[str, Any]:
    """The merged ``ros__parameters`` of ``/**``, ``/**/node_name`` and ``node_name`` (later keys
    win), the sections rcl applies to a node of that name in any namespace."""
    try:
        document = yaml.safe_load(Path(path).read_text())
    except (OSError, yaml.YAMLError) as err:
        raise ConfigError(f'{path}: cannot read parameter YAML: {err}') from None
    if not isinstance(document, dict):
        raise ConfigError(
            f'{path}: expected a mapping of node names, got {type(document).__name__}'
        )
    merged: dict[str, Any] = {}
    found = False
    for key in ('/**', '/**/' + node_name, node_name, '/' + node_name):
        section = document.get(key)
        if section is None:
            continue
        if not isinstance(section, dict) or 'ros__parameters' not in section:
            raise ConfigError(f'{path}: section {key!r} must contain a ros__parameters mapping')
        merged = _deep_merge(merged, section['ros__parameters'] or {})
        found = True
    if not found:
        raise ConfigError(f'{path}: no section for node {node_name!r} (or /**)')
    return merged


def _deep_merge(base: dict[str, Any], update: Mapping[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for key, value in update.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), dict):
            out[key] = _deep_merge(out[key], value)
        else:
            out[key] = value
    return out


def load_ros_yaml(path: Path, node_name: str, cls: type[P], *overrides: Path) -> P:
    """Load ``config/<node>.yaml`` into its params dataclass, rejecting unknown keys; each
    ``overrides`` file (e.g. a ``--params-file``) is applied on top, later ones winning, as rcl
    layers parameter files."""
    merged: dict[str, Any] = {}
    for layer in (path, *overrides):
        merged = _deep_merge(merged, read_ros_params_yaml(layer, node_name))
    try:
        return from_mapping(cls, merged)
    except ConfigError as err:
        where = ' + '.join(str(f) for f in (path, *overrides))
        raise ConfigError(f'{where}: {err}') from None


@dataclass(frozen=True, slots=True)
class SyncParams:
    """Input synchronization and QoS shared by the nodes (message_filters semantics)."""

    queue_size: int = param(10, 'messages kept per input while waiting for a match', (1, 1000))
    exact_sync: bool = param(False, 'require identical stamps instead of approximate sync')
    slop_s: float = param(0.02, 'approximate sync: max stamp spread inside a set', (0.0, 10.0))
    reliable_inputs: bool = param(
        False, 'subscribe RELIABLE instead of sensor-data BEST_EFFORT (bag replay sets this)'
    )
    process_every_set: bool = param(
        False,
        'true: compute every synchronized set in order in the executor thread (bag replay sets '
        'this); false (sensor mode): a worker thread computes only the newest set, older '
        'waiting sets are dropped as superseded',
    )


@dataclass(frozen=True, slots=True)
class DiagnosticsParams:
    """The counters every node publishes on ``/diagnostics`` (diagnostic_msgs/DiagnosticArray)."""

    period_s: float = param(
        1.0, 'publish input/output/drop counters this often; 0 turns it off', (0.0, 3600.0)
    )
