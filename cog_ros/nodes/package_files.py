"""Files the package ships in ``config/``: found in the work tree or in share/cog_ros/config.

No ROS imports here, so the DDS environment can be prepared before rclpy is loaded.
"""

from __future__ import annotations

import sys
from pathlib import Path


def config_file_candidates(name: str) -> list[Path]:
    return [
        Path(__file__).resolve().parents[2] / 'config' / name,
        Path(sys.prefix) / 'share' / 'cog_ros' / 'config' / name,
    ]


def find_config_file(name: str) -> Path | None:
    """The first existing ``config/<name>`` (work tree, then installed), or None."""
    return next((c for c in config_file_candidates(name) if c.is_file()), None)
