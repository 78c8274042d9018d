"""Manhattan-voxel features (thesis Sec. 3.2.1) on hand-made rooms."""

from __future__ import annotations

import numpy as np
import pytest
from layout_boxes import boxes_facing_y

from cog_ros.core.camera import PinholeCamera
from cog_ros.core.cog.normals import organized_normals
from cog_ros.core.datasets.sunrgbd import r_world_camera_from_r_tilt
from cog_ros.core.errors import InputError
from cog_ros.core.layout.manhattan_voxels import (
    CHANNELS,
    FEATURE_DIM,
    LAYERS,
    REGIONS,
    LayoutPoints,
    ManhattanVoxelParams,
    layout_points,
    manhattan_voxel_features,
    normal_bins,
)


def _walls(rng: np.random.Generator) -> LayoutPoints:
    """Points on the four walls of the room x in [-2, 2], y in [-1, 3], z in [0, 3], with the
    walls' inward normals."""
    n = 500
    z = rng.uniform(0, 3, n)
    t = rng.uniform(0, 1, n)
    walls = [
        (np.column_stack([np.full(n, -2.0), -1 + 4 * t, z]), (1, 0, 0)),  # left
        (np.column_stack([np.full(n, 2.0), -1 + 4 * t, z]), (-1, 0, 0)),  # right
        (np.column_stack([-2 + 4 * t, np.full(n, 3.0), z]), (0, -1, 0)),  # front
        (np.column_stack([-2 + 4 * t, np.full(n, -1.0), z]), (0, 1, 0)),  # back
    ]
    points = np.concatenate([p for p, _ in walls])
    normals = np.concatenate([np.tile(np.array(nv, float), (n, 1)) for _, nv in walls])
    return LayoutPoints(points, normals)


def _by_region(phi: np.ndarray) -> np.ndarray:
    """(K, 12) point share per region (summed over the layers)."""
    return phi.reshape(len(phi), LAYERS, REGIONS, CHANNELS)[:, :, :, 0].sum(axis=1)


def test_points_on_the_walls_of_the_true_room_fall_in_the_wall_regions() -> None:
    points = _walls(np.random.default_rng(1))
    phi = manhattan_voxel_features(
        points, boxes_facing_y((-2, 2, -1, 3), (-3, 3, -2, 4), (-1, 1, 0, 2), (-2, 2, -1, 3))
    )
    assert phi.shape == (4, FEATURE_DIM) == (4, 1872) and phi.dtype == np.float32
    shares = _by_region(phi)
    assert shares.sum(axis=1) == pytest.approx(np.ones(4), abs=1e-5)
    # regions: 0-3 interior, 4-7 near the wall, 8-11 exterior; sides left, right, front, back
    assert shares[0, 4:8].sum() == pytest.approx(1.0, abs=1e-5)
    # Each wall holds a quarter, but for the points in a 5 cm corner cell: equally near two
    # walls, they go to the first of left, right, front, back.
    assert shares[0, 4:8] == pytest.approx([0.25] * 4, abs=0.02)
    assert shares[1, :4].sum() == pytest.approx(1.0)  # a room 1 m larger: all inside
    assert shares[2, 8:].sum() == pytest.approx(1.0)  # a room 1 m smaller: all outside
    assert np.array_equal(phi[0], phi[3])
    # Each wall's points have the normal of that wall, in the horizontal ring.
    normals = phi[0].reshape(LAYERS, REGIONS, CHANNELS)[:, :, 1:].sum(axis=0)
    assert normals.sum() == pytest.approx(1.0, abs=1e-5)
    assert np.count_nonzero(normals.sum(axis=0) > 1e-6) == 4  # one normal bin per wall
    # Layers: the wall points are spread evenly over the 6 heights.
    layers = phi[0].reshape(LAYERS, REGIONS, CHANNELS)[:, :, 0].sum(axis=1)
    assert layers == pytest.approx(np.full(6, 1 / 6), abs=0.04)


def test_regions_follow_the_nearest_wall_with_45_degree_corners() -> None:
    # Room u in [-2, 2], v in [-1, 3]; each point sits at a 5 cm cell centre.
    points = np.array([
        [-1.725, 0.025],  # 0.275 m from the left wall, 1.025 m from the back: interior left
        [-1.125, -0.275],  # nearer the back (0.725) than the left (0.875): interior back
        [-1.525, -0.525],  # equally near left and back (0.475): the tie goes to the left
        [1.875, 2.875],  # 0.125 m from the right and the front wall: near-wall right (tie)
        [0.025, 2.925],  # 0.075 m inside the front wall: near-wall front
        [0.025, 3.175],  # 0.175 m beyond the front wall: exterior front
        [2.425, 3.075],  # 0.425 m beyond the right, 0.075 m beyond the front: exterior right
    ])  # fmt: skip
    cloud = LayoutPoints(np.column_stack([points, np.full(len(points), 1.5)]), np.zeros((7, 3)))
    phi = manhattan_voxel_features(cloud, boxes_facing_y((-2, 2, -1, 3)))
    region = phi[0].reshape(LAYERS, REGIONS, CHANNELS)[3, :, 0] * len(points)  # layer 3
    expected = np.zeros(REGIONS)
    for r in (0, 3, 0, 5, 6, 10, 9):  # kind * 4 + side (left, right, front, back)
        expected[r] += 1
    assert region == pytest.approx(expected, abs=1e-5)


def test_cubical_variant_ignores_the_walls() -> None:
    points = _walls(np.random.default_rng(2))
    params = ManhattanVoxelParams(cubical=True)
    phi = manhattan_voxel_features(
        points, boxes_facing_y((-2, 2, -1, 3), (-3, 3, -2, 4)), params=params
    )
    shares = _by_region(phi)
    assert shares.sum(axis=1) == pytest.approx([1.0, 1.0], abs=1e-5)
    # 4 x 3 cells over the floor: the wall points occupy only the border cells.
    inner = [5, 6]  # row 1, columns 1-2
    assert shares[0, inner].sum() == pytest.approx(0.0, abs=1e-6)


def test_normal_bins_follow_the_cog_definition() -> None:
    forward, side = np.array([0.0, 1.0]), np.array([1.0, 0.0])
    normals = np.array(
        [[0, 0, 1], [0, 1, 0], [1, 0, 0], [0, -1, 0], [0, 0, -1], [0, 0.7071, 0.7071]]
    )
    # up; horizontal ring sectors 0 (forward), 2 (side), 4 (backward); lower ring; upper ring
    assert normal_bins(normals, forward, side).tolist() == [0, 9, 11, 13, 17, 1]


def test_layout_points_of_a_flat_wall() -> None:
    camera = PinholeCamera.from_intrinsics(
        np.array([[100.0, 0, 40], [0, 100.0, 30], [0, 0, 1]]), 80, 60
    )
    depth = np.full((60, 80), 2.0)
    depth[:5] = np.nan
    level = r_world_camera_from_r_tilt(np.eye(3))
    points = layout_points(depth, camera, level, params=ManhattanVoxelParams(max_points=1000))
    assert points.points_m.shape == (1000, 3)
    assert points.points_m[:, 1] == pytest.approx(np.full(1000, 2.0))  # 2 m ahead
    inner = np.any(points.normals != 0, axis=1)
    assert inner.mean() > 0.8  # the plane fit needs neighbours: border pixels may lack one
    assert np.abs(points.normals[inner] @ [0, -1, 0]) == pytest.approx(1.0, abs=1e-6)


def test_normals_of_chosen_pixels_equal_the_full_image_ones() -> None:
    rng = np.random.default_rng(2)
    y, x = np.mgrid[0:40, 0:50]
    depth = 2.0 + 0.01 * x + 0.02 * np.sin(y / 3.0) + rng.normal(0, 1e-3, (40, 50))
    depth[5:9, 10:20] = np.nan
    camera = PinholeCamera.from_intrinsics(
        np.array([[60.0, 0, 25], [0, 60.0, 20], [0, 0, 1]]), 50, 40
    )
    optical = camera.backproject(depth)
    full = organized_normals(optical, window_px=5).reshape(-1, 3)
    chosen = rng.choice(2000, 300, replace=False)
    np.testing.assert_array_equal(
        organized_normals(optical, window_px=5, pixels=chosen), full[chosen]
    )
    with pytest.raises(InputError, match='pixels'):
        organized_normals(optical, window_px=5, pixels=np.array([2000]))
