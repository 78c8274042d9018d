"""Gravity for a node: the latest IMU orientation, or fixed camera angles."""

from __future__ import annotations

import numpy as np
from sensor_msgs.msg import Imu

from cog_ros.core.errors import InputError
from cog_ros.core.gravity import GravityParams, r_world_camera_from_angles
from msg_adapters.header import header_stamp_ns
from msg_adapters.imu import imu_to_r_world_camera


class GravityTracker:
    """Keeps the latest Imu and answers the camera orientation for an image stamp."""

    def __init__(self, params: GravityParams) -> None:
        self._params = params
        self._imu: Imu | None = None

    def on_imu(self, msg: Imu) -> None:
        self._imu = msg

    def r_world_camera(self, stamp_ns: int) -> np.ndarray:
        """(3, 3) optical -> z-up rotation; InputError when no usable IMU orientation exists."""
        params = self._params
        if not params.use_imu:
            return r_world_camera_from_angles(params.camera_pitch_deg, params.camera_roll_deg)
        if self._imu is None:
            raise InputError(
                'no imu message received yet: gravity unknown (or set gravity.use_imu false)'
            )
        age_s = abs(stamp_ns - header_stamp_ns(self._imu)) * 1e-9
        if age_s > params.max_imu_age_s:
            raise InputError(
                f'latest imu is {age_s:.2f} s from the image '
                f'(gravity.max_imu_age_s={params.max_imu_age_s})'
            )
        return imu_to_r_world_camera(self._imu)
