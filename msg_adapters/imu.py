"""sensor_msgs/Imu carrying a camera's gravity direction (SUN RGB-D's Rtilt)."""

from __future__ import annotations

from typing import Any

import numpy as np
from geometry_msgs.msg import Quaternion, Vector3
from scipy.spatial.transform import Rotation
from sensor_msgs.msg import Imu

from cog_ros.core.errors import check_shape
from msg_adapters.header import resolve_header

STANDARD_GRAVITY_MPS2 = 9.80665


def gravity_imu(
    r_world_camera: np.ndarray,
    *,
    header: Any | None = None,
    frame_id: str = '',
    stamp_ns: int = 0,
) -> Imu:
    """An Imu message at rest for a camera whose orientation in a z-up world is ``r_world_camera``.

    ``orientation`` is that rotation (camera frame -> world frame, REP 145), and
    ``linear_acceleration`` is what an accelerometer at rest measures: +g along world up,
    expressed in the camera frame. Angular velocity is unknown (covariance[0] = -1).
    """
    check_shape('r_world_camera', np.asarray(r_world_camera), (3, 3))
    rotation = Rotation.from_matrix(r_world_camera)
    x, y, z, w = rotation.as_quat()
    up_in_camera = rotation.inv().apply([0.0, 0.0, STANDARD_GRAVITY_MPS2])
    msg = Imu(header=resolve_header(header, frame_id, stamp_ns))
    msg.orientation = Quaternion(x=float(x), y=float(y), z=float(z), w=float(w))
    msg.linear_acceleration = Vector3(
        x=float(up_in_camera[0]), y=float(up_in_camera[1]), z=float(up_in_camera[2])
    )
    covariance = [0.0] * 9
    covariance[0] = -1.0
    msg.angular_velocity_covariance = covariance
    return msg


def imu_to_r_world_camera(msg: Any) -> np.ndarray:
    """(3, 3) camera -> world rotation from an Imu orientation (inverse of :func:`gravity_imu`)."""
    q = msg.orientation
    return Rotation.from_quat([q.x, q.y, q.z, q.w]).as_matrix()
