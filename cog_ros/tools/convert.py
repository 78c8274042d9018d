"""``cog-ros convert``: SUN RGB-D and KITTI 2015 dataset files -> rosbag2 MCAP bags.

Stamps are synthetic and deterministic: frame i (in the order selected) is stamped
``(i + 1) * 1 s`` (KITTI's second frame ``_11`` 0.1 s later), so consecutive dataset frames are
1 s apart and a node never pairs frames from different scenes (see ``max_frame_gap_s``). A
``/dataset/frame`` std_msgs/String names the dataset frame at its stamp.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from rosbags.typesys import Stores, get_typestore
from scipy.spatial.transform import Rotation
from tqdm import tqdm

from cog_ros.core.datasets.kitti import (
    KittiFrame,
    find_kitti_frames,
    read_instance_map,
    read_kitti_frame,
)
from cog_ros.core.datasets.sunrgbd import (
    SunRgbdFrame,
    r_world_camera_from_r_tilt,
    zero_based_camera,
)
from cog_ros.core.datasets.sunrgbd_sources import sunrgbd_frame_sources
from cog_ros.core.errors import InputError
from cog_ros.core.synthetic.stereo_scenes import SyntheticStereoScene
from cog_ros.nodes.bagio import McapWriter
from cog_ros.tools.segmentation_source import check_segmentation_source, frame_instances
from msg_adapters.camera_info import pinhole_to_camera_info
from msg_adapters.flow import flow_to_image
from msg_adapters.header import make_header
from msg_adapters.image import array_to_image
from msg_adapters.imu import gravity_imu
from msg_adapters.markers import cuboids_to_marker_array, room_to_marker_array
from msg_adapters.strings import string_msg

SECOND_NS = 1_000_000_000
KITTI_DT_NS = 100_000_000
LEFT_FRAME = 'stereo_left_optical_frame'
RIGHT_FRAME = 'stereo_right_optical_frame'
COLOR_FRAME = 'camera_color_optical_frame'
UPRIGHT_FRAME = 'camera_upright'
SEGMENTATION_TOPIC = '/stereo/left/segmentation'

# KITTI ground truth -> topic (the estimate topics of scene_flow_node carry the same quantities).
KITTI_GT_TOPICS = {
    'disp_occ_0': '/ground_truth/disparity',
    'disp_noc_0': '/ground_truth/disparity_noc',
    'disp_occ_1': '/ground_truth/disparity_next',
    'disp_noc_1': '/ground_truth/disparity_next_noc',
    'flow_occ': '/ground_truth/flow',
    'flow_noc': '/ground_truth/flow_noc',
    'obj_map': '/ground_truth/obj_map',
}


def frame_stamp_ns(index: int) -> int:
    return (index + 1) * SECOND_NS


def select_frames(available: Sequence[str], wanted: Sequence[str] | None) -> list[str]:
    """The requested frames in the given order (all when ``wanted`` is None)."""
    if not wanted:
        return list(available)
    missing = [w for w in wanted if w not in available]
    if missing:
        raise InputError(f'frames {missing} not found; available: {list(available)}')
    return list(wanted)


def write_stereo_frame(
    writer: McapWriter,
    frame: KittiFrame | SyntheticStereoScene,
    name: str,
    stamp_ns: int,
    instances: Sequence[np.ndarray] = (),
) -> None:
    """One scene-flow frame (two stereo pairs + ground truth) in the KITTI bag layout;
    ``instances``: an instance map per stereo pair for ``/stereo/left/segmentation`` (none:
    no segmentation topic)."""
    writer.write('/dataset/frame', string_msg(name), stamp_ns)
    pairs = [(stamp_ns, frame.left_0, frame.right_0)]
    if frame.left_1 is not None and frame.right_1 is not None:
        pairs.append((stamp_ns + KITTI_DT_NS, frame.left_1, frame.right_1))
    if instances and len(instances) != len(pairs):
        raise InputError(f'{name}: expected {len(pairs)} instance maps, got {len(instances)}')
    for (t, _, _), ids in zip(pairs, instances, strict=False):
        header = make_header(t, LEFT_FRAME)
        image = array_to_image(ids.astype(np.uint16), '16UC1', header=header)
        writer.write(SEGMENTATION_TOPIC, image, t)
    for t, left, right in pairs:
        for side, image, camera, frame_id in (
            ('left', left, frame.stereo.left, LEFT_FRAME),
            ('right', right, frame.stereo.right, RIGHT_FRAME),
        ):
            header = make_header(t, frame_id)
            writer.write(
                f'/stereo/{side}/image_rect', array_to_image(image, 'rgb8', header=header), t
            )
            writer.write(
                f'/stereo/{side}/camera_info', pinhole_to_camera_info(camera, header=header), t
            )
    header = make_header(stamp_ns, LEFT_FRAME)
    for key, topic in KITTI_GT_TOPICS.items():
        value = frame.ground_truth.get(key)
        if value is None:
            continue
        if key.startswith('flow'):
            msg = flow_to_image(value.astype(np.float32), header=header)
        elif key == 'obj_map':
            msg = array_to_image(value.astype(np.uint8), 'mono8', header=header)
        else:
            msg = array_to_image(value.astype(np.float32), '32FC1', header=header)
        writer.write(topic, msg, stamp_ns)


def convert_kitti(
    root: Path,
    out: Path,
    *,
    frames: Sequence[str] | None = None,
    calib: Path | None = None,
    segmentation: str | Path | None = None,
    progress: bool = True,
) -> list[str]:
    """Write KITTI 2015 scene-flow frames to ``out`` (.mcap); returns the frame ids written.

    ``segmentation`` (gt or a folder, as ``eval sceneflow --segmentation``) adds a 16UC1
    ``/stereo/left/segmentation`` to every stereo pair, for ``scene_flow_node`` with
    ``use_segmentation``: the reference pair's map (``obj_map`` or ``<frame>_10.png``) and the
    second pair's ``<frame>_11.png`` from a folder, else an empty map (the node uses the map of
    a pair's reference frame only, so the second map never reaches the cascade).
    """
    selected = select_frames(find_kitti_frames(root), frames)
    if not selected:
        raise InputError(f'no KITTI frames (image_2/*_10.png + image_3) found under {root}')
    if segmentation is not None:
        check_segmentation_source(segmentation, 'cascade')
        if str(segmentation) == 'motion':
            raise InputError('--segmentation: the converter writes gt or a folder, not motion')
    with McapWriter(out) as writer:
        for index, frame_id in enumerate(tqdm(selected, desc='kitti', disable=not progress)):
            frame = read_kitti_frame(root, frame_id, calib_fallback=calib)
            maps = () if segmentation is None else _pair_instances(frame, segmentation)
            write_stereo_frame(writer, frame, frame_id, frame_stamp_ns(index), maps)
    return selected


def _pair_instances(frame: KittiFrame, source: str | Path) -> tuple[np.ndarray, ...]:
    """The instance map of each stereo pair of ``frame`` (see :func:`convert_kitti`)."""
    first = frame_instances(frame, source)
    assert first is not None  # motion is refused before
    if frame.left_1 is None:
        return (first,)
    second_path = Path(source) / f'{frame.frame_id}_11.png'
    if str(source) != 'gt' and second_path.is_file():
        return first, read_instance_map(second_path, frame.left_1.shape[:2])
    return first, np.zeros(frame.left_1.shape[:2], dtype=np.int32)


def _tf_static_raw(r_world_camera: np.ndarray, stamp_ns: int) -> bytes:
    """A tf2_msgs/TFMessage camera_upright -> camera_color_optical_frame (rosbags types:
    tf2_msgs has no rclpy wheel, but bags and RViz understand it)."""
    store = get_typestore(Stores.ROS2_JAZZY)
    types = store.types
    x, y, z, w = Rotation.from_matrix(r_world_camera).as_quat()
    stamp = types['builtin_interfaces/msg/Time'](
        sec=stamp_ns // SECOND_NS, nanosec=stamp_ns % SECOND_NS
    )
    transform = types['geometry_msgs/msg/TransformStamped'](
        header=types['std_msgs/msg/Header'](stamp=stamp, frame_id=UPRIGHT_FRAME),
        child_frame_id=COLOR_FRAME,
        transform=types['geometry_msgs/msg/Transform'](
            translation=types['geometry_msgs/msg/Vector3'](x=0.0, y=0.0, z=0.0),
            rotation=types['geometry_msgs/msg/Quaternion'](x=x, y=y, z=z, w=w),
        ),
    )
    message = types['tf2_msgs/msg/TFMessage'](transforms=[transform])
    return bytes(store.serialize_cdr(message, 'tf2_msgs/msg/TFMessage'))


def write_sunrgbd_frame_messages(
    writer: McapWriter, frame: SunRgbdFrame, name: str, stamp_ns: int
) -> None:
    """One RGB-D frame in the SUN RGB-D bag layout (module docstring of ``cog-ros convert``):
    frame name, IMU, images, camera infos, ``/tf_static``, ground-truth boxes and layout."""
    header = make_header(stamp_ns, COLOR_FRAME)
    writer.write('/dataset/frame', string_msg(name), stamp_ns)
    # Gravity first: a node that needs it has it when the images of this stamp arrive.
    r_world_camera = r_world_camera_from_r_tilt(frame.r_tilt)
    writer.write('/camera/imu', gravity_imu(r_world_camera, header=header), stamp_ns)
    writer.write(
        '/camera/color/image_raw', array_to_image(frame.rgb, 'rgb8', header=header), stamp_ns
    )
    writer.write(
        '/camera/depth/image_raw', array_to_image(frame.depth_mm, '16UC1', header=header), stamp_ns
    )
    # CameraInfo puts the first pixel centre at 0, SUN RGB-D's K at 1.
    info = pinhole_to_camera_info(zero_based_camera(frame.camera), header=header)
    writer.write('/camera/color/camera_info', info, stamp_ns)
    writer.write('/camera/depth/camera_info', info, stamp_ns)
    writer.write_raw(
        '/tf_static', 'tf2_msgs/msg/TFMessage', stamp_ns, _tf_static_raw(r_world_camera, stamp_ns)
    )
    upright = make_header(stamp_ns, UPRIGHT_FRAME)
    writer.write(
        '/ground_truth/cuboids', cuboids_to_marker_array(frame.objects, header=upright), stamp_ns
    )
    if frame.layout is not None:
        writer.write(
            '/ground_truth/layout', room_to_marker_array(frame.layout, header=upright), stamp_ns
        )


def convert_sunrgbd(
    root: Path,
    out: Path,
    *,
    frames: Sequence[str] | None = None,
    progress: bool = True,
) -> list[str]:
    """Write the SUN RGB-D frames under ``root`` (every form ``sunrgbd_frame_sources`` reads;
    VoteNet-processed points become depth images) to ``out`` (.mcap). ``frames`` may name a frame
    by its full name or by its last path component when that is unambiguous."""
    sources = sunrgbd_frame_sources(root)
    by_name: dict[str, list[str]] = {}
    for name in sources:
        by_name.setdefault(name.split('/')[-1], []).append(name)

    def full_name(frame: str) -> str:
        matches = [frame] if frame in sources else by_name.get(frame, [frame])
        if len(matches) > 1:
            raise InputError(f'frame {frame!r} is ambiguous: {matches}; give its full name')
        return matches[0]

    wanted = None if not frames else [full_name(f) for f in frames]
    selected = select_frames(list(sources), wanted)
    with McapWriter(out) as writer:
        for index, name in enumerate(tqdm(selected, desc='sunrgbd', disable=not progress)):
            write_sunrgbd_frame_messages(writer, sources[name](), name, frame_stamp_ns(index))
    return selected
