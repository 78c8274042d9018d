"""Scene-layout RBFs of the first-stage descriptor (thesis §3.3.1, ``CogParams.layout_rbf``)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from cog_ros.core.cog.descriptor import cuboid_features
from cog_ros.core.cog.detector import CogModel
from cog_ros.core.cog.hypotheses import HypothesisParams, SizeTemplates, window_grids
from cog_ros.core.cog.layout_features import layout_rbfs, scene_room, window_extras
from cog_ros.core.cog.model_io import load_cog_model, save_cog_model
from cog_ros.core.cog.params import LAYOUT_RBF_DIM, CogParams
from cog_ros.core.cog.scene_features import prepare_sunrgbd_scene
from cog_ros.core.datasets.sunrgbd import read_sunrgbd_frame
from cog_ros.core.scene3d import RoomLayout

FRAME = Path(__file__).resolve().parents[3] / 'shared/data/sunrgbd/SUNRGBD/kv1/b3dodata/img_0063'
ROOM = RoomLayout(np.array([[-2.0, -1.0], [2.0, -1.0], [2.0, 4.0], [-2.0, 4.0]]), -1.3, 1.2)


def _rbf(x: float, centres: np.ndarray) -> np.ndarray:
    return np.exp(-((x - centres) ** 2) / (2 * 0.5**2))


def test_distance_and_angle_to_the_nearest_wall() -> None:
    # (1, 1.5): nearest wall x = 2 at 1.0 m, running along y; (0, 3.5): y = 4 at 0.5 m, along x.
    centers = np.array([[1.0, 1.5, -0.8], [1.0, 1.5, -0.8], [0.0, 3.5, -0.8]])
    yaws = np.array([math.pi / 2, 0.0, 0.0])
    out = layout_rbfs(centers, yaws, ROOM)
    assert out.shape == (3, LAYOUT_RBF_DIM) == (3, 17) and out.dtype == np.float32
    distances, cosines = np.arange(11) * 0.5, np.linspace(0, 1, 6)
    for row, (d, c) in zip(out, [(1.0, 1.0), (1.0, 0.0), (0.5, 1.0)]):
        np.testing.assert_allclose(row[:11], _rbf(d, distances), atol=1e-6)
        np.testing.assert_allclose(row[11:], _rbf(c, cosines), atol=1e-6)
    np.testing.assert_array_equal(layout_rbfs(centers, yaws, None), 0.0)
    assert window_extras(centers, yaws, ROOM, params=CogParams()).shape == (3, 11)
    both = window_extras(centers, yaws, ROOM, params=CogParams(layout_rbf=True))
    np.testing.assert_array_equal(both[:, 11:], out)


@pytest.fixture(scope='module')
def real_scene():
    params = CogParams(max_points=20_000)
    frame = read_sunrgbd_frame(FRAME)
    return frame, prepare_sunrgbd_scene(frame, params=params, rng=np.random.default_rng(0))


def test_descriptor_and_grids_carry_the_room_of_the_points(real_scene) -> None:
    frame, scene = real_scene
    plain, layout = CogParams(max_points=20_000), CogParams(max_points=20_000, layout_rbf=True)
    assert layout.descriptor_dim == plain.descriptor_dim + 17
    room = scene_room(scene)
    assert room is not None
    chair = next(c for c in frame.objects if c.category == 'chair')
    with_layout = cuboid_features(scene, [chair], params=layout)
    without = cuboid_features(scene, [chair], params=plain)
    np.testing.assert_array_equal(with_layout[:, : plain.descriptor_dim - 1], without[:, :-1])
    np.testing.assert_allclose(
        with_layout[:, -18:-1],
        layout_rbfs(chair.center_m[None], np.array([chair.yaw_rad]), room),
        atol=1e-6,
    )
    assert with_layout[0, -1] == 1.0 and with_layout[0, -18:-1].max() > 0.1
    # Binned and mirrored grids give their windows the layout RBFs the exact descriptor gives.
    sizes = SizeTemplates('chair', np.array([[0.5, 0.5, 0.9]]))
    floor = float(np.quantile(scene.points_m[:, 2], 0.005))
    hyp = HypothesisParams(num_yaws=4)
    grids = list(window_grids(scene, sizes, floor, params=layout, hypothesis_params=hyp))
    assert [g.mirrored for g in grids] == [False, True, False, True]
    for grid in grids:
        index = np.linspace(0, len(grid) - 1, 12).astype(int)
        exact = cuboid_features(scene, grid.cuboids(index, 'chair'), params=layout)
        np.testing.assert_allclose(
            grid.features(index, params=layout)[:, -18:], exact[:, -18:], atol=1e-5
        )


def test_model_round_trip_keeps_the_layout_features(tmp_path: Path) -> None:
    params = CogParams(layout_rbf=True)
    w = np.random.default_rng(2).normal(size=params.descriptor_dim)
    model = CogModel('bed', w, SizeTemplates('bed', np.array([[2.0, 1.5, 1.0]])), params=params)
    save_cog_model(tmp_path / 'cog_bed.npz', model)
    loaded = load_cog_model(tmp_path / 'cog_bed.npz')
    assert loaded.params.layout_rbf and loaded.w.shape == (7572 + 17,)
    np.testing.assert_array_equal(loaded.w, model.w)
    plain = load_cog_model(_saved(tmp_path / 'old', CogParams()))
    assert not plain.params.layout_rbf and plain.w.shape == (7572,)


def _saved(folder: Path, params: CogParams) -> Path:
    w = np.zeros(params.descriptor_dim)
    model = CogModel('bed', w, SizeTemplates('bed', np.array([[2.0, 1.5, 1.0]])), params=params)
    return save_cog_model(folder / 'cog_bed.npz', model)[0]
