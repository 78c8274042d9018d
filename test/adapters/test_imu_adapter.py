"""Imu orientations are checked before any rotation maths: bad quaternions raise with a reason."""

from __future__ import annotations

import math

import numpy as np
import pytest
from sensor_msgs.msg import Imu

import msg_adapters.imu as imu_module
from cog_ros.core.gravity import GravityParams, r_world_camera_from_angles
from cog_ros.nodes.gravity import GravityTracker
from msg_adapters.errors import MessageContentError
from msg_adapters.imu import gravity_imu, imu_orientation_quaternion, imu_to_r_world_camera

R = r_world_camera_from_angles(12.0, -3.0)


def _imu(xyzw, stamp_ns: int = 1_000_000_000) -> Imu:
    msg = gravity_imu(R, stamp_ns=stamp_ns)
    msg.orientation.x, msg.orientation.y, msg.orientation.z, msg.orientation.w = xyzw
    return msg


@pytest.mark.parametrize(
    'xyzw',
    [
        (0.0, 0.0, 0.0, 0.0),
        (math.nan, 0.0, 0.0, 1.0),
        (0.0, 0.0, math.inf, 1.0),
        (-math.inf, -math.inf, 0.0, 0.0),
        (1e-310, 1e-310, 1e-310, 1e-310),  # denormal
        (5e-324, 0.0, 0.0, 0.0),
        (0.0, 0.0, 0.0, 1.1),  # 10 % off unit norm
        (1e300, 1e300, 1e300, 1e300),  # the norm overflows
    ],
)
def test_bad_quaternions_never_reach_scipy(xyzw, monkeypatch) -> None:
    def refuse(*_):
        raise AssertionError('scipy was called')

    monkeypatch.setattr(imu_module.Rotation, 'from_quat', refuse)
    with pytest.raises(MessageContentError, match='not a unit quaternion') as error:
        imu_to_r_world_camera(_imu(xyzw))
    assert error.value.reason == 'imu_bad_quaternion'


def test_no_orientation_estimate_is_its_own_reason() -> None:
    msg = gravity_imu(R)
    msg.orientation_covariance[0] = -1.0
    with pytest.raises(MessageContentError, match='REP 145') as error:
        imu_orientation_quaternion(msg)
    assert error.value.reason == 'imu_no_orientation'


def test_nearly_unit_quaternions_are_normalised() -> None:
    msg = gravity_imu(R)
    q = msg.orientation
    q.x, q.y, q.z, q.w = (v * 1.005 for v in (q.x, q.y, q.z, q.w))
    np.testing.assert_allclose(imu_to_r_world_camera(msg), R, atol=1e-12)
    assert np.linalg.norm(imu_orientation_quaternion(msg)) == pytest.approx(1.0)


def test_gravity_tracker_keeps_the_last_good_orientation() -> None:
    tracker = GravityTracker(GravityParams(max_imu_age_s=1.0))
    with pytest.raises(MessageContentError) as error:
        tracker.r_world_camera(0)
    assert error.value.reason == 'no_imu'
    tracker.on_imu(gravity_imu(R, stamp_ns=1_000_000_000))
    with pytest.raises(MessageContentError):
        tracker.on_imu(_imu((0.0, 0.0, 0.0, 0.0), stamp_ns=1_500_000_000))
    np.testing.assert_allclose(tracker.r_world_camera(1_900_000_000), R, atol=1e-12)
    with pytest.raises(MessageContentError, match=r'1\.50 s from the image') as error:
        tracker.r_world_camera(2_500_000_000)
    assert error.value.reason == 'imu_too_old'
