"""Converted bags decode back to the dataset's pixels, intrinsics, boxes and layout."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore
from scipy.spatial.transform import Rotation

from cog_ros.core.datasets.kitti import read_kitti_frame
from cog_ros.core.datasets.sunrgbd import (
    find_sunrgbd_frames,
    read_sunrgbd_frame,
    zero_based_camera,
)
from cog_ros.core.datasets.sunrgbd_processed import read_processed_frame
from cog_ros.core.datasets.sunrgbd_votenet_rgbd import read_votenet_rgbd_frame
from cog_ros.core.errors import DatasetError, InputError
from cog_ros.nodes.bagio import read_raw_messages
from cog_ros.tools.convert import convert_kitti, convert_sunrgbd
from msg_adapters.camera_info import camera_info_to_pinhole, camera_infos_to_stereo
from msg_adapters.flow import image_to_flow
from msg_adapters.image import image_to_array
from msg_adapters.imu import imu_to_r_world_camera
from msg_adapters.markers import marker_array_to_cuboids, marker_array_to_room

DATA = Path(__file__).resolve().parents[2].parent / 'shared' / 'data'
KITTI = DATA / 'kitti_scene_flow_2015'
SUN = DATA / 'sunrgbd' / 'SUNRGBD'


def _by_topic(bag: Path) -> dict[str, list]:
    out: dict[str, list] = {}
    store = get_typestore(Stores.ROS2_JAZZY)
    for message in read_raw_messages(bag):
        if message.msgtype == 'tf2_msgs/msg/TFMessage':  # no rclpy type: decode with rosbags
            decoded = store.deserialize_cdr(message.raw, message.msgtype)
        else:
            decoded = message.decode()
        out.setdefault(message.topic, []).append(decoded)
    return out


def test_kitti_bag_round_trip(tmp_path: Path) -> None:
    bag = tmp_path / 'k.mcap'
    assert convert_kitti(KITTI, bag, progress=False) == ['000002', '000003']
    topics = _by_topic(bag)
    assert [m.data for m in topics['/dataset/frame']] == ['000002', '000003']
    assert len(topics['/stereo/left/image_rect']) == 4  # _10 and _11 of each frame
    frame = read_kitti_frame(KITTI, '000003')
    np.testing.assert_array_equal(
        image_to_array(topics['/stereo/left/image_rect'][2]), frame.left_0
    )
    np.testing.assert_array_equal(
        image_to_array(topics['/stereo/right/image_rect'][3]), frame.right_1
    )
    stereo = camera_infos_to_stereo(
        topics['/stereo/left/camera_info'][0], topics['/stereo/right/camera_info'][0]
    )
    assert stereo.baseline_m == pytest.approx(0.5327, abs=1e-3)
    assert stereo.focal_px == pytest.approx(721.5377)
    stamps = [
        m.header.stamp.sec * 10**9 + m.header.stamp.nanosec
        for m in topics['/stereo/left/image_rect']
    ]
    assert stamps == [1_000_000_000, 1_100_000_000, 2_000_000_000, 2_100_000_000]
    np.testing.assert_array_equal(
        image_to_array(topics['/ground_truth/disparity'][1]), frame.ground_truth['disp_occ_0']
    )
    np.testing.assert_array_equal(
        image_to_flow(topics['/ground_truth/flow'][1]), frame.ground_truth['flow_occ']
    )


def test_partial_kitti_frame_needs_calibration(tmp_path: Path) -> None:
    partial = DATA / 'kitti_scene_flow_2015_partial'
    with pytest.raises(DatasetError, match='calib'):
        convert_kitti(partial, tmp_path / 'p.mcap', progress=False)
    assert list(tmp_path.iterdir()) == []  # nothing half-written is left behind
    calib = KITTI / 'training' / 'calib_cam_to_cam' / '000002.txt'
    convert_kitti(partial, tmp_path / 'p.mcap', calib=calib, progress=False)
    topics = _by_topic(tmp_path / 'p.mcap')
    assert len(topics['/stereo/left/image_rect']) == 1 and '/ground_truth/flow' not in topics


def test_unknown_frame_is_rejected(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="frames \\['999999'\\] not found"):
        convert_kitti(KITTI, tmp_path / 'x.mcap', frames=['999999'], progress=False)


def test_sunrgbd_bag_round_trip(tmp_path: Path) -> None:
    bag = tmp_path / 's.mcap'
    names = convert_sunrgbd(SUN, bag, progress=False)
    assert len(names) == 2
    topics = _by_topic(bag)
    index = next(i for i, n in enumerate(names) if n.endswith('img_0063'))
    folder = next(f for f in find_sunrgbd_frames(SUN) if f.name == 'img_0063')
    frame = read_sunrgbd_frame(folder)
    np.testing.assert_array_equal(
        image_to_array(topics['/camera/color/image_raw'][index]), frame.rgb
    )
    depth_msg = topics['/camera/depth/image_raw'][index]
    assert depth_msg.encoding == '16UC1'
    np.testing.assert_array_equal(image_to_array(depth_msg), frame.depth_mm)
    camera = camera_info_to_pinhole(topics['/camera/color/camera_info'][index])
    np.testing.assert_allclose(camera.k[:, :2], frame.camera.k[:, :2])
    np.testing.assert_allclose(camera.k[:2, 2], frame.camera.k[:2, 2] - 1.0)  # 0-based pixels
    r_world_camera = imu_to_r_world_camera(topics['/camera/imu'][index])
    optical_to_upright = np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]])
    np.testing.assert_allclose(r_world_camera, frame.r_tilt @ optical_to_upright, atol=2e-5)
    accel = topics['/camera/imu'][index].linear_acceleration
    up = frame.r_tilt.T @ np.array([0, 0, 1.0])
    np.testing.assert_allclose(
        optical_to_upright @ np.array([accel.x, accel.y, accel.z]) / 9.80665, up, atol=2e-5
    )
    boxes = marker_array_to_cuboids(topics['/ground_truth/cuboids'][0])
    assert sorted(b.category for b in boxes) == sorted(o.category for o in frame.objects)
    for box in frame.objects:
        match = min(boxes, key=lambda b: np.linalg.norm(b.center_m - box.center_m))
        np.testing.assert_allclose(match.center_m, box.center_m, atol=1e-6)
        np.testing.assert_allclose(match.size_m, box.size_m, atol=1e-6)
    room = marker_array_to_room(topics['/ground_truth/layout'][0])
    assert room.floor_z_m == pytest.approx(frame.layout.floor_z_m)
    transform = topics['/tf_static'][index].transforms[0]
    assert (transform.header.frame_id, transform.child_frame_id) == (
        'camera_upright',
        'camera_color_optical_frame',
    )
    q = transform.transform.rotation
    np.testing.assert_allclose(
        Rotation.from_quat([q.x, q.y, q.z, q.w]).as_matrix(), r_world_camera, atol=2e-5
    )


def test_processed_sunrgbd_frames_convert_with_their_points(tmp_path: Path) -> None:
    root = DATA / 'sunrgbd' / 'processed_votenet_mmdet3d'
    bag = tmp_path / 'p.mcap'
    names = convert_sunrgbd(root, bag, frames=['000003'], progress=False)
    assert names == ['sunrgbd_trainval/000003']
    topics = _by_topic(bag)
    frame = read_processed_frame(root, '000003')
    depth = image_to_array(topics['/camera/depth/image_raw'][0])
    assert depth.shape == frame.rgb.shape[:2] and (depth > 0).mean() > 0.5
    boxes = marker_array_to_cuboids(topics['/ground_truth/cuboids'][0])
    assert sorted(b.category for b in boxes) == sorted(o.category for o in frame.objects)
    assert '/ground_truth/layout' not in topics  # the processed form has no room layout


def test_votenet_rgbd_frames_convert_with_rescaled_xtion_intrinsics(tmp_path: Path) -> None:
    root, bag = DATA / 'sunrgbd' / 'votenet_rgbd', tmp_path / 'v.mcap'
    if not root.is_dir():
        pytest.skip(f'{root} not present')
    names = convert_sunrgbd(root, bag, frames=['000001', '002839'], progress=False)
    assert names == ['votenet_rgbd/000001', 'votenet_rgbd/002839']
    topics = _by_topic(bag)
    for index, frame_id in enumerate(['000001', '002839']):
        frame = read_votenet_rgbd_frame(root, frame_id)
        info = camera_info_to_pinhole(topics['/camera/color/camera_info'][index])
        np.testing.assert_allclose(info.k, zero_based_camera(frame.camera).k, atol=1e-9)
        depth = image_to_array(topics['/camera/depth/image_raw'][index])
        np.testing.assert_array_equal(depth[..., 0] if depth.ndim == 3 else depth, frame.depth_mm)
    boxes = marker_array_to_cuboids(topics['/ground_truth/cuboids'][0])
    assert sorted(b.category for b in boxes) == ['bed', 'dresser', 'night_stand']
    # A last path component shared by two frames must be spelled out.
    with pytest.raises(InputError, match="'000001' is ambiguous"):
        convert_sunrgbd(DATA / 'sunrgbd', tmp_path / 'a.mcap', frames=['000001'], progress=False)
    assert not (tmp_path / 'a.mcap').exists()
