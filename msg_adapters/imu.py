"""sensor_msgs/Imu carrying a camera's gravity direction (SUN RGB-D's Rtilt).

The read side checks the orientation before any rotation maths: an Imu without an orientation
estimate (REP 145: ``orientation_covariance[0] == -1``) or with a quaternion that is not finite
or not of unit norm (zero, NaN, inf, denormal, unnormalised) raises MessageContentError with
reason ``imu_no_orientation`` / ``imu_bad_quaternion``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from geometry_msgs.msg import Quaternion, Vector3
from scipy.spatial.transform import Rotation
from sensor_msgs.msg import Imu

from cog_ros.core.errors import check_shape
from msg_adapters.errors import MessageContentError
from msg_adapters.header import resolve_header

STANDARD_GRAVITY_MPS2 = 9.80665
# Drivers publish normalised quaternions; float32 rounding is far below this.
QUATERNION_NORM_TOLERANCE = 1e-2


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


def imu_orientation_quaternion(msg: Any) -> np.ndarray:
    """The unit (x, y, z, w) orientation of an Imu, checked (module docstring).

    Raises:
        MessageContentError: reason ``imu_no_orientation`` or ``imu_bad_quaternion``.
    """
    covariance = np.asarray(getattr(msg, 'orientation_covariance', [0.0]), np.float64)
    if covariance.size and covariance.reshape(-1)[0] == -1.0:
        raise MessageContentError(
            'Imu has no orientation estimate (orientation_covariance[0] = -1, REP 145)',
            reason='imu_no_orientation',
        )
    q = msg.orientation
    with np.errstate(all='ignore'):
        quaternion = np.array([q.x, q.y, q.z, q.w], np.float64)
        norm = float(np.sqrt(np.sum(quaternion * quaternion)))
    if not np.all(np.isfinite(quaternion)) or not abs(norm - 1.0) <= QUATERNION_NORM_TOLERANCE:
        raise MessageContentError(
            f'Imu orientation is not a unit quaternion: (x, y, z, w) = {quaternion.tolist()}, '
            f'norm {norm:.6g}',
            reason='imu_bad_quaternion',
        )
    return quaternion / norm


def imu_to_r_world_camera(msg: Any) -> np.ndarray:
    """(3, 3) camera -> world rotation from an Imu orientation (inverse of :func:`gravity_imu`).

    Raises:
        MessageContentError: the orientation is missing or not a unit quaternion.
    """
    return Rotation.from_quat(imu_orientation_quaternion(msg)).as_matrix()
