"""Synthetic indoor scenes, layout stage (no rendering): sizes vs priors, physical plausibility."""

from __future__ import annotations

import math
from collections import defaultdict

import cv2
import numpy as np
import pytest

from cog_ros.core.errors import InputError
from cog_ros.core.synthetic.indoor.camera import SENSORS
from cog_ros.core.synthetic.indoor.furniture import build_furniture, model_bounds
from cog_ros.core.synthetic.indoor.generate import plan_frame
from cog_ros.core.synthetic.indoor.placement import (
    footprint_corners,
    footprints_overlap,
)
from cog_ros.core.synthetic.indoor.priors import (
    CATEGORIES,
    PRIORS,
    SMALL_CATEGORIES,
    SUPPORTERS,
    sample_size,
    variant,
)
from cog_ros.core.synthetic.indoor.rooms import ROOM_TYPES
from cog_ros.core.synthetic.indoor.scene import upright_cuboid, upright_layout

SEED = 20240607
N_PLANS = 48  # six of each room type


@pytest.fixture(scope='module')
def plans():
    types = sorted(ROOM_TYPES)
    return [plan_frame(SEED, i, room_type=types[i % len(types)]) for i in range(N_PLANS)]


def _polygon_area(a: np.ndarray, b: np.ndarray) -> float:
    area, _ = cv2.intersectConvexConvex(a.astype(np.float32), b.astype(np.float32))
    return float(area)


def test_priors_cover_the_19_sunrgbd_categories_and_cite_sources():
    assert sorted(PRIORS) == sorted(CATEGORIES)
    assert len(CATEGORIES) == 19
    for category, options in PRIORS.items():
        for v in options:
            assert v.source, (category, v.name)
            assert v.depth.mean > 2 * v.depth.sd and v.height.mean > 2 * v.height.sd


def test_every_category_and_variant_builds_inside_its_box():
    rng = np.random.default_rng(3)
    for category, options in PRIORS.items():
        for v in options:
            for _ in range(20):
                sampled = sample_size(category, rng, variant_name=v.name)
                model = build_furniture(sampled, rng)
                lo, hi = model_bounds(model.parts)
                d, w, h = sampled.size_m
                # tight: the parts span the sampled box to within 2 mm on every side
                np.testing.assert_allclose(lo, [-d / 2, -w / 2, 0.0], atol=2e-3)
                np.testing.assert_allclose(hi, [d / 2, w / 2, h], atol=2e-3)


def test_unknown_category_variant_room_and_sensor_are_rejected():
    rng = np.random.default_rng(0)
    with pytest.raises(InputError, match='category: expected one of'):
        sample_size('sofa_bed', rng)
    with pytest.raises(InputError, match='bed variant: expected one of'):
        sample_size('bed', rng, variant_name='emperor')
    with pytest.raises(InputError, match='room_type: expected one of'):
        plan_frame(1, 0, room_type='garage')
    with pytest.raises(InputError, match='sensor: expected one of'):
        plan_frame(1, 0, sensor='kinect3')
    with pytest.raises(InputError, match='seed and index must be >= 0'):
        plan_frame(-1, 0)


def test_placed_object_sizes_match_the_prior_means(plans):
    sizes = defaultdict(list)
    for plan in plans:
        for obj in plan.objects:
            sizes[(obj.category, obj.model.variant)].append(obj.model.size_m)
    assert sum(len(v) for v in sizes.values()) >= 200
    assert {c for c, _ in sizes} == set(CATEGORIES)
    tested = 0
    for (category, name), values in sizes.items():
        if len(values) < 8:
            continue
        v = variant(category, name)
        mean = np.array([v.depth.mean, v.width.mean, v.height.mean])
        sd = np.array([v.depth.sd, v.width.sd, v.height.sd])
        # truncated at ±2 sd the spread is 0.88 sd; placement may reject big draws: 4 s.e. + 1 cm
        tol = 4 * 0.88 * sd / math.sqrt(len(values)) + 0.01
        np.testing.assert_array_less(
            np.abs(np.mean(values, axis=0) - mean),
            tol,
            err_msg=f'{category}/{name} n={len(values)}',
        )
        tested += 1
    assert tested >= 12


def test_support_heights_vary_for_large_objects(plans):
    heights = defaultdict(list)
    for plan in plans:
        for obj in plan.objects:
            if obj.model.support_m is not None:
                heights[obj.category].append(obj.model.support_m)
    for category in ('bed', 'table', 'desk', 'dresser', 'night_stand', 'chair', 'sofa'):
        assert len(heights[category]) >= 3, category
        assert np.ptp(heights[category]) > 0.02, category


def test_no_two_objects_intersect_except_a_load_and_its_support(plans):
    checked = 0
    for plan in plans:
        objs = plan.objects
        for i, a in enumerate(objs):
            for j in range(i + 1, len(objs)):
                b = objs[j]
                if a.supporter == j or b.supporter == i:
                    continue
                za = (a.z, a.z + a.model.size_m[2])
                zb = (b.z, b.z + b.model.size_m[2])
                dz = min(za[1], zb[1]) - max(za[0], zb[0])
                if dz <= 0:
                    continue
                area = _polygon_area(
                    footprint_corners(a.footprint()), footprint_corners(b.footprint())
                )
                assert area * dz < 1e-6, (plan.room.scene, a.category, b.category, area, dz)
                checked += 1
    assert checked > 100


def test_floor_objects_stand_inside_the_room(plans):
    for plan in plans:
        poly = plan.room.polygon.astype(np.float32).reshape(-1, 1, 2)
        for obj in plan.objects:
            if obj.supporter is not None:
                continue
            assert obj.z == 0.0
            for x, y in footprint_corners(obj.footprint()):
                assert cv2.pointPolygonTest(poly, (float(x), float(y)), True) >= -1e-3, (
                    obj.category
                )
            if obj.category == 'door':  # doors hang on a wall: back within 2 mm of one
                back = obj.to_room(-obj.model.size_m[0] / 2, 0.0)
                dist = cv2.pointPolygonTest(poly, (float(back[0]), float(back[1])), True)
                assert abs(dist) < 2e-3


def test_small_objects_rest_on_a_support_surface(plans):
    counts = defaultdict(int)
    for plan in plans:
        for obj in plan.objects:
            if obj.supporter is None:
                assert obj.category not in ('pillow', 'lamp', 'monitor', 'tv')
                continue
            sup = plan.objects[obj.supporter]
            assert sup.category in SUPPORTERS[obj.category]
            surface = next(s for s in sup.model.surfaces if s.name == obj.surface)
            assert obj.z == pytest.approx(sup.z + surface.z_m, abs=0.01)
            # the load's footprint lies on the surface (in the supporter's frame)
            x0, x1, y0, y1 = surface.rect
            c, s = math.cos(sup.yaw), math.sin(sup.yaw)
            for x, y in footprint_corners(obj.footprint()):
                u = c * (x - sup.x) + s * (y - sup.y)
                v = -s * (x - sup.x) + c * (y - sup.y)
                assert x0 - 1e-6 <= u <= x1 + 1e-6 and y0 - 1e-6 <= v <= y1 + 1e-6
            assert obj.model.size_m[2] <= surface.clearance_m
            counts[obj.category] += 1
    for category in SMALL_CATEGORIES:
        assert counts[category] >= 3, category


def test_upright_annotations_keep_the_support_heights(plans):
    for plan in plans[:16]:
        for obj in plan.objects:
            box = upright_cuboid(plan, obj)
            assert box.z_min_m == pytest.approx(obj.z - plan.pose.position[2], abs=1e-9)
            if obj.supporter is not None:
                sup_box = upright_cuboid(plan, plan.objects[obj.supporter])
                assert box.z_min_m >= sup_box.z_min_m
                assert footprints_overlap(
                    (*box.center_m[:2], *(box.size_m[:2] / 2), box.yaw_rad),
                    (*sup_box.center_m[:2], *(sup_box.size_m[:2] / 2), sup_box.yaw_rad),
                )
        layout = upright_layout(plan)
        assert layout.floor_z_m == pytest.approx(-plan.pose.position[2])
        assert layout.ceiling_z_m - layout.floor_z_m == pytest.approx(plan.room.height_m)
        # the camera (upright origin) is inside the room
        poly = layout.floor_polygon_xy_m.astype(np.float32).reshape(-1, 1, 2)
        assert cv2.pointPolygonTest(poly, (0.0, 0.0), False) > 0


def test_cameras_follow_sunrgbd_capture_statistics(plans):
    sensors = set()
    shapes = set()
    for plan in plans:
        pose = plan.pose
        assert 0.8 <= pose.position[2] <= 1.7
        assert math.radians(5) - 1e-9 <= pose.pitch_rad <= math.radians(30) + 1e-9
        assert abs(pose.roll_rad) <= math.radians(5) + 1e-9
        r = pose.r_tilt
        np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-12)
        # Rtilt's forward axis (upright y of the level camera) points down by the pitch
        assert r[2, 1] == pytest.approx(-math.sin(pose.pitch_rad))
        sensors.add(plan.sensor.name)
        shapes.add(len(plan.room.polygon))
    assert sensors == set(SENSORS)
    assert shapes == {4, 6}  # rectangles and L-shaped rooms


def test_plans_are_deterministic_and_depend_on_the_index():
    a, b = plan_frame(5, 3), plan_frame(5, 3)
    boxes = [(o.category, o.x, o.y, o.z, o.yaw, o.model.size_m) for o in a.objects]
    assert boxes == [(o.category, o.x, o.y, o.z, o.yaw, o.model.size_m) for o in b.objects]
    assert a.pose == b.pose
    c = plan_frame(5, 4)
    assert [(o.x, o.y) for o in c.objects] != [(o.x, o.y) for o in a.objects]
