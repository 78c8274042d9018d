"""Inputs for node tests: small valid frames for each node and a rig that feeds one node.

Frames come from the bundled demo bags (``bags/``), so the tests need no shared data.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from ros_harness import Collector, spin_until
from sensor_msgs.msg import CameraInfo, Image, Imu

from cog_ros.core.camera import PinholeCamera
from cog_ros.nodes.bagio import read_raw_messages
from msg_adapters.camera_info import camera_info_to_pinhole, pinhole_to_camera_info
from msg_adapters.header import make_header
from msg_adapters.image import array_to_image, image_to_array

BAGS = Path(__file__).resolve().parents[2] / 'bags'
INDOOR_FRAME = 'camera_color_optical_frame'


def scaled_camera(camera: PinholeCamera, width_px: int, height_px: int) -> PinholeCamera:
    sx, sy = width_px / camera.width_px, height_px / camera.height_px
    scale = np.diag([sx, sy, 1.0])
    return PinholeCamera(
        width_px=width_px, height_px=height_px, k=scale @ camera.k, p=scale @ camera.p
    )


def indoor_arrays(width_px: int = 182) -> dict[str, Any]:
    """The first demo_indoor frame resized to ``width_px``: rgb, depth_mm, camera, imu msg."""
    wanted = {
        '/camera/color/image_raw',
        '/camera/depth/image_raw',
        '/camera/color/camera_info',
        '/camera/imu',
    }
    first: dict[str, Any] = {}
    for message in read_raw_messages(BAGS / 'demo_indoor.mcap', sorted(wanted)):
        first.setdefault(message.topic, message.decode())
    camera = camera_info_to_pinhole(first['/camera/color/camera_info'])
    height_px = round(camera.height_px * width_px / camera.width_px)
    size = (width_px, height_px)
    rgb = image_to_array(first['/camera/color/image_raw'])
    depth = image_to_array(first['/camera/depth/image_raw'])
    return {
        'rgb': cv2.resize(np.ascontiguousarray(rgb), size, interpolation=cv2.INTER_AREA),
        'depth_mm': cv2.resize(np.ascontiguousarray(depth), size, interpolation=cv2.INTER_NEAREST),
        'camera': scaled_camera(camera, width_px, height_px),
        'imu': first['/camera/imu'],
    }


def indoor_messages(arrays: dict[str, Any], stamp_ns: int) -> dict[str, Any]:
    """Relative topic -> message for cog_detector and layout_node (both camera infos)."""
    header = make_header(stamp_ns, INDOOR_FRAME)
    imu = copy.deepcopy(arrays['imu'])
    imu.header = make_header(stamp_ns, INDOOR_FRAME)
    info = pinhole_to_camera_info(arrays['camera'], header=header)
    return {
        'imu': imu,
        'color/image_raw': array_to_image(arrays['rgb'], 'rgb8', header=header),
        'depth/image_raw': array_to_image(arrays['depth_mm'], '16UC1', header=header),
        'color/camera_info': info,
        'depth/camera_info': copy.deepcopy(info),
    }


def stereo_arrays(width_px: int = 96) -> dict[str, Any]:
    """The first demo_stereo pair (t and t + 0.1 s) resized to ``width_px``."""
    messages: dict[str, list] = {}
    topics = ['/stereo/left/image_rect', '/stereo/right/image_rect', '/stereo/left/camera_info']
    topics.append('/stereo/right/camera_info')
    for message in read_raw_messages(BAGS / 'demo_stereo.mcap', topics):
        messages.setdefault(message.topic, []).append(message.decode())
    left_info = messages['/stereo/left/camera_info'][0]
    right_info = messages['/stereo/right/camera_info'][0]
    camera = camera_info_to_pinhole(left_info)
    height_px = round(camera.height_px * width_px / camera.width_px)
    size = (width_px, height_px)

    def resized(topic: str, index: int) -> np.ndarray:
        image = np.ascontiguousarray(image_to_array(messages[topic][index]))
        return cv2.resize(image, size, interpolation=cv2.INTER_AREA)

    return {
        'left': [resized('/stereo/left/image_rect', i) for i in (0, 1)],
        'right': [resized('/stereo/right/image_rect', i) for i in (0, 1)],
        'left_camera': scaled_camera(camera, width_px, height_px),
        'right_camera': scaled_camera(camera_info_to_pinhole(right_info), width_px, height_px),
    }


def stereo_messages(arrays: dict[str, Any], which: int, stamp_ns: int) -> dict[str, Any]:
    header = make_header(stamp_ns, 'stereo_left_optical_frame')
    return {
        'left/image_rect': array_to_image(arrays['left'][which], 'rgb8', header=header),
        'right/image_rect': array_to_image(arrays['right'][which], 'rgb8', header=header),
        'left/camera_info': pinhole_to_camera_info(arrays['left_camera'], header=header),
        'right/camera_info': pinhole_to_camera_info(arrays['right_camera'], header=header),
    }


class NodeRig:
    """One node under test, plus a tester node that publishes its inputs and collects its
    outputs and /diagnostics (one Context + executor per test: ros_harness.ros_context)."""

    def __init__(
        self,
        executor: Any,
        node: Any,
        namespace: str,
        inputs: dict[str, type],
        outputs: dict[str, type],
    ) -> None:
        self.node, self.executor, self.namespace = node, executor, namespace
        self.tester = Node('tester', context=node.context)
        self.pubs = {  # only the topics this node subscribes to
            t: self.tester.create_publisher(m, f'{namespace}/{t}', 10)
            for t, m in inputs.items()
            if f'{namespace}/{t}' in node.input_topics
        }
        topics = {f'{namespace}/{t}': m for t, m in outputs.items()}
        self.out = Collector(self.tester, {**topics, '/diagnostics': DiagnosticArray})
        executor.add_node(node)
        executor.add_node(self.tester)
        assert spin_until(
            executor,
            lambda: (
                all(p.get_subscription_count() >= 1 for p in self.pubs.values())
                and all(
                    p.get_subscription_count() >= 1
                    for p in node.output_publishers
                    if p.topic_name in topics
                )
            ),
        ), 'no DDS matching'

    def send(self, messages: dict[str, Any]) -> None:
        """Publish each message (in the given order) and wait until the node handled it."""
        for topic, msg in messages.items():
            if topic not in self.pubs:
                continue
            before = self.node.handled[f'{self.namespace}/{topic}']
            self.pubs[topic].publish(msg)
            assert spin_until(
                self.executor,
                lambda topic=topic, before=before: (
                    self.node.handled[f'{self.namespace}/{topic}'] > before
                ),
            ), f'{topic} was never handled'
        # Sensor mode computes on a worker thread: wait for it, so no set supersedes another.
        assert spin_until(self.executor, self.node.idle, timeout_s=60.0), 'node never idle'

    def received(self, topic: str) -> list:
        return self.out.messages[f'{self.namespace}/{topic}']

    def wait_for(self, topic: str, count: int, timeout_s: float = 20.0) -> None:
        assert spin_until(self.executor, lambda: len(self.received(topic)) >= count, timeout_s), (
            f'{topic}: {len(self.received(topic))} of {count} messages; '
            f'rejected: {dict(self.node.rejected)}'
        )

    def wait_until(self, done: Callable[[], bool], timeout_s: float = 20.0) -> bool:
        return spin_until(self.executor, done, timeout_s)

    def diagnostics(self) -> dict[str, str]:
        """Key/values of the newest /diagnostics status of the node under test."""
        name = self.node.get_fully_qualified_name()
        for msg in reversed(self.out.messages['/diagnostics']):
            for status in msg.status:
                if status.name == name:
                    return {v.key: v.value for v in status.values}
        return {}


INDOOR_INPUTS = {
    'imu': Imu,
    'color/image_raw': Image,
    'depth/image_raw': Image,
    'color/camera_info': CameraInfo,
    'depth/camera_info': CameraInfo,
}
STEREO_INPUTS = {
    'left/image_rect': Image,
    'right/image_rect': Image,
    'left/camera_info': CameraInfo,
    'right/camera_info': CameraInfo,
}
