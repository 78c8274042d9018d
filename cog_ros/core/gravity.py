"""Camera orientation with respect to gravity (what turns optical points into a z-up frame)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cog_ros.core.config import param

# Optical (x right, y down, z forward) -> level camera frame (x right, y forward, z up): the
# (x, z, -y) of the SUN RGB-D toolbox, before any tilt.
LEVEL_FROM_OPTICAL = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
LEVEL_FROM_OPTICAL.setflags(write=False)


@dataclass(frozen=True, slots=True)
class GravityParams:
    use_imu: bool = param(True, 'gravity from the imu topic; false: from the two angles below')
    camera_pitch_deg: float = param(
        0.0, 'without imu: camera tilt below the horizon (positive = looking down)', (-90, 90)
    )
    camera_roll_deg: float = param(
        0.0, 'without imu: camera roll about its optical axis', (-90, 90)
    )
    max_imu_age_s: float = param(
        1.0, 'an imu orientation further than this from the image stamp is not used', (0, 3600)
    )


def r_world_camera_from_angles(pitch_deg: float, roll_deg: float) -> np.ndarray:
    """(3, 3) optical camera frame -> z-up frame (x right, y forward) for a camera pitched down by
    ``pitch_deg`` and rolled by ``roll_deg`` about its optical axis."""
    p, r = math.radians(pitch_deg), math.radians(roll_deg)
    pitch = np.array([[1, 0, 0], [0, math.cos(p), math.sin(p)], [0, -math.sin(p), math.cos(p)]])
    roll = np.array([[math.cos(r), 0, math.sin(r)], [0, 1, 0], [-math.sin(r), 0, math.cos(r)]])
    return pitch @ roll @ LEVEL_FROM_OPTICAL
