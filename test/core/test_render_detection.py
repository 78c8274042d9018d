"""Detection pictures: clipping, box projection against the synthetic instance masks, sizes."""

from __future__ import annotations

import numpy as np
import pytest

from cog_ros.core.camera import PinholeCamera
from cog_ros.core.datasets.sunrgbd import r_world_camera_from_r_tilt, zero_based_camera
from cog_ros.core.errors import InputError
from cog_ros.core.gravity import LEVEL_FROM_OPTICAL
from cog_ros.core.metrics.sunrgbd import average_precision
from cog_ros.core.render_detection import (
    clip_segments_to_image,
    detection_panel,
    image_with_boxes,
    project_cuboid,
    top_down_view,
)
from cog_ros.core.render_pr import pr_curve_image
from cog_ros.core.scene3d import Cuboid
from cog_ros.core.synthetic.indoor.generate import synthesize_indoor_frame

# A level camera: optical (x, y, z) -> upright (x, z, -y).
LEVEL = LEVEL_FROM_OPTICAL


def _camera(width: int = 160, height: int = 120) -> PinholeCamera:
    k = np.array([[100.0, 0.0, (width - 1) / 2], [0.0, 100.0, (height - 1) / 2], [0, 0, 1]])
    return PinholeCamera.from_intrinsics(k, width, height)


def _box(x: float, y: float, z: float, category: str = 'bed', score: float = 1.0) -> Cuboid:
    return Cuboid(category, np.array([x, y, z]), np.array([0.6, 0.4, 0.5]), 0.3, score)


def test_clip_segments_to_image() -> None:
    segments = np.array(
        [
            [[10.0, 10.0], [20.0, 30.0]],  # inside: unchanged
            [[-20.0, 50.0], [50.0, 50.0]],  # enters through the left border
            [[-5.0, -5.0], [-1.0, 200.0]],  # wholly left of the image
            [[30.0, -50.0], [30.0, 300.0]],  # crosses top and bottom
        ]
    )
    clipped = clip_segments_to_image(segments, 100, 80)
    assert clipped.shape == (3, 2, 2)
    np.testing.assert_allclose(clipped[0], segments[0])
    np.testing.assert_allclose(clipped[1], [[-0.5, 50.0], [50.0, 50.0]])
    np.testing.assert_allclose(clipped[2], [[30.0, -0.5], [30.0, 79.5]])
    assert clip_segments_to_image(np.zeros((0, 2, 2)), 10, 10).shape == (0, 2, 2)


def test_project_cuboid_keeps_only_what_is_in_front() -> None:
    camera = _camera()
    ahead = project_cuboid(_box(0.0, 3.0, 0.0), camera, LEVEL)
    assert ahead.shape == (12, 2, 2)
    # The box centre projects to the principal point for a level camera looking along +y.
    centre = ahead.reshape(-1, 2).mean(axis=0)
    np.testing.assert_allclose(centre, [camera.cx, camera.cy], atol=3.0)
    assert project_cuboid(_box(0.0, -3.0, 0.0), camera, LEVEL).shape == (0, 2, 2)
    # Straddling the camera: the parts behind it are cut away, what is left stays finite.
    straddling = project_cuboid(_box(0.0, 0.1, 0.0), camera, LEVEL, clip=False)
    assert 0 < len(straddling) < 12 and np.isfinite(straddling).all()
    inside = project_cuboid(_box(0.0, 0.1, 0.0), camera, LEVEL)
    assert (inside[..., 0] >= -0.5).all() and (inside[..., 0] <= camera.width_px - 0.5).all()
    assert (inside[..., 1] >= -0.5).all() and (inside[..., 1] <= camera.height_px - 0.5).all()
    with pytest.raises(InputError):
        project_cuboid(_box(0.0, 3.0, 0.0), camera, LEVEL, near_m=0.0)


def _rect_overlap(a: list[float], b: list[float]) -> tuple[float, float]:
    """(intersection / area of a, IoU) of two (u0, v0, u1, v1) rectangles."""
    inter = max(0.0, min(a[2], b[2]) - max(a[0], b[0])) * max(
        0.0, min(a[3], b[3]) - max(a[1], b[1])
    )
    area_a = (a[2] - a[0]) * (a[3] - a[1])
    area_b = (b[2] - b[0]) * (b[3] - b[1])
    return inter / area_a, inter / (area_a + area_b - inter)


@pytest.mark.parametrize('index', [0, 1])
def test_projected_ground_truth_lands_on_the_object_pixels(index: int) -> None:
    """The amodal box's projection contains the object's visible pixels (instance mask); the
    frames of test_cli's ``render detection`` test."""
    result = synthesize_indoor_frame(5, index, room_type='bedroom', image_scale=0.3)
    frame = result.frame
    camera = zero_based_camera(frame.camera)
    rotation = r_world_camera_from_r_tilt(frame.r_tilt)
    ious = []
    for i, box in enumerate(frame.objects):
        v, u = np.nonzero(result.instance == i + 1)
        if len(u) < 50:
            continue
        mask_rect = [u.min() - 0.5, v.min() - 0.5, u.max() + 0.5, v.max() + 0.5]
        ends = project_cuboid(box, camera, rotation).reshape(-1, 2)
        box_rect = [*ends.min(axis=0), *ends.max(axis=0)]
        covered, iou = _rect_overlap(mask_rect, box_rect)
        assert covered > 0.95, (box.category, covered)
        ious.append(iou)
    assert len(ious) >= 3 and np.median(ious) > 0.5


def test_picture_sizes() -> None:
    camera = _camera(200, 100)
    rgb = np.full((100, 200, 3), 90, np.uint8)
    dets = [_box(0.5, 3.0, -0.5, 'chair', 0.7), _box(-1.0, 4.0, -0.5, 'bed', 0.6)]
    gt = [_box(0.4, 3.1, -0.5, 'chair')]
    drawn = image_with_boxes(rgb, camera, LEVEL, detections=dets, ground_truth=gt)
    assert drawn.shape == rgb.shape and drawn.dtype == np.uint8 and (drawn != rgb).any()
    assert image_with_boxes(rgb, camera, LEVEL, height_px=300).shape == (300, 600, 3)
    view = top_down_view(camera, LEVEL, detections=dets, ground_truth=gt, size_px=256)
    assert view.shape == (256, 256, 3)
    # Without boxes the view is only grid, frustum and camera: the boxes change it.
    assert (view != top_down_view(camera, LEVEL, size_px=256)).any()
    panel = detection_panel(rgb, camera, LEVEL, detections=dets, ground_truth=gt, title='x')
    assert panel.shape == (480, 960 + 480, 3)
    with pytest.raises(InputError):
        image_with_boxes(rgb[:50], camera, LEVEL)


def test_pr_curve_image() -> None:
    dets = [[_box(0.5, 3.0, -0.5, 'chair', 0.9), _box(2.0, 3.0, -0.5, 'chair', 0.8)]]
    result = average_precision(dets, [[_box(0.5, 3.0, -0.5, 'chair')]], category='chair')
    assert result.ap == pytest.approx(1.0)
    image = pr_curve_image(result, width_px=400, height_px=300)
    assert image.shape == (300, 400, 3) and image.dtype == np.uint8
    empty = average_precision(dets, [[]], category='chair')
    assert pr_curve_image(empty).shape == (400, 480, 3)
