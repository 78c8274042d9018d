"""The learned Manhattan-voxel layout: examples, mining, S-SVM training, model files, CLI."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

from cog_ros.core.cog.scene_features import sunrgbd_rgbd
from cog_ros.core.datasets.sunrgbd import read_sunrgbd_frame
from cog_ros.core.errors import DatasetError, InputError
from cog_ros.core.layout.learned import (
    LayoutModel,
    LayoutTrainingParams,
    behind_camera_prior_m,
    layout_example,
    layout_feature_dim,
    mine_layout_example,
    predict_layout,
    room_behind_camera_m,
    room_height_prior_m,
    train_layout,
)
from cog_ros.core.layout.manhattan_voxels import (
    ManhattanVoxelParams,
    manhattan_voxel_features,
)
from cog_ros.core.layout.model_io import load_layout_model, save_layout_model
from cog_ros.core.scene3d import RoomLayout
from cog_ros.core.synthetic.indoor.generate import (
    synthesize_indoor_frame,
    write_synthetic_indoor_frame,
)
from cog_ros.tools.cli import main

REPO = Path(__file__).resolve().parents[2]

VOXELS = ManhattanVoxelParams(max_points=2000)


@pytest.fixture(scope='module')
def frames(tmp_path_factory) -> tuple[Path, list]:
    root = tmp_path_factory.mktemp('layout_data')
    folders = [
        write_synthetic_indoor_frame(root, synthesize_indoor_frame(11, i, image_scale=0.5))
        for i in range(3)
    ]
    examples = []
    for folder in folders:
        frame = read_sunrgbd_frame(folder)
        _, depth, camera, rotation = sunrgbd_rgbd(frame)
        examples.append(
            layout_example(folder.name, depth, camera, rotation, frame.layout, voxel_params=VOXELS)
        )
    return root, examples


def test_examples_target_the_best_hypothesis_and_mining_finds_the_violators(frames) -> None:
    _, examples = frames
    for example in examples:
        assert example.loss[example.target] == pytest.approx(0.0)
        assert np.all((example.loss >= 0) & (example.loss <= 1))
        assert example.target_iou > 50
        mined = mine_layout_example(
            example, w=np.zeros(layout_feature_dim(VOXELS)), voxel_params=VOXELS, top_k=5
        )
        # With w = 0 the most violating hypotheses are the ones with the largest loss.
        assert mined.hinge == pytest.approx(example.loss.max())
        assert mined.losses.tolist() == sorted(example.loss, reverse=True)[:5]
        phi = manhattan_voxel_features(example.points, example.hyps, params=VOXELS)
        phi = np.concatenate([phi, example.visibility], axis=1)
        assert np.allclose(mined.psi, phi[example.target] - phi[mined.keys], atol=1e-6)


def test_training_reduces_the_gap_and_the_model_round_trips(frames, tmp_path: Path) -> None:
    _, examples = frames
    training = LayoutTrainingParams(rounds=3, epochs_per_round=4)
    w, log = train_layout(examples, tmp_path / 'solver', training=training, voxel_params=VOXELS)
    gaps = [p['duality_gap'] for p in log['passes']]
    assert all(p['primal'] >= p['dual'] - 1e-9 for p in log['passes'])
    assert gaps[-1] < gaps[0] and np.any(w != 0)
    model = LayoutModel(
        w, voxel_params=VOXELS, metadata={'passes': len(gaps)}, behind_camera_m=0.75,
        room_height_m=2.65,
    )  # fmt: skip
    npz, meta = save_layout_model(tmp_path / 'layout', model)
    loaded = load_layout_model(npz)
    assert np.array_equal(loaded.w, w) and loaded.voxel_params == VOXELS
    assert loaded.behind_camera_m == 0.75 and loaded.room_height_m == 2.65
    assert log['behind_camera_m'] == behind_camera_prior_m(examples) >= 0
    heights = sorted(e.room_height_m for e in examples)
    assert heights[0] > 2.0  # the annotated rooms' floor-to-ceiling heights
    assert log['room_height_m'] == room_height_prior_m(examples)
    assert abs(log['room_height_m'] - float(np.median(heights))) <= 0.025 + 1e-9
    older = {k: v for k, v in json.loads(meta.read_text()).items() if k != 'room_height_m'}
    meta.write_text(json.dumps(older))
    assert load_layout_model(npz).room_height_m == 0.0  # a model from before the prior
    meta.write_text(json.dumps({**older, 'room_height_m': -1}))
    with pytest.raises(DatasetError, match='room_height_m'):
        load_layout_model(npz)
    save_layout_model(tmp_path / 'layout', model)
    assert loaded.metadata == {'passes': 3}
    doc = json.loads(meta.read_text())
    meta.write_text(json.dumps({**doc, 'format_version': 7}))
    with pytest.raises(DatasetError, match=r'format_version 4, got .* 7'):
        load_layout_model(npz)
    with pytest.raises(DatasetError, match='model file not found'):
        load_layout_model(tmp_path / 'missing')
    with pytest.raises(InputError, match='1880 weights'):
        LayoutModel(np.zeros(4))


def test_prediction_is_a_hypothesis_room(frames, tmp_path: Path) -> None:
    root, examples = frames
    folder = next(root.rglob('synth_11_000000'))
    frame = read_sunrgbd_frame(folder)
    _, depth, camera, rotation = sunrgbd_rgbd(frame)
    w, _ = train_layout(
        examples, tmp_path, training=LayoutTrainingParams(rounds=2), voxel_params=VOXELS
    )
    prediction = predict_layout(depth, camera, rotation, LayoutModel(w, voxel_params=VOXELS))
    assert prediction.layout is not None and prediction.hypotheses == len(examples[0].hyps)
    assert prediction.layout.floor_z_m == pytest.approx(examples[0].hyps.floor_z_m)
    blind = predict_layout(np.full_like(depth, np.nan), camera, rotation, LayoutModel(w))
    assert blind.layout is None and 'valid points' in blind.reason
    # The reach prior moves only a back wall at the camera, 1.5 m behind it, out of view.
    behind = predict_layout(
        depth, camera, rotation, LayoutModel(w, voxel_params=VOXELS, behind_camera_m=1.5)
    )
    plain, moved = prediction.layout.floor_polygon_xy_m, behind.layout.floor_polygon_xy_m
    assert np.allclose(plain[2:], moved[2:])  # the front corners stay
    forward = (plain[3] - plain[0]) / np.linalg.norm(plain[3] - plain[0])
    v0 = float(plain[0] @ forward)  # the back wall along the room's forward axis (<= 0)
    assert float(moved[0] @ forward) == pytest.approx(min(v0, -1.5), abs=1e-9)
    assert float(moved[1] @ forward) == pytest.approx(min(v0, -1.5), abs=1e-9)
    # The height prior raises only a ceiling lower than that above the floor.
    top = prediction.layout.ceiling_z_m - prediction.layout.floor_z_m
    for height in (top + 1.0, top - 0.5):
        raised = predict_layout(
            depth, camera, rotation, LayoutModel(w, voxel_params=VOXELS, room_height_m=height)
        ).layout
        assert raised is not None and np.array_equal(raised.floor_polygon_xy_m, plain)
        assert raised.floor_z_m == prediction.layout.floor_z_m
        assert raised.ceiling_z_m == pytest.approx(
            max(prediction.layout.ceiling_z_m, raised.floor_z_m + height)
        )


def test_reach_behind_the_camera_of_a_room() -> None:
    room = RoomLayout(np.array([[-2.0, -1.2], [3.0, -1.2], [3.0, 4.0], [-2.0, 4.0]]), 0.0, 3.0)
    assert room_behind_camera_m(room, math.pi / 2) == pytest.approx(1.2)  # forward +y
    assert room_behind_camera_m(room, 0.0) == pytest.approx(2.0)  # forward +x: back at x = -2
    assert room_behind_camera_m(room, math.pi) == pytest.approx(3.0)  # forward -x: x = 3
    ahead = RoomLayout(room.floor_polygon_xy_m + np.array([0.0, 2.0]), 0.0, 3.0)
    assert room_behind_camera_m(ahead, math.pi / 2) == 0.0  # all of it in front


def test_train_and_eval_layout_commands(frames, tmp_path: Path, capsys) -> None:
    root, _ = frames
    model = tmp_path / 'model'
    argv = ['train', 'layout', '--data', str(root), '-o', str(model), '--rounds', '2']
    assert main([*argv, '--workers', '1']) == 0
    report = tmp_path / 'eval.json'
    common = ['eval', 'layout', '--data', str(root), '--json', str(report)]
    assert main([*common, '--method', 'manhattan', '--model', f'{model}.npz']) == 0
    doc = json.loads(report.read_text())
    assert doc['method'] == 'manhattan' and len(doc['frames']) == 3
    assert all(0 < f['free_space_iou'] <= 100 for f in doc['frames'])
    pictures = tmp_path / 'pictures'
    render = ['render', 'layout', '--data', str(root), '-o', str(pictures)]
    assert main([*render, '--method', 'manhattan', '--model', f'{model}.npz']) == 0
    pngs = sorted(pictures.glob('*.png'))
    assert [p.name.split('__')[-1] for p in pngs] == [
        f.split('/')[-1] + '.png' for f in sorted(f['frame'] for f in doc['frames'])
    ]
    assert cv2.imread(str(pngs[0])).shape[0] == 480
    printed = capsys.readouterr().out
    for f in doc['frames']:  # the pictures show the numbers eval reports
        assert f'{f["free_space_iou"]:10.1f}' in printed
    assert main([*common, '--method', 'planefit']) == 0
    planefit = json.loads(report.read_text())
    assert planefit['method'] == 'planefit' and len(planefit['frames']) == 3
    assert planefit['method_params']['min_plane_share'] == 0.03  # the node's config
    assert main(common) == 0  # layout_node's default: manhattan with the packaged model
    default = json.loads(report.read_text())
    assert default['method'] == 'manhattan'
    assert default['model'] == str(REPO / 'models' / 'layout_manhattan')
    assert main(['train', 'cog', '--data', str(root), '-o', str(tmp_path / 'm')]) == 2
    assert '--categories is required' in capsys.readouterr().err


def test_resumed_training_gives_the_same_weights(frames, tmp_path: Path) -> None:
    _, examples = frames
    three = LayoutTrainingParams(rounds=3, epochs_per_round=2)
    w_full, log_full = train_layout(
        examples, tmp_path / 'full', training=three, voxel_params=VOXELS
    )
    # A run stopped after its first round, then resumed (more rounds than it ran).
    one = LayoutTrainingParams(rounds=1, epochs_per_round=2)
    train_layout(examples, tmp_path / 'part', training=one, voxel_params=VOXELS)
    w, log = train_layout(
        examples, tmp_path / 'part', training=three, voxel_params=VOXELS, resume=True
    )
    assert np.array_equal(w, w_full)
    assert [p['duality_gap'] for p in log['passes']] == [
        p['duality_gap'] for p in log_full['passes']
    ]
    # A finished run resumed again returns its weights without mining.
    again, _ = train_layout(
        examples, tmp_path / 'full', training=three, voxel_params=VOXELS, resume=True
    )
    assert np.array_equal(again, w_full)
    with pytest.raises(InputError, match='made for other frames or parameters'):
        train_layout(examples[:2], tmp_path / 'full', training=three, resume=True)


def test_train_layout_resumes_from_its_example_cache(frames, tmp_path: Path) -> None:
    root, _ = frames
    model = tmp_path / 'model'
    argv = ['train', 'layout', '--data', str(root), '-o', str(model), '--rounds', '2']
    assert main([*argv, '--workers', '1']) == 0
    with np.load(f'{model}.npz') as z:
        first = z['w']
    cache = tmp_path / 'model.work' / 'frames'
    manifest = json.loads((cache / 'manifest.json').read_text())
    names = sorted(manifest['frames'])
    assert len(names) == 3 and set(manifest['frames'].values()) == {'ok'}
    last = cache / f'{names[-1].replace("/", "__")}.npz'
    first_file = cache / f'{names[0].replace("/", "__")}.npz'
    # As if stopped while the last frame's example was being built, before the solver ran.
    last.unlink()
    del manifest['frames'][names[-1]]
    (cache / 'manifest.json').write_text(json.dumps(manifest))
    shutil.rmtree(tmp_path / 'model.work' / 'solver')
    kept = first_file.stat().st_mtime_ns
    assert main([*argv, '--workers', '1', '--resume']) == 0
    assert first_file.stat().st_mtime_ns == kept  # read back, not rebuilt
    assert last.is_file()
    with np.load(f'{model}.npz') as z:
        assert np.array_equal(z['w'], first)
