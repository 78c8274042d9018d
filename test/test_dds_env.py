"""The test process itself runs with the DDS-safe settings (set by conftest.py)."""

from __future__ import annotations

import os

from cog_ros.nodes.dds_env import apply_safe_dds_environment, unsafe_dds_settings


def test_this_process_is_dds_safe() -> None:
    assert unsafe_dds_settings(os.environ) == []
    assert os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    assert os.environ['ROS_LOCALHOST_ONLY'] == '1'
    for key in ('ROS_STATIC_PEERS', 'ROS_DISCOVERY_SERVER', 'ROS_SUPER_CLIENT'):
        assert key not in os.environ
    assert os.environ['FASTRTPS_DEFAULT_PROFILES_FILE'].endswith('config/fastdds_localhost.xml')
    assert os.path.isdir(os.environ['ROS_LOG_DIR'])


def test_leaky_settings_are_removed_and_detected(tmp_path) -> None:
    env = {
        'ROS_STATIC_PEERS': '192.0.2.50',
        'ROS_DISCOVERY_SERVER': '192.0.2.50:11811',
        'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET',
    }
    problems = unsafe_dds_settings(env)
    assert any('ROS_STATIC_PEERS' in p for p in problems)
    assert any('ROS_DISCOVERY_SERVER' in p for p in problems)
    apply_safe_dds_environment(tmp_path / 'log', domain_id=7, environ=env)
    assert unsafe_dds_settings(env) == []
    assert env['ROS_DOMAIN_ID'] == '7'


def test_in_process_only_mode_turns_discovery_off(tmp_path) -> None:
    env = {'ROS_LOCALHOST_ONLY': '1'}
    apply_safe_dds_environment(tmp_path, in_process_only=True, environ=env)
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'OFF'
    assert 'ROS_LOCALHOST_ONLY' not in env  # it would override OFF
    assert unsafe_dds_settings(env) == []
    env['ROS_LOCALHOST_ONLY'] = '1'
    assert unsafe_dds_settings(env)
