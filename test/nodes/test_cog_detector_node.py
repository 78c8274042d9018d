"""cog_detector over real DDS on converted SUN RGB-D frames: boxes equal the in-process core."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from cog_ros.core.cog.detection import DetectionParams
from cog_ros.core.cog.node_params import CogDetectorNodeParams
from cog_ros.core.cog.pipeline import detect_rgbd, detect_sunrgbd_frame
from cog_ros.core.datasets.sunrgbd_sources import sunrgbd_frame_sources
from cog_ros.core.metrics.sunrgbd import cuboid_iou_matrix
from cog_ros.nodes.bagio import read_raw_messages
from cog_ros.nodes.cog_detector import load_cascade, load_models
from cog_ros.nodes.replay import replay_bag
from cog_ros.tools.convert import convert_sunrgbd
from msg_adapters.camera_info import camera_info_to_pinhole
from msg_adapters.image import depth_image_to_metres
from msg_adapters.imu import imu_to_r_world_camera
from msg_adapters.markers import marker_array_to_cuboids
from msg_adapters.rgb import image_to_rgb

pytestmark = pytest.mark.ros
SUN = Path(__file__).resolve().parents[2].parent / 'shared' / 'data' / 'sunrgbd'
INDOOR_BAG = Path(__file__).resolve().parents[2] / 'bags' / 'demo_indoor.mcap'


def test_replayed_detections_equal_core(tmp_path: Path) -> None:
    bag, results = tmp_path / 'sun.mcap', tmp_path / 'out.mcap'
    frame = 'processed_votenet_mmdet3d/sunrgbd_trainval/000003'  # a VoteNet frame with a bed
    convert_sunrgbd(SUN, bag, frames=[frame], progress=False)
    params = tmp_path / 'params.yaml'
    params.write_text(
        yaml.safe_dump(
            {
                '/**/cog_detector': {
                    'ros__parameters': {'categories': ['bed'], 'detection': {'max_detections': 3}}
                }
            }
        )
    )
    report = replay_bag(bag, results, ['cog_detector'], params_file=params, progress=False)
    assert report.rejected == {'cog_detector': {}}
    topics = [
        '/camera/imu',
        '/camera/cuboids',
        '/camera/color/image_raw',
        '/camera/depth/image_raw',
        '/camera/color/camera_info',
    ]
    messages = {m.topic: m.decode() for m in read_raw_messages(results, topics)}
    r_world_camera = imu_to_r_world_camera(messages['/camera/imu'])
    published = marker_array_to_cuboids(messages['/camera/cuboids'], r_frame_box=r_world_camera.T)
    assert 1 <= len(published) <= 3 and {b.category for b in published} == {'bed'}

    # The same inputs through the core pipeline, decoded from the same bag messages.
    (model,) = load_models('', ('bed',))
    detection = DetectionParams(max_detections=3)
    node_params = CogDetectorNodeParams(categories=('bed',), detection=detection)
    # stage 'full' (default): the packaged cascade
    cascade = load_cascade('', node_params, ['bed'])
    assert cascade is not None and 'bed' in cascade.categories
    core = detect_rgbd(
        image_to_rgb(messages['/camera/color/image_raw']),
        depth_image_to_metres(messages['/camera/depth/image_raw']),
        camera_info_to_pinhole(messages['/camera/color/camera_info']),
        r_world_camera,
        [model],
        params=detection,
        cascade=cascade,
    )
    # ... and the evaluation's path, straight from the dataset files (cog-ros eval detection).
    evaluated = detect_sunrgbd_frame(
        sunrgbd_frame_sources(SUN)[frame](), [model], params=detection, cascade=cascade
    )
    # Labels carry the score with two decimals.
    for other in (core, evaluated):
        assert [b.score for b in published] == pytest.approx([b.score for b in other], abs=0.0051)
        for a, b in zip(published, other, strict=True):
            np.testing.assert_allclose(a.center_m, b.center_m, atol=1e-5)
            np.testing.assert_allclose(a.size_m, b.size_m, atol=1e-5)

    # The packaged bed model (synthetic training only) finds this real bed.
    truth = [box for box in _ground_truth(results) if box.category == 'bed']
    assert cuboid_iou_matrix(published, truth).max() > 0.25


def _ground_truth(results: Path) -> list:
    (msg,) = [m.decode() for m in read_raw_messages(results, ['/ground_truth/cuboids'])]
    return marker_array_to_cuboids(msg)


def test_small_objects_and_support_surfaces_over_dds(tmp_path: Path) -> None:
    """The bundled synthetic indoor bag with small-object models: every published box and
    support surface equals the core pipeline's on the same messages."""
    categories = ['bed', 'night_stand', 'sofa', 'lamp', 'pillow']
    params = tmp_path / 'params.yaml'
    params.write_text(
        yaml.safe_dump({'/**/cog_detector': {'ros__parameters': {'categories': categories}}})
    )
    results = tmp_path / 'out.mcap'
    report = replay_bag(INDOOR_BAG, results, ['cog_detector'], params_file=params, progress=False)
    assert report.rejected == {'cog_detector': {}}
    topics = ['/camera/imu', '/camera/cuboids', '/camera/color/image_raw',
              '/camera/depth/image_raw', '/camera/color/camera_info']  # fmt: skip
    by_stamp: dict[int, dict] = {}
    for m in read_raw_messages(results, topics):
        msg = m.decode()
        header = msg.markers[0].header if m.topic == '/camera/cuboids' else msg.header
        stamp = header.stamp.sec * 10**9 + header.stamp.nanosec
        by_stamp.setdefault(stamp, {})[m.topic] = msg
    frames = [f for f in by_stamp.values() if '/camera/cuboids' in f]
    assert len(frames) == 6
    models = load_models('', tuple(categories))
    node_params = CogDetectorNodeParams(categories=tuple(categories))
    cascade = load_cascade('', node_params, ['bed', 'night_stand', 'sofa'])
    small_seen = surfaces_seen = 0
    for messages in frames:
        r_world_camera = imu_to_r_world_camera(messages['/camera/imu'])
        markers = messages['/camera/cuboids']
        published = marker_array_to_cuboids(markers, r_frame_box=r_world_camera.T)
        surfaces: list = []
        core = detect_rgbd(
            image_to_rgb(messages['/camera/color/image_raw']),
            depth_image_to_metres(messages['/camera/depth/image_raw']),
            camera_info_to_pinhole(messages['/camera/color/camera_info']),
            r_world_camera,
            models,
            params=node_params.detection,
            cascade=cascade,
            surfaces=surfaces,
        )
        assert [b.category for b in published] == [b.category for b in core]
        assert [b.score for b in published] == pytest.approx([b.score for b in core], abs=0.0051)
        for a, b in zip(published, core, strict=True):
            np.testing.assert_allclose(a.center_m, b.center_m, atol=1e-5)
        drawn = [m for m in markers.markers if m.ns.startswith('supports/')]
        assert len(drawn) == len(surfaces)
        for marker, surface in zip(drawn, surfaces, strict=True):
            p = np.array([marker.pose.position.x, marker.pose.position.y, marker.pose.position.z])
            np.testing.assert_allclose(r_world_camera @ p, surface.slab().center_m, atol=1e-5)
        small_seen += sum(b.category in ('lamp', 'pillow') for b in published)
        surfaces_seen += len(surfaces)
    assert surfaces_seen > 0 and small_seen > 0
