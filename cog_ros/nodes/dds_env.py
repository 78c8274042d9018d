"""DDS-safe environment for every ROS process this project starts (tests, demo, replay).

Keeps all DDS traffic on this host: discovery range LOCALHOST plus ROS_LOCALHOST_ONLY=1 (which
also neutralises ROS_STATIC_PEERS), the variables that make FastDDS send off-host removed, and the
project's FastDDS profile (loopback UDP + 32 MiB shared memory, fast discovery announcements).
Must be applied before ``rclpy.init()``: rcl and FastDDS read the environment at init.

On a robot, run the nodes with the robot's own DDS settings instead; nothing here is applied by the
node executables themselves.

This module imports nothing from ROS, so it can run before rclpy is imported.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, MutableMapping
from pathlib import Path

from cog_ros.nodes.package_files import config_file_candidates, find_config_file

LEAKY_VARIABLES = ('ROS_STATIC_PEERS', 'ROS_DISCOVERY_SERVER', 'ROS_SUPER_CLIENT')
PROFILE_NAME = 'fastdds_localhost.xml'


def fastdds_profile_path() -> Path:
    """The FastDDS loopback profile, from the work tree's or the installed config folder."""
    path = find_config_file(PROFILE_NAME)
    if path is None:
        searched = [str(c) for c in config_file_candidates(PROFILE_NAME)]
        raise FileNotFoundError(f'{PROFILE_NAME} not found in {searched}')
    return path


def safe_dds_variables(
    log_dir: Path, domain_id: int, *, in_process_only: bool = False
) -> dict[str, str]:
    """The variables to set (the leaky ones must additionally be unset).

    ``in_process_only`` (used by replay, whose nodes all live in one process) turns automatic
    discovery OFF, so participants only find each other inside the process; ROS_LOCALHOST_ONLY
    must then be unset, because rcl lets it override the discovery range.
    """
    variables = {
        'ROS_AUTOMATIC_DISCOVERY_RANGE': 'OFF' if in_process_only else 'LOCALHOST',
        'FASTRTPS_DEFAULT_PROFILES_FILE': str(fastdds_profile_path()),
        'ROS_DOMAIN_ID': str(domain_id),
        'ROS_LOG_DIR': str(log_dir),
        'RMW_IMPLEMENTATION': 'rmw_fastrtps_cpp',
    }
    if not in_process_only:
        variables['ROS_LOCALHOST_ONLY'] = '1'
    return variables


def apply_safe_dds_environment(
    log_dir: Path,
    *,
    domain_id: int | None = None,
    in_process_only: bool = False,
    environ: MutableMapping[str, str] = os.environ,
) -> None:
    """Make ``environ`` (the process environment by default) DDS-safe, in place.

    ``domain_id`` defaults to an existing ROS_DOMAIN_ID, else 42.
    """
    for key in (*LEAKY_VARIABLES, 'ROS_LOCALHOST_ONLY'):
        environ.pop(key, None)
    if domain_id is None:
        domain_id = int(environ.get('ROS_DOMAIN_ID', '42'))
    Path(log_dir).mkdir(parents=True, exist_ok=True)
    environ.update(safe_dds_variables(Path(log_dir), domain_id, in_process_only=in_process_only))


def unsafe_dds_settings(environ: Mapping[str, str] = os.environ) -> list[str]:
    """Human-readable reasons why ``environ`` is not DDS-safe (empty when it is)."""
    problems = [
        f'{key} is set (it makes FastDDS send off-host)'
        for key in LEAKY_VARIABLES
        if key in environ
    ]
    discovery = environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE')
    if discovery == 'OFF':
        if 'ROS_LOCALHOST_ONLY' in environ:
            problems.append('ROS_LOCALHOST_ONLY is set with discovery OFF (it would override it)')
    elif discovery != 'LOCALHOST':
        problems.append(f'ROS_AUTOMATIC_DISCOVERY_RANGE is {discovery!r}, expected LOCALHOST')
    elif environ.get('ROS_LOCALHOST_ONLY') != '1':
        problems.append(f'ROS_LOCALHOST_ONLY is {environ.get("ROS_LOCALHOST_ONLY")!r}, expected 1')
    profile = environ.get('FASTRTPS_DEFAULT_PROFILES_FILE')
    if not profile or not Path(profile).is_file() or Path(profile).name != PROFILE_NAME:
        problems.append(f'FASTRTPS_DEFAULT_PROFILES_FILE is {profile!r}, expected {PROFILE_NAME}')
    if not environ.get('ROS_LOG_DIR'):
        problems.append('ROS_LOG_DIR is not set')
    return problems
