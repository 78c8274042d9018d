"""Test setup: the DDS-safe environment is applied before anything can import rclpy."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from cog_ros.nodes.dds_env import apply_safe_dds_environment

REPO = Path(__file__).resolve().parents[1]
DATA = REPO.parent / 'shared' / 'data'

# A domain per test process keeps concurrent runs on one machine (a developer and CI) apart.
apply_safe_dds_environment(
    Path(tempfile.gettempdir()) / 'cog_ros_test_ros_log',
    domain_id=10 + os.getpid() % 90,
)
