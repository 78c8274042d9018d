"""Room-layout metrics on hand-made rooms with known answers, and ``cog-ros eval layout``."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from cog_ros.core.camera import PinholeCamera
from cog_ros.core.datasets.sunrgbd import r_world_camera_from_r_tilt
from cog_ros.core.errors import InputError
from cog_ros.core.metrics.layout import (
    floor_iou_2d,
    free_space_iou,
    layout_scores,
    points_in_polygon,
    room_iou_3d,
    visible_voxels,
)
from cog_ros.core.scene3d import RoomLayout
from cog_ros.core.synthetic.indoor.generate import (
    synthesize_indoor_frame,
    write_synthetic_indoor_frame,
)
from cog_ros.tools.cli import main
from cog_ros.tools.eval_layout import eval_layout_command, format_layout_table
from cog_ros.tools.executor import ExecutorSpec

REPO = Path(__file__).resolve().parents[2]
REAL = REPO.parent / 'shared' / 'data' / 'sunrgbd' / 'SUNRGBD' / 'kv1' / 'b3dodata' / 'img_0063'
CAMERA = PinholeCamera.from_intrinsics(
    np.array([[519.0, 0, 280.0], [0, 519.0, 213.0], [0, 0, 1]]), 561, 427
)
LEVEL = r_world_camera_from_r_tilt(np.eye(3))  # optical -> upright for a level camera


def _box(x0, x1, y0, y1, floor=-1.5, ceiling=1.5) -> RoomLayout:
    return RoomLayout(np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]]), floor, ceiling)


L_SHAPE = RoomLayout(np.array([[0, 0], [2, 0], [2, 1], [1, 1], [1, 2], [0, 2]]), 0.0, 2.5)


def test_points_in_polygon_handles_a_non_convex_room() -> None:
    xy = np.array([[0.5, 0.5], [1.5, 0.5], [1.5, 1.5], [0.5, 1.5], [2.5, 0.5], [-0.1, 1.0]])
    assert points_in_polygon(xy, L_SHAPE.floor_polygon_xy_m).tolist() == [
        True, True, False, True, False, False,
    ]  # fmt: skip


def test_floor_and_room_iou_match_the_areas_and_volumes_worked_by_hand() -> None:
    square = _box(0, 1, 0, 1)
    assert floor_iou_2d(square, square) == pytest.approx(100.0)
    assert floor_iou_2d(square, _box(0.5, 1.5, 0, 1)) == pytest.approx(100 / 3, abs=0.2)
    assert floor_iou_2d(square, _box(2, 3, 0, 1)) == 0.0
    # The L-shaped room covers 3/4 of its bounding square.
    assert floor_iou_2d(L_SHAPE, _box(0, 2, 0, 2)) == pytest.approx(75.0, abs=0.3)
    # Same floor, heights [0, 2] and [1, 3]: 1 of 3 units of height shared.
    low, high = _box(0, 1, 0, 1, 0.0, 2.0), _box(0, 1, 0, 1, 1.0, 3.0)
    assert room_iou_3d(low, high) == pytest.approx(100 / 3, abs=0.2)
    assert floor_iou_2d(low, high) == pytest.approx(100.0)
    assert room_iou_3d(_box(0, 1, 0, 1, 0, 1), _box(0, 1, 0, 1, 2, 3)) == 0.0
    # Half the floor and half the height: 1/4 of the volume of the larger one.
    assert room_iou_3d(_box(0, 2, 0, 1, 0, 2), _box(0, 1, 0, 1, 0, 1)) == pytest.approx(
        25.0, abs=0.2
    )


def test_free_space_counts_only_what_the_camera_can_see() -> None:
    wall = np.full((427, 561), 3.0)  # a wall 3 m in front of a level camera
    voxels = visible_voxels(wall, CAMERA, LEVEL)
    assert voxels[:, 1].max() < 3.1 and voxels[:, 1].min() > 0  # nothing behind the wall
    # The room ends at the wall (voxels count up to half a voxel behind a surface, 3.05 m);
    # the frustum fits inside it.
    truth = _box(-5, 5, -1, 3.1)
    assert free_space_iou(voxels, truth, truth) == pytest.approx(100.0)
    # A room predicted 7 m too deep loses nothing: the camera cannot see behind the wall ...
    deep = _box(-5, 5, -1, 10.0)
    assert free_space_iou(voxels, deep, truth) == pytest.approx(100.0)
    assert room_iou_3d(deep, truth) == pytest.approx(100 * 4.1 / 11, abs=0.2)  # unlike 3D IoU
    # A room ending at 1.5 m holds the frustum up to about half the depth seen (3.05 m).
    shallow = _box(-5, 5, -1, 1.5)
    assert free_space_iou(voxels, shallow, truth) == pytest.approx(
        100 * (1.5 / 3.05) ** 3, abs=2.0
    )
    # Without depth nothing is hidden: a huge room holds the frustum up to max_depth_m (5.6 m).
    blind = visible_voxels(np.full((427, 561), np.nan), CAMERA, LEVEL)
    huge = _box(-10, 10, -1, 10, -5, 5)
    assert free_space_iou(blind, truth, huge) == pytest.approx(100 * (3.1 / 5.6) ** 3, abs=2.0)
    scores = layout_scores(truth, truth, wall, CAMERA, LEVEL)
    assert (scores.free_space_iou, scores.room_iou_3d, scores.floor_iou_2d) == pytest.approx(
        (100.0, 100.0, 100.0)
    )
    with pytest.raises(InputError, match='depth_m'):
        visible_voxels(np.zeros((10, 10)), CAMERA, LEVEL)


def test_eval_layout_runs_the_node_pipeline_and_names_every_frame_left_out(
    tmp_path: Path,
) -> None:
    data = tmp_path / 'data'
    folders = [
        write_synthetic_indoor_frame(data, synthesize_indoor_frame(5, i, image_scale=0.5))
        for i in range(2)
    ]
    unlabelled = folders[0].with_name('synth_5_unlabelled')
    shutil.copytree(folders[0], unlabelled)
    shutil.rmtree(unlabelled / 'annotation3Dlayout')
    broken = folders[0].with_name('synth_5_broken')
    shutil.copytree(folders[0], broken)
    for png in (broken / 'depth').iterdir():
        png.write_bytes(b'not a png')
    report = eval_layout_command(data, json_out=tmp_path / 'layout.json')
    assert [f['frame'].rsplit('/', 1)[1] for f in report['frames']] == [f.name for f in folders]
    assert [n.rsplit('/', 1)[1] for n in report['skipped_unannotated']] == [unlabelled.name]
    assert [f['frame'].rsplit('/', 1)[1] for f in report['failed_frames']] == [broken.name]
    for metric in ('free_space_iou', 'room_iou_3d', 'floor_iou_2d'):
        values = [f[metric] for f in report['frames']]
        assert all(0 < v <= 100 for v in values)
        assert report[metric] == pytest.approx(np.mean(values))
    assert (tmp_path / 'layout.json').is_file() and 'mean' in format_layout_table(report)
    again = eval_layout_command(data, executor=ExecutorSpec('local', 2))
    assert [{k: v for k, v in f.items() if k != 'seconds'} for f in again['frames']] == [
        {k: v for k, v in f.items() if k != 'seconds'} for f in report['frames']
    ]
    with pytest.raises(InputError, match='no frame with a room layout'):
        eval_layout_command(unlabelled)


@pytest.mark.skipif(not REAL.is_dir(), reason='needs the real SUN RGB-D frame img_0063')
def test_eval_layout_on_the_real_annotated_frame(tmp_path: Path, capsys) -> None:
    assert main(['eval', 'layout', '--data', str(REAL), '--json', str(tmp_path / 'r.json')]) == 0
    assert 'img_0063' in capsys.readouterr().out
    report = json.loads((tmp_path / 'r.json').read_text())
    (row,) = report['frames']
    # Clipping to the view hides most of a wrong room: free space scores it far higher.
    assert 100 >= row['free_space_iou'] > row['floor_iou_2d'] > row['room_iou_3d'] > 0
    assert report['skipped_unannotated'] == [] and report['failed_frames'] == []
