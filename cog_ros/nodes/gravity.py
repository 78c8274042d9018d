"""Gravity for a node: the latest valid IMU orientation, or fixed camera angles."""

from __future__ import annotations

import numpy as np
from sensor_msgs.msg import Imu

from cog_ros.core.gravity import GravityParams, r_world_camera_from_angles
from msg_adapters.errors import MessageContentError
from msg_adapters.header import header_stamp_ns
from msg_adapters.imu import imu_to_r_world_camera


class GravityTracker:
    """Keeps the latest usable Imu orientation and answers it for an image stamp.

    Each Imu is checked on receipt (:func:`msg_adapters.imu.imu_orientation_quaternion`): a bad
    one raises (the node counts it with its reason) and the previous good one stays in use.
    """

    def __init__(self, params: GravityParams) -> None:
        self._params = params
        self._latest: tuple[int, np.ndarray] | None = None

    def on_imu(self, msg: Imu) -> None:
        stamp_ns = header_stamp_ns(msg)
        self._latest = (stamp_ns, imu_to_r_world_camera(msg))

    def r_world_camera(self, stamp_ns: int) -> np.ndarray:
        """(3, 3) optical -> z-up rotation; MessageContentError (reason ``no_imu`` or
        ``imu_too_old``) when no usable IMU orientation exists."""
        params = self._params
        if not params.use_imu:
            return r_world_camera_from_angles(params.camera_pitch_deg, params.camera_roll_deg)
        if self._latest is None:
            raise MessageContentError(
                'no usable imu message received yet: gravity unknown '
                '(or set gravity.use_imu false)',
                reason='no_imu',
            )
        imu_stamp_ns, rotation = self._latest
        age_s = abs(stamp_ns - imu_stamp_ns) * 1e-9
        if age_s > params.max_imu_age_s:
            raise MessageContentError(
                f'latest usable imu is {age_s:.2f} s from the image '
                f'(gravity.max_imu_age_s={params.max_imu_age_s})',
                reason='imu_too_old',
            )
        return rotation.copy()
