"""geometry_msgs/TransformStamped <-> rigid motion."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from cog_ros.core.errors import InputError
from msg_adapters.header import header_stamp_ns
from msg_adapters.transform import rigid_to_transform, transform_to_rigid


def test_round_trip_keeps_rotation_translation_frames_and_stamp() -> None:
    r = Rotation.from_euler('xyz', [3.0, -20.0, 45.0], degrees=True).as_matrix()
    t = np.array([0.1, -0.2, 1.5])
    msg = rigid_to_transform(
        r, t, child_frame_id='cam_next', frame_id='cam', stamp_ns=1_500_000_000
    )
    assert (msg.header.frame_id, msg.child_frame_id) == ('cam', 'cam_next')
    assert header_stamp_ns(msg) == 1_500_000_000
    back_r, back_t = transform_to_rigid(msg)
    np.testing.assert_allclose(back_r, r, atol=1e-12)
    np.testing.assert_allclose(back_t, t)


def test_non_finite_motion_is_refused() -> None:
    with pytest.raises(InputError, match='finite'):
        rigid_to_transform(np.eye(3), [np.nan, 0, 0], child_frame_id='b', frame_id='a')
