"""``cog-ros synth road``: procedural scenes in the KITTI 2015 layout, read back by the KITTI
reader with their ground truth (to PNG precision) and scored with fg / bg metrics."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from cog_ros.core.datasets.kitti import find_kitti_frames, read_kitti_frame
from cog_ros.core.errors import DatasetError, InputError
from cog_ros.core.metrics.kitti import evaluate_scene_flow
from cog_ros.core.synthetic.stereo_scenes import StereoSceneParams, render_stereo_scene
from cog_ros.tools.evaluate import in_process_frames, node_algorithm_params
from cog_ros.tools.synth_road import KITTI_ROAD, write_road_dataset

SMALL = StereoSceneParams()  # 384 x 128: fast
REAL_KITTI = Path(__file__).resolve().parents[3] / 'shared' / 'data' / 'kitti_scene_flow_2015'


def test_written_frames_read_back_with_their_ground_truth(tmp_path: Path) -> None:
    out = tmp_path / 'road'
    ids = write_road_dataset(out, n_frames=2, seed=3, params=SMALL, progress=False)
    assert ids == ['000000', '000001'] and find_kitti_frames(out) == ids
    assert not (tmp_path / 'road.partial').exists()
    scene = render_stereo_scene(SMALL, rng=np.random.default_rng([3, 1]))  # frame 1 of seed 3
    frame = read_kitti_frame(out, '000001')
    np.testing.assert_array_equal(frame.left_1, scene.left_1)
    np.testing.assert_array_equal(frame.right_0, scene.right_0)
    np.testing.assert_allclose(frame.stereo.left.p, scene.stereo.left.p, rtol=1e-9)
    assert frame.stereo.baseline_m == pytest.approx(scene.stereo.baseline_m)
    gt = frame.ground_truth
    assert set(gt) == set(scene.ground_truth)
    np.testing.assert_array_equal(gt['obj_map'], scene.ground_truth['obj_map'])
    for key in ('disp_occ_0', 'disp_noc_1'):
        np.testing.assert_allclose(gt[key], scene.ground_truth[key], atol=1 / 256, equal_nan=True)
    np.testing.assert_allclose(
        gt['flow_occ'], scene.ground_truth['flow_occ'], atol=1 / 64, equal_nan=True
    )


def test_an_existing_folder_is_refused_and_kept(tmp_path: Path) -> None:
    (tmp_path / 'road').mkdir()
    with pytest.raises(InputError, match='already exists'):
        write_road_dataset(tmp_path / 'road', n_frames=1, seed=0, params=SMALL, progress=False)
    assert list((tmp_path / 'road').iterdir()) == []


def test_scenes_are_scored_on_foreground_and_background(tmp_path: Path) -> None:
    out = tmp_path / 'road'
    write_road_dataset(out, n_frames=1, seed=5, params=SMALL, progress=False)
    ((frame, _),) = in_process_frames(out, None, params=node_algorithm_params('cascade'))
    report = evaluate_scene_flow([(frame.name, frame.ground_truth, frame.estimate)])
    assert {'D1-fg', 'D1-bg', 'SF-fg', 'SF-bg'} <= set(report.mean)
    assert report.mean['SF-bg'] < 10.0  # a real estimate on easy procedural frames


def test_kitti_road_params_are_kitti_sized() -> None:
    assert (KITTI_ROAD.width_px, KITTI_ROAD.height_px) == (1242, 375)


def test_segmentation_from_the_obj_map_or_a_folder_of_instance_maps(tmp_path: Path) -> None:
    out = tmp_path / 'road'
    write_road_dataset(out, n_frames=1, seed=5, params=SMALL, progress=False)
    params = node_algorithm_params('cascade')
    ((from_gt, _),) = in_process_frames(out, None, params=params, segmentation='gt')
    maps = tmp_path / 'segmenter'
    maps.mkdir()
    obj_map = read_kitti_frame(out, '000000').ground_truth['obj_map']
    assert obj_map.any()
    cv2.imwrite(str(maps / '000000_10.png'), obj_map.astype(np.uint16))  # 16-bit, same ids
    ((from_folder, _),) = in_process_frames(out, None, params=params, segmentation=maps)
    np.testing.assert_array_equal(from_folder.estimate.flow, from_gt.estimate.flow)
    ((own, _),) = in_process_frames(out, None, params=params)
    assert not np.array_equal(own.estimate.flow, from_gt.estimate.flow)  # the map was used
    (maps / '000000_10.png').unlink()
    with pytest.raises(DatasetError, match=r'000000_10\.png: file not found'):
        list(in_process_frames(out, None, params=params, segmentation=maps))
    baseline = node_algorithm_params('baseline')
    with pytest.raises(InputError, match='needs --method cascade'):
        list(in_process_frames(out, None, params=baseline, segmentation='gt'))
    with pytest.raises(InputError, match='expected motion, gt or a folder'):
        list(in_process_frames(out, None, params=params, segmentation=tmp_path / 'nothing'))


@pytest.mark.skipif(not REAL_KITTI.is_dir(), reason='no KITTI samples')
def test_ground_truth_segmentation_of_real_samples_names_the_missing_obj_map() -> None:
    params = node_algorithm_params('cascade')
    with pytest.raises(InputError, match=r'needs obj_map/000002_10\.png'):
        list(in_process_frames(REAL_KITTI, ['000002'], params=params, segmentation='gt'))
