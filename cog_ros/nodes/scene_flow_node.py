"""``scene_flow_node``: stereo disparity and optical flow from a rectified stereo camera.

Subscribes (relative, remappable; sensor-data QoS): ``left/image_rect``, ``right/image_rect``
(rgb8, bgr8 or mono8), ``left/camera_info``, ``right/camera_info`` — the four synchronized
exactly or approximately (``sync.*`` parameters). With ``use_segmentation`` also
``left/segmentation`` (instance ids of the left image from any segmenter: mono8, 16UC1 or
32SC1, 0 = no object), in the same set: the cascade fits one motion per instance.

Publishes for every synchronized stereo frame t:
- ``disparity`` (stereo_msgs/DisparityImage, stereo_image_proc conventions), stamped t;
- ``disparity_color`` (rgb8 view), when ``publish_color``.
And, once frame t+1 (the next synchronized set) has arrived, at most ``max_frame_gap_s`` later,
stamped with frame t (the reference frame, as KITTI):
- ``flow`` (32FC2 Image, u/v in pixels from left t to left t+1);
- ``flow_color`` (rgb8 colour-wheel view), when ``publish_color``;
- ``disparity_next`` (DisparityImage): the disparity of pair t+1 of each reference pixel
  (KITTI's ``disp_1``);
- ``ego_motion`` (geometry_msgs/TransformStamped, methods ego_motion and cascade, when the fit
  succeeds): the pose of the left camera at t+1 (``<frame>_next``) in the left camera frame at t;
- ``disparity_refined`` (DisparityImage, cascade): the dense disparity of frame t after the
  cascade (with ``algorithm.iterations`` >= 2 its stereo holes are filled from pair t+1 first;
  the rest by background interpolation; nothing lies below the fitted ground plane);
  ``disparity``, the stereo matcher's alone, is published at once, before frame t+1 exists;
- ``segmentation`` (16UC1, cascade): 0 static background, k the k-th moving object (with
  ``use_segmentation``: the input's id of each instance with a motion);
- ``object_motions`` (MarkerArray, cascade): per object an arrow from its centre at t to its
  centre at t+1 (both in the camera frame at t: the object's own motion) and its speed.

``algorithm.method``: ``cascade`` (default) = SGBM + DIS, then the ego-motion's rigid flow and
second-frame disparity wherever the scene is static (``cog_ros.core.scene_flow.cascade``);
``baseline`` = SGBM + DIS only, with ``disparity_next`` the pair t+1 disparity sampled at
p + flow(p).

Flow always joins consecutive synchronized sets. In sensor mode (``sync.process_every_set``
false) the worker computes only the newest set; when the set before it was skipped, that set's
disparity is computed too (so an output costs up to two disparities and one flow). Frames
without flow are counted on /diagnostics (``partial no_flow_*``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from geometry_msgs.msg import TransformStamped
from sensor_msgs.msg import CameraInfo, Image
from stereo_msgs.msg import DisparityImage
from visualization_msgs.msg import MarkerArray

from cog_ros.core.camera import StereoCamera
from cog_ros.core.errors import CogError
from cog_ros.core.render import disparity_to_color
from cog_ros.core.scene_flow.baseline import compute_disparity, flow_size_problem
from cog_ros.core.scene_flow.cascade import estimate_scene_flow
from cog_ros.core.scene_flow.node_params import SceneFlowNodeParams
from cog_ros.core.scene_flow.object_motion import object_travel, segmentation_image
from cog_ros.nodes.console import run_node
from cog_ros.nodes.framework import CogNode
from msg_adapters.camera_info import camera_infos_to_stereo
from msg_adapters.disparity import disparity_to_msg
from msg_adapters.errors import MessageContentError
from msg_adapters.flow import flow_color_image, flow_to_image
from msg_adapters.header import header_stamp_ns, stamp_to_ns
from msg_adapters.image import array_to_image
from msg_adapters.instances import image_to_instances
from msg_adapters.motion_markers import object_motions_to_marker_array
from msg_adapters.rgb import image_to_rgb
from msg_adapters.transform import rigid_to_transform

NODE_NAME = 'scene_flow_node'
REPLAY_NAMESPACE = '/stereo'
NEXT_FRAME_SUFFIX = '_next'  # child frame of ego_motion: the left camera at t+1


@dataclass(frozen=True, slots=True, eq=False)
class _StereoFrame:
    header: Any
    left: np.ndarray
    right: np.ndarray
    disparity: np.ndarray
    stereo: StereoCamera
    instances: np.ndarray | None = None


class SceneFlowNode(CogNode):
    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, SceneFlowNodeParams, **kwargs)
        params: SceneFlowNodeParams = self.params
        self._previous: _StereoFrame | None = None
        self._pub_disparity = self.advertise(DisparityImage, 'disparity')
        self._pub_disparity_next = self.advertise(DisparityImage, 'disparity_next')
        self._pub_disparity_refined = self.advertise(DisparityImage, 'disparity_refined')
        self._pub_flow = self.advertise(Image, 'flow')
        self._pub_ego_motion = self.advertise(TransformStamped, 'ego_motion')
        self._pub_segmentation = self.advertise(Image, 'segmentation')
        self._pub_objects = self.advertise(MarkerArray, 'object_motions')
        if params.publish_color:
            self._pub_disparity_color = self.advertise(Image, 'disparity_color')
            self._pub_flow_color = self.advertise(Image, 'flow_color')
        inputs = [
            (Image, 'left/image_rect'),
            (Image, 'right/image_rect'),
            (CameraInfo, 'left/camera_info'),
            (CameraInfo, 'right/camera_info'),
        ]
        if params.use_segmentation:
            inputs.append((Image, 'left/segmentation'))
        self.subscribe_synchronized(
            params.sync, inputs, self._on_stereo, name='stereo', with_previous=True
        )

    def _on_stereo(
        self,
        left_msg: Image,
        right_msg: Image,
        left_info: CameraInfo,
        right_info: CameraInfo,
        segmentation: Image | None = None,
        *,
        previous: tuple | None,
    ) -> None:
        params: SceneFlowNodeParams = self.params
        current = self._stereo_frame(left_msg, right_msg, left_info, right_info, segmentation)
        self._publish_disparity(
            self._pub_disparity, current.disparity, current.stereo, current.header
        )
        if params.publish_color:
            self._pub_disparity_color.publish(
                array_to_image(
                    disparity_to_color(current.disparity), 'rgb8', header=left_msg.header
                )
            )
        partner = self._partner(previous)
        self._previous = current
        if partner is None:
            return
        gap_s = (stamp_to_ns(current.header.stamp) - stamp_to_ns(partner.header.stamp)) * 1e-9
        why = None
        if not 0.0 < gap_s <= params.max_frame_gap_s:
            why = (
                'frame_gap',
                f'frames {gap_s:.3f} s apart (max_frame_gap_s={params.max_frame_gap_s})',
            )
        elif partner.left.shape != current.left.shape:
            why = (
                'size_changed',
                f'image size changed from {partner.left.shape} to {current.left.shape}',
            )
        if why is not None:
            self.note_partial(f'no_flow_{why[0]}')
            self.get_logger().info(
                f'no flow: {why[1]}; starting a new sequence', throttle_duration_sec=5.0
            )
            return
        result = estimate_scene_flow(
            partner.left,
            partner.right,
            current.left,
            current.right,
            partner.stereo,
            params=params.algorithm,
            rng=np.random.default_rng(stamp_to_ns(partner.header.stamp)),  # same frames, same flow
            disparity_0=partner.disparity,
            disparity_1=current.disparity,
            instances=partner.instances,
        )
        self._pub_flow.publish(flow_to_image(result.flow, header=partner.header))
        if params.publish_color:
            self._pub_flow_color.publish(flow_color_image(result.flow, header=partner.header))
        self._publish_disparity(
            self._pub_disparity_next, result.disparity_1_ref, partner.stereo, partner.header
        )
        motion = result.ego_motion
        if motion is None:
            if params.algorithm.method != 'baseline':
                self.note_partial('no_ego_motion')
            return
        if params.algorithm.method == 'cascade':
            self._publish_disparity(
                self._pub_disparity_refined, result.disparity_0, partner.stereo, partner.header
            )
            ids = segmentation_image(result.objects, current.disparity.shape)
            self._pub_segmentation.publish(array_to_image(ids, '16UC1', header=partner.header))
            self._pub_objects.publish(
                object_motions_to_marker_array(
                    [o.centre_m for o in result.objects],
                    [object_travel(o, motion) for o in result.objects],
                    gap_s,
                    header=partner.header,
                )
            )
        # The camera at t+1 in the camera frame at t: the inverse of X_1 = r X_0 + t.
        self._pub_ego_motion.publish(
            rigid_to_transform(
                motion.r.T,
                -motion.r.T @ motion.t,
                header=partner.header,
                child_frame_id=f'{partner.header.frame_id}{NEXT_FRAME_SUFFIX}',
            )
        )

    def _partner(self, previous: tuple | None) -> _StereoFrame | None:
        """Frame t-1 for the flow of frame t: the set completed just before this one. Reused
        when it was computed; in sensor mode, when it was skipped, its disparity is computed
        now, so flow always joins consecutive camera frames. None (counted) when there is
        none or it was invalid."""
        if previous is None:
            self.note_partial('no_flow_first_frame')
            return None
        cached = self._previous
        if cached is not None and stamp_to_ns(cached.header.stamp) == header_stamp_ns(previous[0]):
            return cached
        try:
            return self._stereo_frame(*previous)
        except CogError:  # counted when that set itself was computed or superseded
            self.note_partial('no_flow_previous_invalid')
            return None

    def _stereo_frame(
        self,
        left_msg: Image,
        right_msg: Image,
        left_info: CameraInfo,
        right_info: CameraInfo,
        segmentation: Image | None = None,
    ) -> _StereoFrame:
        """Validated images (and instance map) and the disparity; MessageContentError with a
        reason."""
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
        instances = None
        if segmentation is not None:
            instances = image_to_instances(segmentation)
            if instances.shape != left.shape[:2]:
                raise MessageContentError(
                    f'segmentation is {instances.shape[1]}x{instances.shape[0]} but the left '
                    f'image is {left.shape[1]}x{left.shape[0]}',
                    reason='segmentation_size_mismatch',
                )
        disparity = compute_disparity(left, right, params=params.algorithm.stereo)
        return _StereoFrame(left_msg.header, left, right, disparity, stereo, instances)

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
