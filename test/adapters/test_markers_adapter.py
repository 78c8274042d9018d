"""MarkerArray builders for cuboids and rooms, and their inverses."""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from visualization_msgs.msg import Marker, MarkerArray

from cog_ros.core.errors import InputError
from cog_ros.core.scene3d import Cuboid, RoomLayout
from msg_adapters.errors import MessageContentError
from msg_adapters.header import make_header, stamp_to_ns
from msg_adapters.markers import (
    PALETTE,
    category_colour,
    cuboids_to_marker_array,
    marker_array_to_cuboids,
    marker_array_to_room,
    room_to_marker_array,
    triangulate_polygon,
)

REPO = Path(__file__).resolve().parents[2]
CATEGORIES = ('chair', 'table', 'chair', 'night_stand', 'chair', 'table')


def random_cuboids(rng: np.random.Generator) -> list[Cuboid]:
    return [
        Cuboid(
            category=c,
            center_m=rng.uniform(-3, 3, 3),
            size_m=rng.uniform(0.2, 2.0, 3),
            yaw_rad=float(rng.uniform(-3 * np.pi, 3 * np.pi)),
            score=round(float(rng.uniform(0, 1)), 2),
        )
        for c in CATEGORIES
    ]


def angle_difference(a: float, b: float) -> float:
    return abs(math.remainder(a - b, 2 * math.pi))


def test_cuboid_array_structure():
    rng = np.random.default_rng(0)
    cuboids = random_cuboids(rng)
    msg = cuboids_to_marker_array(cuboids, frame_id='upright', stamp_ns=9_000_000_007)
    assert isinstance(msg, MarkerArray)
    first, *rest = msg.markers
    assert first.action == Marker.DELETEALL == 3 and first.ns == ''
    assert len(rest) == 2 * len(cuboids)
    cubes, labels = rest[0::2], rest[1::2]
    assert all(m.type == Marker.CUBE and m.action == Marker.ADD for m in cubes)
    assert all(m.type == Marker.TEXT_VIEW_FACING for m in labels)
    assert [m.ns for m in cubes] == [f'cuboids/{c}' for c in CATEGORIES]
    assert [m.ns for m in labels] == [f'labels/{c}' for c in CATEGORIES]
    assert [m.id for m in cubes] == [0, 0, 1, 0, 2, 1]
    assert [m.id for m in labels] == [m.id for m in cubes]
    for marker in msg.markers:
        assert marker.header.frame_id == 'upright'
        assert stamp_to_ns(marker.header.stamp) == 9_000_000_007
        assert (marker.lifetime.sec, marker.lifetime.nanosec) == (0, 0)
    assert len({(m.ns, m.id) for m in rest}) == len(rest)  # RViz rejects duplicates


def test_cuboid_poses_scales_and_labels():
    rng = np.random.default_rng(1)
    cuboids = random_cuboids(rng)
    msg = cuboids_to_marker_array(
        cuboids, header=make_header(0, 'map'), alpha=0.4, text_height_m=0.2
    )
    for cuboid, cube, label in zip(cuboids, msg.markers[1::2], msg.markers[2::2]):
        p, q, s = cube.pose.position, cube.pose.orientation, cube.scale
        np.testing.assert_allclose([p.x, p.y, p.z], cuboid.center_m, atol=1e-12)
        np.testing.assert_allclose([s.x, s.y, s.z], cuboid.size_m, atol=1e-12)
        assert (q.x, q.y) == (0.0, 0.0) and q.z**2 + q.w**2 == pytest.approx(1.0)
        assert angle_difference(2 * math.atan2(q.z, q.w), cuboid.yaw_rad) < 1e-9
        assert cube.color.a == pytest.approx(0.4)
        assert label.text == f'{cuboid.category} {cuboid.score:.2f}'
        assert label.pose.position.z == pytest.approx(cuboid.z_max_m + 0.2)
        assert label.scale.z == pytest.approx(0.2) and label.color.a == 1.0
        assert (cube.color.r, cube.color.g, cube.color.b) == pytest.approx(
            category_colour(cuboid.category)
        )


def test_cube_axes_are_the_cuboid_axes():
    # The marker's local x axis (rotated by the quaternion) is the cuboid's heading axis.
    cuboid = Cuboid('bed', [1.0, 2.0, 0.5], [2.0, 1.0, 1.0], yaw_rad=0.7)
    q = cuboids_to_marker_array([cuboid], frame_id='f').markers[1].pose.orientation
    heading = [1 - 2 * q.z**2, 2 * q.z * q.w]
    np.testing.assert_allclose(heading, cuboid.axes_xy()[0], atol=1e-12)


def test_round_trip_to_cuboids():
    rng = np.random.default_rng(2)
    cuboids = random_cuboids(rng)
    back = marker_array_to_cuboids(cuboids_to_marker_array(cuboids, frame_id='f'))
    assert len(back) == len(cuboids)
    for a, b in zip(cuboids, back):
        assert a.category == b.category and a.score == b.score
        np.testing.assert_allclose(b.center_m, a.center_m, atol=1e-6)
        np.testing.assert_allclose(b.size_m, a.size_m, atol=1e-6)
        assert -math.pi <= b.yaw_rad <= math.pi
        assert angle_difference(a.yaw_rad, b.yaw_rad) < 1e-6
        np.testing.assert_allclose(b.corners(), a.corners(), atol=1e-6)


def test_support_surfaces_are_faded_cubes_that_are_not_read_back():
    boxes = random_cuboids(np.random.default_rng(4))
    bed = Cuboid('bed', np.array([0.0, 2.0, -1.0]), np.array([2.0, 1.6, 1.0]), 0.4, 0.9)
    surface = Cuboid('bed', np.array([0.0, 2.0, -1.1]), np.array([2.0, 1.6, 0.02]), 0.4)
    msg = cuboids_to_marker_array([*boxes, bed], frame_id='map', supports=[surface])
    faded = [m for m in msg.markers if m.ns.startswith('supports/')]
    assert [(m.ns, m.id, m.type) for m in faded] == [('supports/bed', 0, Marker.CUBE)]
    assert faded[0].color.a == pytest.approx(0.25) and faded[0].scale.z == pytest.approx(0.02)
    assert faded[0].pose.position.z == pytest.approx(-1.1)
    assert msg.markers[-1] is faded[0]  # after every box and label
    back = marker_array_to_cuboids(msg)
    assert len(back) == len(boxes) + 1 and [b.category for b in back][-1] == 'bed'
    with pytest.raises(InputError, match='support_alpha'):
        cuboids_to_marker_array(boxes, frame_id='map', supports=[surface], support_alpha=0)


def test_without_text_scores_default_to_one():
    cuboids = [Cuboid('sofa', [0, 0, 0], [1, 1, 1], 0.0, score=0.3)]
    msg = cuboids_to_marker_array(cuboids, frame_id='f', text=False)
    assert [m.type for m in msg.markers[1:]] == [Marker.CUBE]
    assert marker_array_to_cuboids(msg)[0].score == 1.0


def test_empty_list_only_clears():
    msg = cuboids_to_marker_array([], frame_id='f')
    assert [m.action for m in msg.markers] == [Marker.DELETEALL]
    assert marker_array_to_cuboids(msg) == []


def test_reader_applies_delete_actions_in_order():
    cuboids = [Cuboid('chair', [i, 0, 0], [1, 1, 1], 0.0) for i in range(3)]
    msg = cuboids_to_marker_array(cuboids, frame_id='f')
    delete = Marker(ns='cuboids/chair', id=1, action=Marker.DELETE)
    msg.markers.append(delete)
    assert [c.center_m[0] for c in marker_array_to_cuboids(msg)] == [0.0, 2.0]
    stale = cuboids_to_marker_array([Cuboid('bed', [5, 5, 0], [1, 1, 1], 0.0)], frame_id='f')
    assert [
        c.category
        for c in marker_array_to_cuboids(MarkerArray(markers=stale.markers + msg.markers))
    ] == ['chair', 'chair']


def test_tilted_cube_is_rejected():
    msg = cuboids_to_marker_array([Cuboid('chair', [0, 0, 0], [1, 1, 1], 0.0)], frame_id='f')
    msg.markers[1].pose.orientation.x = 0.1
    with pytest.raises(MessageContentError, match='rotation about z only'):
        marker_array_to_cuboids(msg)


def test_builder_errors():
    cuboids = [Cuboid('chair', [0, 0, 0], [1, 1, 1], 0.0)]
    with pytest.raises(InputError, match='markers need a frame_id'):
        cuboids_to_marker_array(cuboids)
    with pytest.raises(InputError, match=r'alpha must be in \(0, 1\], got 1.5'):
        cuboids_to_marker_array(cuboids, frame_id='f', alpha=1.5)


def test_category_colours_are_stable_across_processes():
    names = ['chair', 'table', 'night_stand', 'sofa', 'lamp']
    code = (
        'from msg_adapters.markers import category_colour; '
        f'print([category_colour(n) for n in {names!r}])'
    )
    env = {**os.environ, 'PYTHONHASHSEED': '12345'}
    out = subprocess.run(
        [sys.executable, '-c', code], capture_output=True, text=True, env=env, check=True, cwd=REPO
    ).stdout
    assert out.strip() == str([category_colour(n) for n in names])
    assert all(category_colour(n) in PALETTE for n in names)
    assert len({category_colour(n) for n in names}) > 1


def polygon_area(poly: np.ndarray) -> float:
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


L_SHAPE = np.array([[0, 0], [4, 0], [4, 1], [1, 1], [1, 3], [0, 3]], dtype=float)


@pytest.mark.parametrize(
    'poly',
    [
        np.array([[-2, 1], [2, 1], [2, 5], [-2, 5]], dtype=float),
        L_SHAPE,
        L_SHAPE[::-1].copy(),  # clockwise
        np.array([[0, 0], [1, 0], [2, 0], [2, 2], [0, 2]], dtype=float),  # a collinear corner
        np.array([[0, 0], [3, 0], [3, 3], [2, 1], [1, 3], [0, 3], [0.5, 1.5]]),  # two notches
    ],
)
def test_triangulation_tiles_the_polygon(poly):
    for shift in range(len(poly)):  # every vertex gets to be the first one tried
        rolled = np.roll(poly, shift, axis=0)
        triangles = triangulate_polygon(rolled)
        areas = [polygon_area(rolled[list(t)]) for t in triangles]
        assert all(a > 0 for a in areas)  # counter-clockwise, non-degenerate
        assert sum(areas) == pytest.approx(abs(polygon_area(poly)))


def test_room_array_structure_and_round_trip():
    layout = RoomLayout(floor_polygon_xy_m=L_SHAPE - [2, -0.5], floor_z_m=-1.3, ceiling_z_m=1.4)
    msg = room_to_marker_array(layout, frame_id='upright', floor_alpha=0.3)
    clear, lines, floor = msg.markers
    assert clear.action == Marker.DELETEALL and clear.ns == 'room'
    assert (lines.type, lines.ns, lines.id) == (Marker.LINE_LIST, 'room', 0)
    assert (floor.type, floor.ns, floor.id) == (Marker.TRIANGLE_LIST, 'room', 1)
    n = len(L_SHAPE)
    assert len(lines.points) == 6 * n
    zs = np.array([p.z for p in lines.points])
    assert np.all(zs[: 2 * n] == -1.3) and np.all(zs[2 * n : 4 * n] == 1.4)
    np.testing.assert_array_equal(zs[4 * n :], np.tile([-1.3, 1.4], n))
    assert len(floor.points) == 3 * (n - 2) and all(p.z == -1.3 for p in floor.points)
    assert floor.color.a == pytest.approx(0.3) and lines.scale.x > 0
    assert lines.pose.orientation.w == 1.0
    back = marker_array_to_room(msg)
    np.testing.assert_allclose(back.floor_polygon_xy_m, layout.floor_polygon_xy_m, atol=1e-12)
    assert (back.floor_z_m, back.ceiling_z_m) == (-1.3, 1.4)


def test_room_reader_errors():
    with pytest.raises(MessageContentError, match="no LINE_LIST marker in ns 'room'"):
        marker_array_to_room(MarkerArray())
    layout = RoomLayout(floor_polygon_xy_m=L_SHAPE, floor_z_m=0.0, ceiling_z_m=2.5)
    msg = room_to_marker_array(layout, frame_id='f')
    msg.markers[1].points = msg.markers[1].points[:-1]
    with pytest.raises(MessageContentError, match=r'expected 6 N points .* got 35'):
        marker_array_to_room(msg)


def test_cuboids_in_a_tilted_camera_frame_round_trip() -> None:
    # camera optical frame <- z-up frame of a camera pitched down 20 degrees, rolled 3 degrees
    r_frame_box = Rotation.from_euler('xz', [-110.0, 3.0], degrees=True).as_matrix()
    boxes = [
        Cuboid('bed', [0.5, 3.0, -0.9], [2.0, 1.5, 0.6], 0.4, score=0.8),
        Cuboid('chair', [-1.0, 2.0, -1.0], [0.5, 0.5, 0.9], -2.0, score=0.3),
    ]
    msg = cuboids_to_marker_array(boxes, frame_id='camera_optical', r_frame_box=r_frame_box)
    cube = next(m for m in msg.markers if m.ns == 'cuboids/bed')
    np.testing.assert_allclose(
        [cube.pose.position.x, cube.pose.position.y, cube.pose.position.z],
        r_frame_box @ boxes[0].center_m,
    )
    back = marker_array_to_cuboids(msg, r_frame_box=r_frame_box)
    for a, b in zip(sorted(back, key=lambda c: c.category), boxes):
        np.testing.assert_allclose(a.center_m, b.center_m, atol=1e-9)
        assert math.remainder(a.yaw_rad - b.yaw_rad, 2 * math.pi) == pytest.approx(0, abs=1e-9)
        assert a.score == pytest.approx(b.score)
    with pytest.raises(MessageContentError, match='rotation about z only'):
        marker_array_to_cuboids(msg)  # read without the rotation: the boxes look tilted


@pytest.mark.parametrize('tilted', [False, True], ids=['identity', 'tilted'])
def test_batched_poses_match_per_box_scipy(tilted: bool) -> None:
    # The builder computes all quaternions at once; each must be the per-box scipy composition
    # (same sign too), and positions the per-box rotation of the centre / label anchor.
    rng = np.random.default_rng(20240611)
    r_frame_box = (
        Rotation.from_euler('xyz', [-107.0, 4.0, 2.5], degrees=True).as_matrix()
        if tilted
        else None
    )
    rotation = np.eye(3) if r_frame_box is None else r_frame_box
    cuboids = [
        Cuboid(
            category=CATEGORIES[i % len(CATEGORIES)],
            center_m=rng.uniform(-4, 4, 3),
            size_m=rng.uniform(0.1, 2.5, 3),
            yaw_rad=float(rng.uniform(-4 * np.pi, 4 * np.pi)),
            score=float(rng.uniform(0, 1)),
        )
        for i in range(40)
    ]
    msg = cuboids_to_marker_array(cuboids, frame_id='f', r_frame_box=r_frame_box)
    cubes, labels = msg.markers[1::2], msg.markers[2::2]
    for cuboid, cube, label in zip(cuboids, cubes, labels):
        expected = (
            Rotation.from_matrix(rotation) * Rotation.from_euler('z', cuboid.yaw_rad)
        ).as_quat()
        o = cube.pose.orientation
        np.testing.assert_allclose([o.x, o.y, o.z, o.w], expected, rtol=0, atol=1e-12)
        p = cube.pose.position
        np.testing.assert_allclose([p.x, p.y, p.z], rotation @ cuboid.center_m, atol=1e-12)
        anchor = cuboid.center_m + np.array([0.0, 0.0, cuboid.size_m[2] / 2 + 0.15])
        lp = label.pose.position
        np.testing.assert_allclose([lp.x, lp.y, lp.z], rotation @ anchor, atol=1e-12)
        assert all(isinstance(v, float) for v in (o.x, o.y, o.z, o.w, p.x, lp.z))
    back = marker_array_to_cuboids(msg, r_frame_box=r_frame_box)
    assert max(angle_difference(a.yaw_rad, b.yaw_rad) for a, b in zip(cuboids, back)) < 1e-9
