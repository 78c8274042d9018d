"""Scalable COG training: array IoU, scene cache, mining, working-set S-SVM, resumable rounds."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from cog_ros.core.cog.detector import AnnotatedScene, annotate_frame
from cog_ros.core.cog.hypotheses import HypothesisParams, SizeTemplates, window_grids
from cog_ros.core.cog.mining import EMPTY_KEY, mine_frame, window_losses
from cog_ros.core.cog.params import CELL_CHANNELS, COG_CHANNELS, CogParams, descriptor_mask
from cog_ros.core.cog.scene_cache import load_scene_features, save_scene_features
from cog_ros.core.cog.ssvm import SsvmExample, cuboid_loss, train_ssvm
from cog_ros.core.cog.training import TrainingFrame, TrainingParams, train_category
from cog_ros.core.cog.working_set import WorkingSetSsvm
from cog_ros.core.errors import DatasetError, InputError
from cog_ros.core.geometry.cuboid_overlap import box_array_iou_matrix, cuboid_iou_matrix
from cog_ros.core.scene3d import Cuboid
from cog_ros.core.synthetic.indoor.generate import synthesize_indoor_frame

PARAMS = CogParams()
HYP = HypothesisParams(num_yaws=4)


@pytest.fixture(scope='module')
def scenes() -> list[AnnotatedScene]:
    frames = [
        synthesize_indoor_frame(5, i, room_type='bedroom', image_scale=0.3).frame for i in range(4)
    ]
    return [annotate_frame(f, params=PARAMS, hypothesis_params=HYP) for f in frames]


def _beds(item: AnnotatedScene) -> list[Cuboid]:
    return [b for b in item.boxes if b.category == 'bed']


def test_array_iou_equals_cuboid_iou() -> None:
    rng = np.random.default_rng(3)
    a = [
        Cuboid('x', rng.uniform(-1, 1, 3), rng.uniform(0.3, 2, 3), rng.uniform(0, 7))
        for _ in range(30)
    ]
    b = [
        Cuboid('x', rng.uniform(-1, 1, 3), rng.uniform(0.3, 2, 3), rng.uniform(0, 7))
        for _ in range(7)
    ]
    got = box_array_iou_matrix(
        np.array([c.center_m for c in a]),
        np.array([c.size_m for c in a]),
        np.array([c.yaw_rad for c in a]),
        np.array([c.center_m for c in b]),
        np.array([c.size_m for c in b]),
        np.array([c.yaw_rad for c in b]),
    )
    np.testing.assert_allclose(got, cuboid_iou_matrix(a, b), atol=1e-12)
    assert got.max() > 0.05  # the case is not trivially all-zero
    with pytest.raises(InputError, match='positive sizes'):
        box_array_iou_matrix(np.zeros((1, 3)), np.zeros(3), 0.0, np.zeros((1, 3)), np.ones(3), 0.0)


def test_scene_cache_round_trip_is_exact(scenes: list[AnnotatedScene], tmp_path: Path) -> None:
    scene = scenes[0].scene
    path = save_scene_features(tmp_path / 'a.npz', scene, params=PARAMS)
    back = load_scene_features(path, params=PARAMS)
    for name in ('points_m', 'normals', 'cog_terms', 'normal_band', 'pixel_uv'):
        np.testing.assert_array_equal(getattr(back, name), getattr(scene, name))
    np.testing.assert_array_equal(back.index.starts, scene.index.starts)
    np.testing.assert_array_equal(back.camera.k, scene.camera.k)
    assert back.point_weight == scene.point_weight
    templates = SizeTemplates('bed', [[2.0, 1.6, 0.6]])
    w = np.random.default_rng(0).normal(size=PARAMS.descriptor_dim)
    floor = scenes[0].floor_z_m
    for g1, g2 in zip(
        window_grids(scene, templates, floor, params=PARAMS, hypothesis_params=HYP),
        window_grids(back, templates, floor, params=PARAMS, hypothesis_params=HYP),
    ):
        np.testing.assert_array_equal(g1.scores(w, params=PARAMS), g2.scores(w, params=PARAMS))
    # Cell counts describe hypotheses, not the scene: a 3-cell small-object model shares it.
    assert load_scene_features(path, params=CogParams(cells_per_axis=3)).num_points == len(
        scene.points_m
    )
    with pytest.raises(DatasetError, match='other feature parameters'):
        load_scene_features(path, params=CogParams(max_points=1000))
    with pytest.raises(DatasetError, match='other feature parameters'):
        load_scene_features(path, params=CogParams(orientation_bins='image'))
    (tmp_path / 'bad.npz').write_bytes(b'not a zip')
    with pytest.raises(DatasetError, match=r'bad\.npz: not a readable scene-feature cache'):
        load_scene_features(tmp_path / 'bad.npz', params=PARAMS)
    assert not list(tmp_path.glob('.*tmp'))


def test_window_losses_match_the_cuboid_loss(scenes: list[AnnotatedScene]) -> None:
    item = scenes[1]
    neighbour = Cuboid(
        'bed', _beds(item)[0].center_m + np.array([0.8, 0.3, 0]), [2, 1.5, 0.6], 0.4
    )
    truths = [*_beds(item), neighbour]
    grid = next(
        g
        for g in window_grids(
            item.scene,
            SizeTemplates('bed', [[2.0, 1.5, 0.6]]),
            item.floor_z_m,
            params=PARAMS,
            hypothesis_params=HYP,
        )
        if len(g)
    )
    loss, allowed = window_losses(grid, truths, item.floor_z_m)
    boxes = grid.cuboids(np.arange(len(grid)))
    iou = cuboid_iou_matrix(boxes, truths)
    for j, truth in enumerate(truths):
        np.testing.assert_allclose(loss[:, j], cuboid_loss(truth, boxes), atol=1e-9)
        others = np.delete(iou, j, axis=1).max(axis=1)
        np.testing.assert_array_equal(allowed[:, j], others <= iou[:, j])
    assert (loss < 1).any() and not allowed.all()


def test_mined_hinge_is_exact_loss_augmented_inference(scenes: list[AnnotatedScene]) -> None:
    """Brute force over every window descriptor (slow path): same hinge, same worst window."""
    item = scenes[2]
    templates = SizeTemplates('bed', [[2.0, 1.5, 0.6], [2.1, 1.8, 0.9]])
    w = np.random.default_rng(1).normal(size=PARAMS.descriptor_dim) * 0.01
    truths = _beds(item)
    mined = mine_frame(
        item.scene,
        item.floor_z_m,
        truths,
        templates,
        w,
        params=PARAMS,
        hypothesis_params=HYP,
        top_k=3,
    )
    feats, losses, allowed = [], [], []
    for grid in window_grids(
        item.scene, templates, item.floor_z_m, params=PARAMS, hypothesis_params=HYP
    ):
        if len(grid):
            feats.append(grid.features(np.arange(len(grid)), params=PARAMS).astype(np.float64))
            loss, ok = window_losses(grid, truths, item.floor_z_m)
            losses.append(loss)
            allowed.append(ok)
    phi, loss, ok = np.concatenate(feats), np.concatenate(losses), np.concatenate(allowed)
    for j, example in enumerate(mined):
        true_score = example.phi_true.astype(np.float64) @ w
        value = np.where(ok[:, j], phi @ w + loss[:, j], -np.inf)
        expected = max(0.0, value.max() - true_score, 1.0 - true_score)
        assert example.positive and example.hinge == pytest.approx(expected, rel=1e-6, abs=1e-6)
        assert len(example.psi) == 3 and len(set(example.keys)) == 3
        worst = int(np.argmax(value))
        np.testing.assert_allclose(example.psi[0], example.phi_true - phi[worst], atol=1e-5)
        assert example.losses[0] == pytest.approx(loss[worst, j])
    negative = mine_frame(
        item.scene, item.floor_z_m, [], templates, w, params=PARAMS, hypothesis_params=HYP
    )
    assert len(negative) == 1 and not negative[0].positive
    assert negative[0].hinge == pytest.approx(max(0.0, 1.0 + (phi @ w).max()), rel=1e-6)
    assert np.all(negative[0].losses == 1.0) and not np.any(negative[0].phi_true)


def _toy_problem(seed: int = 0, n: int = 25, labels: int = 6, dim: int = 8):
    rng = np.random.default_rng(seed)
    phis = rng.normal(size=(n, labels, dim))
    truth = rng.integers(0, labels, n)
    loss = np.ones((n, labels))
    loss[np.arange(n), truth] = 0
    return phis, truth, loss


def test_working_sets_reach_the_exact_bcfw_optimum(tmp_path: Path) -> None:
    phis, truth, loss = _toy_problem()
    n, labels, dim = phis.shape
    lam = 0.1

    def oracle(i: int):
        def f(w: np.ndarray):
            k = int(np.argmax(loss[i] + phis[i] @ w))
            return phis[i, k], loss[i, k]

        return f

    examples = [SsvmExample(phis[i, truth[i]], oracle(i)) for i in range(n)]
    ref = train_ssvm(
        examples, lam=lam, max_epochs=400, rng=np.random.default_rng(1), gap_tolerance=1e-6
    )
    solver = WorkingSetSsvm.create(
        tmp_path, num_examples=n, dim=dim, lam=lam, max_constraints=labels
    )
    for i in range(n):
        other = np.array([k for k in range(labels) if k != truth[i]])
        assert (
            solver.add(i, phis[i, truth[i]] - phis[i, other], loss[i, other], other) == labels - 1
        )
        assert solver.add(i, phis[i, truth[i]] - phis[i, other], loss[i, other], other) == 0
    for e in range(400):
        solver.solve_epoch(np.random.default_rng(e))
    hinges = np.array(
        [
            max(0.0, (loss[i] + phis[i] @ solver.w).max() - phis[i, truth[i]] @ solver.w)
            for i in range(n)
        ]
    )
    gap = solver.primal(hinges) - solver.dual()
    assert -1e-6 <= gap < 5e-3
    assert solver.primal(hinges) == pytest.approx(ref.primal[-1], abs=5e-3)
    solver.save()
    with pytest.raises(InputError, match='another training run is using this folder'):
        WorkingSetSsvm.open(tmp_path)  # the first solver still holds the folder
    assert len(list((tmp_path / 'examples').glob('*.npy'))) == n  # and nothing was deleted
    solver.close()
    back = WorkingSetSsvm.open(tmp_path)
    np.testing.assert_array_equal(back.w, solver.w)
    np.testing.assert_array_equal(back.alpha, solver.alpha)
    w_before = back.w.copy()
    back.recompute()
    np.testing.assert_allclose(back.w, w_before, atol=1e-9)
    assert len(list((tmp_path / 'examples').glob('*.npy'))) == n
    back.close()


def test_full_working_set_evicts_only_unweighted_constraints(tmp_path: Path) -> None:
    solver = WorkingSetSsvm.create(tmp_path, num_examples=1, dim=3, lam=1.0, max_constraints=3)
    solver.add(0, np.array([[1.0, 0, 0]]), np.ones(1), np.array([EMPTY_KEY]))
    solver.add(0, -np.eye(3)[1:], np.ones(2), np.array([1, 2]))
    solver.solve_epoch(np.random.default_rng(0))
    weighted = set(solver.key[0, : solver.count[0]][solver.alpha[0, : solver.count[0]] > 0])
    assert weighted
    solver.add(0, -np.ones((2, 3)), np.ones(2), np.array([7, 8]))
    keys = set(solver.key[0, : solver.count[0]])
    assert solver.count[0] == 3 and weighted <= keys
    solver.save()
    assert len(list((tmp_path / 'examples').glob('*.npy'))) == 1
    solver.close()


def _frames(scenes: list[AnnotatedScene]) -> list[TrainingFrame]:
    return [
        TrainingFrame(str(k), tuple(_beds(s)), lambda s=s: (s.scene, s.floor_z_m))
        for k, s in enumerate(scenes)
    ] + [TrainingFrame('negative', (), lambda: (scenes[0].scene, scenes[0].floor_z_m + 0.9))]


class _Stop(Exception):
    pass


def test_training_resumes_exactly_after_a_kill_anywhere(
    scenes: list[AnnotatedScene], tmp_path: Path
) -> None:
    frames = _frames(scenes[:3])
    templates = SizeTemplates.from_boxes('bed', [b for f in frames for b in f.truths])
    training = TrainingParams(rounds=3, epochs_per_round=3, checkpoint_every_frames=1)
    kwargs = dict(params=PARAMS, hypothesis_params=HYP, training=training, seed=4)
    whole = train_category(frames, 'bed', templates, tmp_path / 'whole', **kwargs)
    assert len(whole.log['passes']) == 3 and len(whole.log['epochs']) == 6
    gaps = [p['duality_gap'] for p in whole.log['passes']]
    assert gaps[0] == pytest.approx(1.0) and gaps[-1] < gaps[0] and min(gaps) >= -1e-9

    calls = {'frame': 0, 'epoch': 0}

    def kill_in_pass(r: int, f: int, _s: float) -> None:
        if r == 1 and f == 2:
            raise _Stop

    def kill_in_epoch(entry) -> None:
        if entry['round'] == 1 and entry['epoch'] == 1:
            raise _Stop

    work = tmp_path / 'killed'
    with pytest.raises(_Stop):
        train_category(frames, 'bed', templates, work, on_frame=kill_in_pass, **kwargs)
    with pytest.raises(_Stop):
        train_category(
            frames, 'bed', templates, work, resume=True, on_epoch=kill_in_epoch, **kwargs
        )
    resumed = train_category(
        frames,
        'bed',
        templates,
        work,
        resume=True,
        on_frame=lambda *a: calls.__setitem__('frame', 1),
        **kwargs,
    )
    assert calls['frame'] == 1
    np.testing.assert_allclose(resumed.w, whole.w, rtol=0, atol=1e-9)
    assert [p['duality_gap'] for p in resumed.log['passes']] == pytest.approx(gaps, abs=1e-9)
    again = train_category(
        frames, 'bed', templates, work, resume=True, on_frame=lambda *a: 1 / 0, **kwargs
    )
    np.testing.assert_array_equal(again.w, resumed.w)  # finished: nothing recomputed
    more = replace(training, rounds=4)
    extended = train_category(
        frames, 'bed', templates, work, resume=True, **{**kwargs, 'training': more}
    )
    fresh = train_category(
        frames, 'bed', templates, tmp_path / 'fresh4', **{**kwargs, 'training': more}
    )
    assert len(extended.log['passes']) == 4
    np.testing.assert_allclose(extended.w, fresh.w, rtol=0, atol=1e-9)
    with pytest.raises(InputError, match='made for other frames'):
        train_category(frames[:2], 'bed', templates, work, resume=True, **kwargs)


def test_scores_are_calibrated_around_zero(scenes: list[AnnotatedScene], tmp_path: Path) -> None:
    """With negatives and the empty output the bias is learned: true beds score above the
    best window of a frame without beds (here: a floor lifted above the furniture)."""
    frames = _frames(scenes[:3])
    templates = SizeTemplates.from_boxes('bed', [b for f in frames for b in f.truths])
    outcome = train_category(
        frames,
        'bed',
        templates,
        tmp_path,
        params=PARAMS,
        hypothesis_params=HYP,
        training=TrainingParams(rounds=4, epochs_per_round=6),
    )
    w = outcome.w
    assert abs(w[-1]) > 1e-6  # the bias weight is used
    positive = [
        m
        for f in frames[:3]
        for m in mine_frame(
            *f.load(), f.truths, templates, w, params=PARAMS, hypothesis_params=HYP
        )
    ]
    assert np.mean([float(m.phi_true.astype(np.float64) @ w) > 0 for m in positive]) >= 0.5
    assert not math.isnan(outcome.log['duality_gap'])


def test_geom_feature_set_learns_without_the_cog_channels(
    scenes: list[AnnotatedScene], tmp_path: Path
) -> None:
    """The Table 3.1 ablation: weights on the COG channels stay exactly zero, the rest learn."""
    frames = _frames(scenes[:3])
    templates = SizeTemplates.from_boxes('bed', [b for f in frames for b in f.truths])
    kwargs = dict(params=PARAMS, hypothesis_params=HYP)
    geom = TrainingParams(rounds=2, epochs_per_round=2, feature_set='geom')
    outcome = train_category(frames, 'bed', templates, tmp_path / 'geom', training=geom, **kwargs)
    cells = outcome.w[: PARAMS.cells * CELL_CHANNELS].reshape(PARAMS.cells, CELL_CHANNELS)
    assert np.all(cells[:, COG_CHANNELS] == 0.0)
    assert np.count_nonzero(cells[:, : COG_CHANNELS.start]) > 0 and outcome.w[-1] != 0.0
    full_set = replace(geom, feature_set='geom+cog')
    full = train_category(frames, 'bed', templates, tmp_path / 'full', training=full_set, **kwargs)
    full_cells = full.w[: PARAMS.cells * CELL_CHANNELS].reshape(PARAMS.cells, CELL_CHANNELS)
    assert np.count_nonzero(full_cells[:, COG_CHANNELS]) > 0
    mask = descriptor_mask(PARAMS, 'geom')
    mined = mine_frame(
        *frames[0].load(),
        frames[0].truths,
        templates,
        outcome.w,
        params=PARAMS,
        hypothesis_params=HYP,
        feature_mask=mask,
    )
    assert all(
        np.all(m.psi * (1 - mask) == 0) and np.all(m.phi_true * (1 - mask) == 0) for m in mined
    )
    assert descriptor_mask(PARAMS, 'geom+cog') is None
    with pytest.raises(InputError, match='feature_set'):
        TrainingParams(feature_set='hog')
    with pytest.raises(InputError, match='made for other'):
        train_category(
            frames, 'bed', templates, tmp_path / 'geom', training=full_set, resume=True, **kwargs
        )


def test_cog_feature_set_learns_without_the_view_to_camera_rbfs(
    scenes: list[AnnotatedScene], tmp_path: Path
) -> None:
    """The Table 3.3 ablation's "COG" row: the view-to-camera weights stay exactly zero, every
    cell channel (COG included) and the bias learn."""
    frames = _frames(scenes[:3])
    templates = SizeTemplates.from_boxes('bed', [b for f in frames for b in f.truths])
    training = TrainingParams(rounds=2, epochs_per_round=2, feature_set='cog')
    outcome = train_category(
        frames, 'bed', templates, tmp_path / 'cog', training=training, params=PARAMS,
        hypothesis_params=HYP,
    )  # fmt: skip
    split = PARAMS.cells * CELL_CHANNELS
    assert np.all(outcome.w[split:-1] == 0.0) and outcome.w[-1] != 0.0
    cells = outcome.w[:split].reshape(PARAMS.cells, CELL_CHANNELS)
    assert np.count_nonzero(cells[:, COG_CHANNELS]) > 0
    assert np.count_nonzero(cells[:, : COG_CHANNELS.start]) > 0
    mask = descriptor_mask(PARAMS, 'cog')
    assert mask is not None and mask[:split].all() and mask[-1] == 1.0
    assert len(mask) - split - 1 == int((mask == 0).sum()) > 0


def test_a_shared_scene_folder_is_not_rewritten_by_a_training_with_nothing_to_prepare(
    tmp_path: Path,
) -> None:
    """Trainings of other categories share ``work/scenes``; one that prepares nothing must not
    touch its index (two such processes once raced on one temporary file)."""
    from cog_ros.core.synthetic.indoor.generate import write_synthetic_indoor_frame
    from cog_ros.tools.executor import ExecutorSpec, open_executor
    from cog_ros.tools.train_cog import prepare_frames

    data = tmp_path / 'data'
    write_synthetic_indoor_frame(data, synthesize_indoor_frame(4, 0, image_scale=0.25))
    kwargs = dict(params=CogParams(), max_frames=None, seed=0, progress=False)
    with open_executor(ExecutorSpec(workers=1)) as pool:
        first, _ = prepare_frames(data, tmp_path / 'work', pool=pool, **kwargs)
        index = tmp_path / 'work' / 'scenes' / 'index.json'
        stamp = index.stat().st_mtime_ns
        again, _ = prepare_frames(data, tmp_path / 'work', pool=pool, **kwargs)
    assert again == first and len(first) == 1
    assert index.stat().st_mtime_ns == stamp
    assert sorted(p.name for p in index.parent.iterdir() if p.name.startswith('.')) == []
