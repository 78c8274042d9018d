"""``cog-ros eval scene``: total scene understanding (Pg, Rg, Rr, free-space IoU) of what the
detector and the layout pipeline publish, on the real annotated frame img_0063."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from cog_ros.core.errors import InputError
from cog_ros.tools.cli import main
from cog_ros.tools.eval_detection import eval_cog_command
from cog_ros.tools.eval_layout import eval_layout_command
from cog_ros.tools.eval_scene import eval_scene_command

REPO = Path(__file__).resolve().parents[2]
REAL = REPO.parent / 'shared' / 'data' / 'sunrgbd' / 'SUNRGBD' / 'kv1' / 'b3dodata' / 'img_0063'
VOTENET = REPO.parent / 'shared' / 'data' / 'sunrgbd' / 'votenet_rgbd'


@pytest.mark.skipif(not REAL.is_dir(), reason='needs the real SUN RGB-D frame img_0063')
def test_scene_scores_are_those_of_the_published_boxes_and_room(tmp_path: Path, capsys) -> None:
    out = tmp_path / 'scene.json'
    args = ['eval', 'scene', '--data', str(REAL), '--thresholds', '1.0', '--json', str(out)]
    assert main(args) == 0
    assert 'img_0063' in capsys.readouterr().out
    report = json.loads(out.read_text())
    (frame,) = report['frames']
    # The boxes are what `eval detection` (the node's pipeline, its threshold) publishes.
    detection = eval_cog_command(REAL)
    published = sum(c['detections'] for c in detection['per_frame'][0]['categories'].values())
    assert frame['boxes'] == published and report['shared_threshold'] == 0.2
    assert frame['num_gt'] == 7  # the annotated boxes of img_0063
    for key in ('Pg', 'Rg', 'Rr'):
        assert 0.0 <= frame[key] <= 100.0 and report[key] == pytest.approx(frame[key])
    assert frame['Rr'] <= frame['Rg']
    assert round(frame['Rg'] * frame['num_gt'] / 100, 6).is_integer()  # matched / annotated
    # The room is the layout pipeline's: the same free-space IoU as `eval layout`.
    assert report['layout_frames'] == 1
    assert report['IoU'] == pytest.approx(eval_layout_command(REAL)['free_space_iou'], abs=0.01)
    # A second threshold is a second run; at 1.0 nothing is published and nothing is found.
    shared, strict = report['by_threshold']
    assert shared['threshold'] == 0.2 and shared['Pg'] == pytest.approx(report['Pg'])
    assert strict == {'threshold': 1.0, 'Pg': 0.0, 'Rg': 0.0, 'Rr': 0.0, 'boxes': 0.0}


def test_a_threshold_outside_0_1_is_named() -> None:
    with pytest.raises(InputError, match='confidence in \\[0, 1\\]'):
        eval_scene_command(REAL, threshold=1.5)


@pytest.mark.skipif(not VOTENET.is_dir(), reason='needs the real VoteNet RGB-D frames')
def test_matched_boxes_count_once_and_frames_without_a_room_have_no_iou() -> None:
    report = eval_scene_command(VOTENET, max_frames=2)
    assert report['layout_frames'] == 0 and report['IoU'] is None
    assert [f['frame'].rsplit('/', 1)[1] for f in report['frames']] == ['000001', '000002']
    for frame in report['frames']:
        assert 'IoU' not in frame
        matched_by_pred = frame['Pg'] * frame['boxes'] / 100
        matched_by_gt = frame['Rg'] * frame['num_gt'] / 100
        assert matched_by_pred == pytest.approx(matched_by_gt, abs=0.01)  # one |M_t|, two ratios
        assert matched_by_gt == pytest.approx(round(matched_by_gt), abs=0.01)
    assert max(f['Pg'] for f in report['frames']) > 0  # the beds are found
