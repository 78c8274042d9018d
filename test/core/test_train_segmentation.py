"""``cog-ros train segmentation``: the refinement CRF's weights learned by S-SVM from the moving
segments the packaged cascade finds on synthetic road frames; resumable, written as a
parameter override."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from cog_ros.core.config import read_ros_params_yaml
from cog_ros.core.errors import InputError
from cog_ros.core.synthetic.stereo_scenes import StereoSceneParams
from cog_ros.tools.executor import ExecutorSpec
from cog_ros.tools.synth_road import write_road_dataset
from cog_ros.tools.train_segmentation import (
    load_examples,
    moved_truth,
    train_segmentation_command,
)

KITTI = Path(__file__).resolve().parents[3] / 'shared' / 'data' / 'kitti_scene_flow_2015'


def test_training_writes_weights_that_the_node_reads_and_resumes(tmp_path: Path) -> None:
    data, out = tmp_path / 'road', tmp_path / 'crf.yaml'
    write_road_dataset(data, n_frames=2, seed=4, params=StereoSceneParams(), progress=False)

    def run(**extra) -> dict:
        return train_segmentation_command(
            [data], out, max_epochs=4, executor=ExecutorSpec(workers=1), progress=False,
            **extra,
        )  # fmt: skip

    log = run()
    stored = sorted((tmp_path / 'crf.yaml.work' / 'examples').glob('*.npz'))
    assert len(stored) == 2 and log['frames'] == 2
    segments = [e for path in stored for e in load_examples(path)]
    assert log['segments'] == len(segments) >= 1
    for example in segments:  # the crop of each segment, its truth from the obj_map
        assert example['image'].shape[:2] == example['mask'].shape == example['truth'].shape
        assert example['mask'].any() and np.isfinite(example['disparity']).mean() > 0.9
    assert len(log['weights']) == 11 and len(log['duality_gaps']) == log['epochs'] <= 4
    assert json.loads(out.with_name('crf.yaml.log.json').read_text())['weights'] == log['weights']
    refine = read_ros_params_yaml(out, 'scene_flow_node')['algorithm']['objects']['refine']
    assert refine == {'crf': True, 'crf_joint': False, 'crf_weights': log['weights']}
    # Resumed: the segments are read back, not collected again; the same weights come out.
    with pytest.raises(InputError, match='--resume'):
        run()
    before = [path.stat().st_mtime_ns for path in stored]
    assert run(resume=True)['weights'] == log['weights']
    assert [path.stat().st_mtime_ns for path in stored] == before
    # The joint two-frame model learns from the same stored segments, with their second frames.
    joint = [e for e in segments if 'link_first' in e]
    assert joint, 'no segment with a second-frame crop'
    for example in joint:
        assert example['image2'].shape[:2] == example['initial2'].shape == example['truth2'].shape
        assert example['link_first'].size == example['link_second'].size > 0
        assert example['initial2'].any() and example['truth2'].any()
    joint_log = run(resume=True, joint=True)
    assert joint_log['joint'] and joint_log['segments'] == len(joint)
    assert joint_log['weights'] != log['weights']
    refine = read_ros_params_yaml(out, 'scene_flow_node')['algorithm']['objects']['refine']
    assert refine['crf_joint'] is True


def test_frames_without_instance_maps_are_named(tmp_path: Path) -> None:
    with pytest.raises(InputError, match='no moving segment to learn from'):  # real: no obj_map
        train_segmentation_command(
            [KITTI], tmp_path / 'crf.yaml', executor=ExecutorSpec(workers=1), progress=False
        )


def test_the_second_frame_truth_is_the_true_mask_moved_by_the_true_flow() -> None:
    truth = np.zeros((40, 60), bool)
    truth[10:20, 10:30] = True
    flow = np.zeros((40, 60, 2), np.float32)
    flow[..., 0], flow[..., 1] = 5.0, -2.0  # 5 px right, 2 up
    flow[15, 20] = np.nan  # an invalid flow drops its pixel (the closing fills it back)
    expected = np.zeros_like(truth)
    expected[8:18, 15:35] = True
    assert (moved_truth(truth, flow) == expected).all()
    flow[..., 0] = 50.0  # moved out of the image
    assert not moved_truth(truth, flow)[:, :].any()
