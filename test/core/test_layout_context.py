"""The second-stage layout (thesis §3.5.2): object-layout features, the model with its first
stage, training with context, prediction with and without detections."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from cog_ros.core.cog.scene_features import sunrgbd_rgbd
from cog_ros.core.datasets.sunrgbd import read_sunrgbd_frame
from cog_ros.core.errors import InputError
from cog_ros.core.layout.hypotheses import LayoutHypotheses
from cog_ros.core.layout.learned import (
    LayoutModel,
    LayoutTrainingParams,
    layout_example,
    layout_feature_dim,
    layout_scores_of,
    predict_layout,
    train_layout,
)
from cog_ros.core.layout.manhattan_voxels import ManhattanVoxelParams
from cog_ros.core.layout.model_io import load_layout_model, save_layout_model
from cog_ros.core.layout.node_params import DetectionContextParams, LayoutNodeParams
from cog_ros.core.layout.object_layout import (
    PER_CATEGORY,
    RBF_CENTRES_M,
    ObjectContext,
    object_layout_features,
)
from cog_ros.core.metrics.sunrgbd import SUNRGBD_10_CLASSES
from cog_ros.core.scene3d import Cuboid
from cog_ros.core.synthetic.indoor.generate import (
    synthesize_indoor_frame,
    write_synthetic_indoor_frame,
)
from cog_ros.nodes.layout_estimator import layout_estimator
from cog_ros.tools.eval_layout import eval_layout_command
from cog_ros.tools.train_layout import train_layout_command

VOXELS = ManhattanVoxelParams(max_points=2000)
REPO = Path(__file__).resolve().parents[2]
CATEGORIES = ('bed', 'sofa')


def _hypotheses(yaw_rad: float) -> LayoutHypotheses:
    one = np.ones(1)
    return LayoutHypotheses(
        yaw_rad * one, 0 * one.astype(int), -2 * one, 2 * one, -1 * one, 4 * one, one, -1.3,
        1.4, 0.1,
    )  # fmt: skip


def test_features_measure_the_distance_and_angle_to_the_nearest_wall() -> None:
    """Room u in [-2, 2] m (side axis), v in [-1, 4] m (forward); a bed 1 m before the front
    wall, turned 30° from the room's axes; no sofa."""
    hyps = _hypotheses(0.0)  # forward = +x, side = -y
    bed = Cuboid('bed', np.array([3.0, 0.0, -0.8]), np.array([2.0, 1.6, 1.0]), np.radians(30), 0.7)
    context = ObjectContext.of([bed, replace(bed, score=0.2)], CATEGORIES)
    assert context.present.tolist() == [True, False] and context.score[0] == 0.7
    psi = object_layout_features(hyps, np.array([2.5]), context)[0]
    n = len(RBF_CENTRES_M)
    rbf, cosine = psi[:n], psi[3 * n]
    assert rbf[2] == pytest.approx(1.0)  # centre 1.0 m: the distance
    assert rbf[0] == pytest.approx(np.exp(-1 / (2 * 0.25)))
    assert psi[n : 2 * n] == pytest.approx(rbf * 2.5) and psi[2 * n : 3 * n] == pytest.approx(
        rbf * 0.7
    )
    assert cosine == pytest.approx(abs(np.sin(np.radians(30))))  # the front wall runs along side
    assert psi[3 * n + 1 : 3 * n + 3] == pytest.approx([cosine * 2.5, cosine * 0.7])
    assert psi[3 * n + 3] == pytest.approx(2.5 - 0.7)
    assert not psi[PER_CATEGORY:].any()  # the sofa is absent
    # The room and the box both turned by 90°: the same distance.
    turned = object_layout_features(
        _hypotheses(np.pi / 2),
        np.array([2.5]),
        ObjectContext.of([replace(bed, center_m=np.array([0.0, 3.0, -0.8]))], CATEGORIES),
    )[0]
    assert turned[:n] == pytest.approx(rbf)
    with pytest.raises(InputError, match='one per hypothesis'):
        object_layout_features(hyps, np.zeros(3), context)


@pytest.fixture(scope='module')
def examples(tmp_path_factory) -> list:
    root = tmp_path_factory.mktemp('layout_context')
    out = []
    for i in range(3):
        folder = write_synthetic_indoor_frame(
            root, synthesize_indoor_frame(13, i, image_scale=0.5)
        )
        frame = read_sunrgbd_frame(folder)
        _, depth, camera, rotation = sunrgbd_rgbd(frame)
        example = layout_example(
            folder.name, depth, camera, rotation, frame.layout, voxel_params=VOXELS
        )
        first = np.zeros(layout_feature_dim(VOXELS))
        scores = layout_scores_of(example.points, example.hyps, example.visibility, first, VOXELS)
        truth = [b for b in frame.objects if b.category in CATEGORIES]  # as if detected
        out.append(
            (replace(example, objects=ObjectContext.of(truth, CATEGORIES), first_scores=scores),
             depth, camera, rotation, truth)
        )  # fmt: skip
    return out


def test_a_second_stage_model_trains_round_trips_and_predicts(examples, tmp_path: Path) -> None:
    training = LayoutTrainingParams(rounds=3, epochs_per_round=4)
    w, log = train_layout(
        [e for e, *_ in examples], tmp_path / 'solver', training=training, voxel_params=VOXELS
    )
    dim = layout_feature_dim(VOXELS)
    assert w.shape == (dim + PER_CATEGORY * len(CATEGORIES),)
    assert log['passes'][-1]['duality_gap'] < log['passes'][0]['duality_gap']
    first_w = np.zeros(dim)
    model = LayoutModel(w, voxel_params=VOXELS, context_categories=CATEGORIES, first_w=first_w)
    npz, _ = save_layout_model(tmp_path / 'second', model)
    loaded = load_layout_model(npz)
    assert loaded.context_categories == CATEGORIES and np.array_equal(loaded.first_w, first_w)
    assert np.array_equal(loaded.w, w)
    example, depth, camera, rotation, truth = examples[0]
    with_boxes = predict_layout(depth, camera, rotation, loaded, truth)
    alone = predict_layout(depth, camera, rotation, loaded)  # no detections: the first stage
    first = predict_layout(depth, camera, rotation, LayoutModel(first_w, voxel_params=VOXELS))
    assert (
        alone.score == first.score and alone.layout is not None and with_boxes.layout is not None
    )
    assert np.allclose(alone.layout.floor_polygon_xy_m, first.layout.floor_polygon_xy_m)
    # With the boxes the score is the full model's: w · [φ, ψ] of the chosen hypothesis.
    assert with_boxes.score == pytest.approx(float(np.max(_full_scores(example, w))))


def _full_scores(example, w: np.ndarray) -> np.ndarray:
    dim = layout_feature_dim(VOXELS)
    base = layout_scores_of(example.points, example.hyps, example.visibility, w, VOXELS)
    psi = object_layout_features(example.hyps, example.first_scores, example.objects)
    return base + psi @ w[dim:]


def test_a_second_stage_model_needs_its_first_stage() -> None:
    dim = layout_feature_dim(ManhattanVoxelParams())
    with pytest.raises(InputError, match='first-stage weights'):
        LayoutModel(np.zeros(dim + PER_CATEGORY), context_categories=('bed',))
    with pytest.raises(InputError, match=f'{dim + PER_CATEGORY} weights'):
        LayoutModel(np.zeros(dim), context_categories=('bed',), first_w=np.zeros(dim))


def test_train_and_eval_with_the_detectors_boxes(tmp_path: Path) -> None:
    """`train layout --context` puts what the packaged detector publishes and the packaged first
    stage's scores into every example; `eval layout` gives such a model the detector's boxes."""
    data = tmp_path / 'frames'
    for i in range(2):
        write_synthetic_indoor_frame(data, synthesize_indoor_frame(17, i, image_scale=0.5))
    out = tmp_path / 'second'
    log = train_layout_command(
        data, out, training=LayoutTrainingParams(rounds=2, epochs_per_round=2),
        voxel_params=VOXELS, progress=False, context=True,
    )  # fmt: skip
    assert log['frames'] == 2
    model = load_layout_model(out)
    first = load_layout_model(REPO / 'models' / 'layout_manhattan')
    assert model.context_categories == SUNRGBD_10_CLASSES
    assert np.array_equal(model.first_w, first.w)
    cached = sorted((tmp_path / 'second.work' / 'frames').glob('*.npz'))
    with np.load(cached[0]) as stored:
        assert 'ctx_present' in stored.files and 'first_scores' in stored.files
    report = eval_layout_command(data, method='manhattan', model=out.with_suffix('.npz'))
    assert report['context'] is True and len(report['frames']) == 2
    plain = eval_layout_command(
        data, method='manhattan', model=REPO / 'models' / 'layout_manhattan.npz'
    )
    assert plain['context'] is False


def test_the_node_runs_the_packaged_second_stage_when_it_takes_detections() -> None:
    with_boxes = LayoutNodeParams(method='manhattan', detections=DetectionContextParams(use=True))
    model = layout_estimator(with_boxes)
    assert model.context_categories == SUNRGBD_10_CLASSES
    first = load_layout_model(REPO / 'models' / 'layout_manhattan')
    assert np.array_equal(model.first_w, first.w)  # its first stage is the packaged one
    assert not layout_estimator(LayoutNodeParams(method='manhattan')).context_categories
