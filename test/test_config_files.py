"""Every config/<node>.yaml loads into its params dataclass (ROS-free), and typos are caught."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from cog_ros.core.config import ConfigError, from_mapping, iter_param_specs, load_ros_yaml
from cog_ros.core.node_params import NODE_PARAMS

CONFIG = Path(__file__).resolve().parents[1] / 'config'
YAMLS = sorted(CONFIG.glob('*.yaml'))


def test_every_node_has_a_config_file() -> None:
    assert {p.stem for p in YAMLS} == set(NODE_PARAMS)


@pytest.mark.parametrize('path', YAMLS, ids=lambda p: p.stem)
def test_config_matches_schema(path: Path) -> None:
    cls = NODE_PARAMS[path.stem]
    params = load_ros_yaml(path, path.stem, cls)
    assert isinstance(params, cls)
    # The shipped file documents every parameter (users read it as the reference).
    flat: dict = {}

    def walk(prefix: str, mapping: dict) -> None:
        for key, value in mapping.items():
            if isinstance(value, dict):
                walk(f'{prefix}{key}.', value)
            else:
                flat[prefix + key] = value

    document = yaml.safe_load(path.read_text())
    # '/**/<node>' applies in any namespace; a bare '<node>' key would only match the root one.
    assert list(document) == [f'/**/{path.stem}']
    walk('', document[f'/**/{path.stem}']['ros__parameters'])
    assert sorted(flat) == sorted(spec.name for spec in iter_param_specs(cls))


def test_unknown_keys_and_wrong_types_are_rejected(tmp_path: Path) -> None:
    cls = NODE_PARAMS['scene_flow_node']
    with pytest.raises(ConfigError, match=r"unknown parameter\(s\) \['stero'\]"):
        from_mapping(cls, {'algorithm': {'stero': {}}})
    with pytest.raises(ConfigError, match='expected float, got int'):
        from_mapping(cls, {'max_frame_gap_s': 1})
    bad = tmp_path / 'scene_flow_node.yaml'
    bad.write_text('scene_flow_node:\n  ros__parameters:\n    sync:\n      slopp_s: 0.1\n')
    with pytest.raises(ConfigError, match='slopp_s'):
        load_ros_yaml(bad, 'scene_flow_node', cls)


def test_invalid_values_fail_in_the_dataclass() -> None:
    with pytest.raises(ValueError, match='multiple of 16'):
        from_mapping(
            NODE_PARAMS['scene_flow_node'], {'algorithm': {'stereo': {'num_disparities_px': 100}}}
        )
    # ... and the error says where the bad value sits (start-up errors are one line).
    with pytest.raises(ConfigError, match=r"^algorithm\.flow: method must be one of .* 'foo'"):
        from_mapping(NODE_PARAMS['scene_flow_node'], {'algorithm': {'flow': {'method': 'foo'}}})
