"""Test setup: one BLAS thread (as the console scripts run) and the DDS-safe environment, both
applied before anything can import numpy or rclpy."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest

from cog_ros._threads import limit_blas_threads
from cog_ros.nodes.dds_env import apply_safe_dds_environment

REPO = Path(__file__).resolve().parents[1]
DATA = REPO.parent / 'shared' / 'data'

# Importing cog_ros.nodes already did this; stated here so tests visibly run like the nodes.
limit_blas_threads()

# A domain per test process keeps concurrent runs on one machine (a developer and CI) apart.
apply_safe_dds_environment(
    Path(tempfile.gettempdir()) / 'cog_ros_test_ros_log',
    domain_id=10 + os.getpid() % 90,
)


@pytest.fixture
def restore_environment() -> Iterator[None]:
    """Undo environment changes a test makes (the CLI switches its own process to in-process-only
    discovery for a replay)."""
    saved = dict(os.environ)
    yield
    os.environ.clear()
    os.environ.update(saved)
