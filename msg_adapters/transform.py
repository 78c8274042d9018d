"""geometry_msgs/TransformStamped <-> a rigid motion (rotation matrix + translation).

A TransformStamped gives the pose of ``child_frame_id`` in ``header.frame_id``: a point with
coordinates X_child in the child frame has coordinates ``r @ X_child + t`` in the parent frame.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from geometry_msgs.msg import Quaternion, Transform, TransformStamped, Vector3
from scipy.spatial.transform import Rotation

from cog_ros.core.errors import InputError, check_shape
from msg_adapters.header import resolve_header


def rigid_to_transform(
    r_parent_child: np.ndarray,
    t_parent_child: np.ndarray,
    *,
    child_frame_id: str,
    header: Any | None = None,
    frame_id: str = '',
    stamp_ns: int = 0,
) -> TransformStamped:
    """The TransformStamped of X_parent = r @ X_child + t."""
    r = np.asarray(r_parent_child, dtype=np.float64)
    t = np.asarray(t_parent_child, dtype=np.float64).reshape(-1)
    check_shape('r_parent_child', r, (3, 3))
    check_shape('t_parent_child', t, (3,))
    if not (np.isfinite(r).all() and np.isfinite(t).all()):
        raise InputError('a transform needs finite rotation and translation values')
    x, y, z, w = Rotation.from_matrix(r).as_quat()
    return TransformStamped(
        header=resolve_header(header, frame_id, stamp_ns),
        child_frame_id=child_frame_id,
        transform=Transform(
            translation=Vector3(x=float(t[0]), y=float(t[1]), z=float(t[2])),
            rotation=Quaternion(x=float(x), y=float(y), z=float(z), w=float(w)),
        ),
    )


def transform_to_rigid(msg: Any) -> tuple[np.ndarray, np.ndarray]:
    """(r, t) of a TransformStamped (rclpy or rosbags): X_parent = r @ X_child + t."""
    q = msg.transform.rotation
    v = msg.transform.translation
    quaternion = np.array([q.x, q.y, q.z, q.w], dtype=np.float64)
    if not np.isfinite(quaternion).all() or np.linalg.norm(quaternion) < 1e-6:
        raise InputError(f'TransformStamped rotation is not a quaternion: {quaternion.tolist()}')
    return Rotation.from_quat(quaternion).as_matrix(), np.array([v.x, v.y, v.z], dtype=np.float64)
