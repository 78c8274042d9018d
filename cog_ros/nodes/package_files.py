"""Files the package ships (``config/``, ``models/``): found in the work tree or in
share/cog_ros after an install.

No ROS imports here, so the DDS environment can be prepared before rclpy is loaded.
"""

from __future__ import annotations

import sys
from pathlib import Path


def _package_roots() -> list[Path]:
    return [Path(__file__).resolve().parents[2], Path(sys.prefix) / 'share' / 'cog_ros']


def find_package_dir(name: str) -> Path | None:
    """The package's top-level ``name`` folder (e.g. ``models``), work tree then installed."""
    return next((r / name for r in _package_roots() if (r / name).is_dir()), None)


def config_file_candidates(name: str) -> list[Path]:
    return [root / 'config' / name for root in _package_roots()]


def find_config_file(name: str) -> Path | None:
    """The first existing ``config/<name>`` (work tree, then installed), or None."""
    return next((c for c in config_file_candidates(name) if c.is_file()), None)
