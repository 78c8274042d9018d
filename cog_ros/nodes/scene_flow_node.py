"""``scene_flow_node``: stereo disparity and optical flow from a rectified stereo camera.

Subscribes (relative, remappable; sensor-data QoS): ``left/image_rect``, ``right/image_rect``
(rgb8, bgr8 or mono8), ``left/camera_info``, ``right/camera_info`` — the four synchronized
exactly or approximately (``sync.*`` parameters).

Publishes for every synchronized stereo frame t:
- ``disparity`` (stereo_msgs/DisparityImage, stereo_image_proc conventions), stamped t;
- ``disparity_color`` (rgb8 view), when ``publish_color``.
And, once frame t+1 has arrived (at most ``max_frame_gap_s`` later), stamped with frame t (the
reference frame, as KITTI):
- ``flow`` (32FC2 Image, u/v in pixels from left t to left t+1);
- ``flow_color`` (rgb8 colour-wheel view), when ``publish_color``;
- ``disparity_next`` (DisparityImage): the disparity of pair t+1 sampled at p + flow(p), i.e. at
  the reference pixel (KITTI's ``disp_1``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from sensor_msgs.msg import CameraInfo, Image
from stereo_msgs.msg import DisparityImage

from cog_ros.core.camera import StereoCamera
from cog_ros.core.render import disparity_to_color
from cog_ros.core.scene_flow.baseline import (
    compute_disparity,
    estimate_baseline_scene_flow,
    flow_size_problem,
)
from cog_ros.core.scene_flow.node_params import SceneFlowNodeParams
from cog_ros.nodes.framework import CogNode, run_node
from msg_adapters.camera_info import camera_infos_to_stereo
from msg_adapters.disparity import disparity_to_msg
from msg_adapters.errors import MessageContentError
from msg_adapters.flow import flow_color_image, flow_to_image
from msg_adapters.header import stamp_to_ns
from msg_adapters.image import array_to_image
from msg_adapters.rgb import image_to_rgb

NODE_NAME = 'scene_flow_node'
REPLAY_NAMESPACE = '/stereo'


@dataclass(frozen=True, slots=True, eq=False)
class _StereoFrame:
    header: Any
    left: np.ndarray
    right: np.ndarray
    disparity: np.ndarray
    stereo: StereoCamera


class SceneFlowNode(CogNode):
    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, SceneFlowNodeParams, **kwargs)
        params: SceneFlowNodeParams = self.params
        self._previous: _StereoFrame | None = None
        self._pub_disparity = self.advertise(DisparityImage, 'disparity')
        self._pub_disparity_next = self.advertise(DisparityImage, 'disparity_next')
        self._pub_flow = self.advertise(Image, 'flow')
        if params.publish_color:
            self._pub_disparity_color = self.advertise(Image, 'disparity_color')
            self._pub_flow_color = self.advertise(Image, 'flow_color')
        inputs = [
            (Image, 'left/image_rect'),
            (Image, 'right/image_rect'),
            (CameraInfo, 'left/camera_info'),
            (CameraInfo, 'right/camera_info'),
        ]
        self.subscribe_synchronized(params.sync, inputs, self._on_stereo, name='stereo')

    def _on_stereo(
        self, left_msg: Image, right_msg: Image, left_info: CameraInfo, right_info: CameraInfo
    ) -> None:
        params: SceneFlowNodeParams = self.params
        stereo = camera_infos_to_stereo(left_info, right_info)
        left, right = image_to_rgb(left_msg), image_to_rgb(right_msg)
        expected = (stereo.left.height_px, stereo.left.width_px)
        for name, image in (('left', left), ('right', right)):
            if image.shape[:2] != expected:
                raise MessageContentError(
                    f'{name} image is {image.shape[1]}x{image.shape[0]} but camera_info says '
                    f'{expected[1]}x{expected[0]}',
                    reason='image_size_mismatch',
                )
        if left.ndim != right.ndim:
            raise MessageContentError(
                f'left is {left_msg.encoding} but right is {right_msg.encoding}: one colour and '
                'one mono8 image cannot be matched',
                reason='image_encoding_mismatch',
            )
        # Rejected before any output, so that a frame is either fully processed or rejected.
        too_small = flow_size_problem(left.shape, params.algorithm.flow)
        if too_small is not None:
            raise MessageContentError(too_small, reason='image_too_small')
        disparity = compute_disparity(left, right, params=params.algorithm.stereo)
        self._publish_disparity(self._pub_disparity, disparity, stereo, left_msg.header)
        if params.publish_color:
            self._pub_disparity_color.publish(
                array_to_image(disparity_to_color(disparity), 'rgb8', header=left_msg.header)
            )
        current = _StereoFrame(left_msg.header, left, right, disparity, stereo)
        previous, self._previous = self._previous, current
        if previous is None:
            return
        gap_s = (stamp_to_ns(current.header.stamp) - stamp_to_ns(previous.header.stamp)) * 1e-9
        if not 0.0 < gap_s <= params.max_frame_gap_s:
            self.get_logger().info(
                f'no flow between frames {gap_s:.3f} s apart (max_frame_gap_s='
                f'{params.max_frame_gap_s}); starting a new sequence',
                throttle_duration_sec=5.0,
            )
            return
        if previous.left.shape != left.shape:
            self.get_logger().info(
                f'no flow: image size changed from {previous.left.shape} to {left.shape}; '
                'starting a new sequence',
                throttle_duration_sec=5.0,
            )
            return
        result = estimate_baseline_scene_flow(
            previous.left,
            previous.right,
            left,
            right,
            params=params.algorithm,
            disparity_0=previous.disparity,
            disparity_1=disparity,
        )
        self._pub_flow.publish(flow_to_image(result.flow, header=previous.header))
        if params.publish_color:
            self._pub_flow_color.publish(flow_color_image(result.flow, header=previous.header))
        self._publish_disparity(
            self._pub_disparity_next, result.disparity_1_ref, previous.stereo, previous.header
        )

    def _publish_disparity(
        self, publisher: Any, disparity: np.ndarray, stereo: StereoCamera, header: Any
    ) -> None:
        stereo_params = self.params.algorithm.stereo
        publisher.publish(
            disparity_to_msg(
                disparity,
                stereo,
                header=header,
                min_disparity_px=float(stereo_params.min_disparity_px),
                max_disparity_px=float(stereo_params.max_disparity_px),
            )
        )


def main(args: list[str] | None = None) -> None:
    run_node(SceneFlowNode, NODE_NAME, args)
