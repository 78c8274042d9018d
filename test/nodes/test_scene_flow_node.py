"""scene_flow_node over real DDS: outputs match the in-process core; bad inputs are survived."""

from __future__ import annotations

import numpy as np
import pytest
from geometry_msgs.msg import TransformStamped
from rclpy.node import Node
from rclpy.parameter import Parameter
from ros_harness import Collector, ros_context, spin_until
from sensor_msgs.msg import CameraInfo, Image
from stereo_msgs.msg import DisparityImage
from visualization_msgs.msg import MarkerArray

from cog_ros.core.config import from_flat, to_flat
from cog_ros.core.scene_flow.baseline import compute_disparity
from cog_ros.core.scene_flow.cascade import SceneFlowParams, estimate_scene_flow
from cog_ros.core.scene_flow.object_motion import segmentation_image
from cog_ros.core.synthetic.stereo_scenes import StereoSceneParams, render_stereo_scene
from cog_ros.nodes.scene_flow_node import SceneFlowNode
from msg_adapters.camera_info import pinhole_to_camera_info
from msg_adapters.disparity import disparity_msg_to_array
from msg_adapters.flow import image_to_flow
from msg_adapters.header import header_stamp_ns, make_header
from msg_adapters.image import array_to_image, image_to_array

pytestmark = pytest.mark.ros
NS = '/stereo'
INPUTS = {
    'left/image_rect': Image,
    'right/image_rect': Image,
    'left/camera_info': CameraInfo,
    'right/camera_info': CameraInfo,
}
OUTPUTS = {
    'disparity': DisparityImage,
    'disparity_next': DisparityImage,
    'disparity_refined': DisparityImage,
    'flow': Image,
    'flow_color': Image,
    'disparity_color': Image,
    'ego_motion': TransformStamped,
    'segmentation': Image,
    'object_motions': MarkerArray,
}
# The procedural frames are a tenth of KITTI's area, and the packaged pixel thresholds are sized
# for KITTI: a small search range, smaller objects, a smaller motion residual and opening of the
# moving mask (the node reads them like any parameter).
SMALL_FRAMES = {
    'stereo.num_disparities_px': 64,
    'objects.min_object_px': 400,
    'fusion.moving_residual_px': 2.0,
    'fusion.moving_open_px': 5,
}
OVERRIDES = [Parameter(f'algorithm.{name}', value=value) for name, value in SMALL_FRAMES.items()]
PARAMS = SceneFlowParams()


def _scene(seed: int):
    return render_stereo_scene(StereoSceneParams(), rng=np.random.default_rng(seed))


def _stereo_messages(scene, which: int, stamp_ns: int) -> dict[str, object]:
    left = scene.left_0 if which == 0 else scene.left_1
    right = scene.right_0 if which == 0 else scene.right_1
    header = make_header(stamp_ns, 'left_optical')
    return {
        'left/image_rect': array_to_image(left, 'rgb8', header=header),
        'right/image_rect': array_to_image(right, 'rgb8', header=header),
        'left/camera_info': pinhole_to_camera_info(scene.stereo.left, header=header),
        'right/camera_info': pinhole_to_camera_info(scene.stereo.right, header=header),
    }


class Rig:
    """The node under test plus a tester node publishing inputs and collecting outputs."""

    def __init__(self, context, executor, overrides=(), inputs=INPUTS) -> None:
        self.node = SceneFlowNode(
            context=context, namespace=NS, parameter_overrides=[*OVERRIDES, *overrides]
        )
        self.tester = Node('tester', context=context)
        self.pubs = {
            t: self.tester.create_publisher(m, f'{NS}/{t}', 10) for t, m in inputs.items()
        }
        self.out = Collector(self.tester, {f'{NS}/{t}': m for t, m in OUTPUTS.items()})
        self.executor = executor
        executor.add_node(self.node)
        executor.add_node(self.tester)
        assert spin_until(
            executor,
            lambda: (
                all(p.get_subscription_count() >= 1 for p in self.pubs.values())
                and all(p.get_subscription_count() >= 1 for p in self.node.output_publishers)
            ),
        ), 'no DDS matching'

    def send(self, messages: dict[str, object]) -> None:
        before = sum(self.node.handled.values())
        for topic, msg in messages.items():
            self.pubs[topic].publish(msg)
        assert spin_until(
            self.executor, lambda: sum(self.node.handled.values()) >= before + len(messages)
        )
        # Sensor mode computes on a worker thread: wait, so that no set supersedes another.
        assert spin_until(self.executor, self.node.idle, timeout_s=60.0)

    def received(self, topic: str) -> list:
        return self.out.messages[f'{NS}/{topic}']

    def wait_for(self, topic: str, count: int) -> None:
        assert spin_until(self.executor, lambda: len(self.received(topic)) >= count), (
            f'{topic}: {len(self.received(topic))} of {count} messages; '
            f'rejected: {dict(self.node.rejected)}'
        )


def _core_params():
    return from_flat(SceneFlowParams, {**to_flat(PARAMS), **SMALL_FRAMES})


def test_outputs_match_core_and_conventions() -> None:
    scene = _scene(3)
    t0, t1 = 2_000_000_000, 2_100_000_000
    with ros_context() as (context, executor):
        rig = Rig(context, executor)
        rig.send(_stereo_messages(scene, 0, t0))
        rig.wait_for('disparity', 1)
        rig.send(_stereo_messages(scene, 1, t1))
        rig.wait_for('disparity', 2)
        for topic in ('flow', 'disparity_next', 'flow_color'):
            rig.wait_for(topic, 1)
        params = _core_params()
        core = estimate_scene_flow(
            scene.left_0,
            scene.right_0,
            scene.left_1,
            scene.right_1,
            scene.stereo,
            params=params,
            rng=np.random.default_rng(t0),  # the node seeds each pair with its first stamp
        )
        first, second = rig.received('disparity')
        assert [header_stamp_ns(first), header_stamp_ns(second)] == [t0, t1]
        assert first.image.encoding == '32FC1'
        assert (first.image.height, first.image.width) == scene.left_0.shape[:2]
        data = disparity_msg_to_array(first)
        assert data.focal_px == pytest.approx(scene.stereo.focal_px)
        assert data.baseline_m == pytest.approx(scene.stereo.baseline_m)
        # disparity: the stereo matcher's at once; disparity_refined: the cascade's, with t+1.
        initial = core.stages[0].disparity_0
        np.testing.assert_allclose(data.disparity_px, initial, equal_nan=True)
        rig.wait_for('disparity_refined', 1)
        refined_msg = rig.received('disparity_refined')[0]
        assert header_stamp_ns(refined_msg) == t0
        refined = disparity_msg_to_array(refined_msg).disparity_px
        np.testing.assert_allclose(refined, core.disparity_0, equal_nan=True)
        assert np.isnan(initial).sum() > np.isnan(refined).sum()  # holes filled from t+1
        flow_msg = rig.received('flow')[0]
        assert flow_msg.encoding == '32FC2' and header_stamp_ns(flow_msg) == t0
        np.testing.assert_allclose(image_to_flow(flow_msg), core.flow, atol=1e-4)
        next_msg = rig.received('disparity_next')[0]
        assert header_stamp_ns(next_msg) == t0
        np.testing.assert_allclose(
            disparity_msg_to_array(next_msg).disparity_px,
            core.disparity_1_ref,
            atol=1e-3,
            equal_nan=True,
        )
        assert rig.received('flow_color')[0].encoding == 'rgb8'
        # The cascade's objects: instance ids and one arrow + label per object.
        rig.wait_for('segmentation', 1)
        rig.wait_for('object_motions', 1)
        segmentation = rig.received('segmentation')[0]
        assert segmentation.encoding == '16UC1' and header_stamp_ns(segmentation) == t0
        ids = segmentation_image(core.objects, scene.left_0.shape[:2])
        np.testing.assert_array_equal(image_to_array(segmentation), ids)
        markers = rig.received('object_motions')[0].markers
        assert len(markers) == 1 + 2 * len(core.objects)
        # The baseline is a real estimator: most disparities are right on exact ground truth.
        gt = scene.ground_truth['disp_noc_0']
        both = np.isfinite(gt) & np.isfinite(core.disparity_0)
        assert np.mean(np.abs(core.disparity_0[both] - gt[both]) < 3.0) > 0.8


def test_bad_inputs_are_logged_counted_and_survived() -> None:
    scene = _scene(5)
    second = 1_000_000_000
    with ros_context() as (context, executor):
        rig = Rig(context, executor)
        good = _stereo_messages(scene, 0, 1 * second)
        # 1. wrong encoding on the left image
        bad = dict(good)
        bad['left/image_rect'] = array_to_image(
            scene.left_0[..., 0].astype(np.uint16), '16UC1', header=good['left/image_rect'].header
        )
        rig.send(bad)
        # 2. image size does not match camera_info
        messages = _stereo_messages(scene, 0, 2 * second)
        cropped = scene.left_0[:, :-8].copy()
        messages['left/image_rect'] = array_to_image(
            cropped, 'rgb8', header=messages['left/image_rect'].header
        )
        rig.send(messages)
        # 3. images without camera_info, 4. left/right stamps far apart
        rig.send({k: v for k, v in _stereo_messages(scene, 0, 3 * second).items() if 'image' in k})
        far = _stereo_messages(scene, 0, 4 * second)
        far['right/image_rect'] = _stereo_messages(scene, 0, 4 * second + second // 2)[
            'right/image_rect'
        ]
        rig.send(far)
        # then a good frame is still processed
        rig.send(_stereo_messages(scene, 0, 5 * second))
        rig.wait_for('disparity', 1)
        assert [header_stamp_ns(m) for m in rig.received('disparity')] == [5 * second]
        rejected = rig.node.rejected
        assert rejected['unsupported_encoding'] == 1
        assert rejected['image_size_mismatch'] == 1
        unsynchronized = sum(v for k, v in rejected.items() if k.startswith('unsynchronized'))
        assert unsynchronized >= 3  # the stray images of frames 3 and 4
        assert rejected['internal_error'] == 0
        compute = compute_disparity(scene.left_0, scene.right_0, params=_core_params().stereo)
        np.testing.assert_allclose(
            disparity_msg_to_array(rig.received('disparity')[0]).disparity_px,
            compute,
            equal_nan=True,
        )


def test_no_flow_across_a_gap() -> None:
    scene = _scene(7)
    with ros_context() as (context, executor):
        rig = Rig(context, executor, [Parameter('max_frame_gap_s', value=0.5)])
        rig.send(_stereo_messages(scene, 0, 1_000_000_000))
        rig.send(_stereo_messages(scene, 1, 2_000_000_000))
        rig.wait_for('disparity', 2)
        executor.spin_once(timeout_sec=0.2)
        assert rig.received('flow') == []
        assert rig.node.partial == {'no_flow_first_frame': 1, 'no_flow_frame_gap': 1}


def test_a_segmentation_input_gives_one_motion_per_moving_instance() -> None:
    scene = _scene(3)
    t0, t1 = 3_000_000_000, 3_100_000_000
    ids_0 = scene.ground_truth['obj_map'].astype(np.uint16) * 10  # a segmenter's ids: 10, 20
    h, w = ids_0.shape
    with_seg = {**INPUTS, 'left/segmentation': Image}

    def frame(which: int, stamp_ns: int, ids: np.ndarray, encoding: str = '16UC1') -> dict:
        messages = _stereo_messages(scene, which, stamp_ns)
        header = messages['left/image_rect'].header
        return {**messages, 'left/segmentation': array_to_image(ids, encoding, header=header)}

    with ros_context() as (context, executor):
        rig = Rig(context, executor, [Parameter('use_segmentation', value=True)], with_seg)
        rig.send(frame(0, t0, ids_0))
        rig.send(frame(1, t1, np.zeros_like(ids_0)))  # only the reference frame's map is used
        rig.wait_for('segmentation', 1)
        rig.wait_for('flow', 1)
        core = estimate_scene_flow(
            scene.left_0, scene.right_0, scene.left_1, scene.right_1, scene.stereo,
            params=_core_params(), rng=np.random.default_rng(t0), instances=ids_0.astype(np.int32),
        )  # fmt: skip
        assert core.objects and {o.instance_id for o in core.objects} <= {10, 20}
        published = image_to_array(rig.received('segmentation')[0])
        np.testing.assert_array_equal(published, segmentation_image(core.objects, (h, w)))
        np.testing.assert_allclose(image_to_flow(rig.received('flow')[0]), core.flow, atol=1e-4)
        # A map of the wrong size and ids beyond 16 bits are rejected, counted, survived.
        rig.send(frame(0, t1 + 10**9, np.zeros((h, w - 4), np.uint16)))
        huge = np.zeros((h, w), np.int32)
        huge[0, 0] = 70_000
        rig.send(frame(0, t1 + 2 * 10**9, huge, '32SC1'))
        rejected = rig.node.rejected
        assert rejected['segmentation_size_mismatch'] == 1
        assert rejected['instance_id_out_of_range'] == 1
        assert rejected['internal_error'] == 0
