"""Indoor frame statistics on the real SUN RGB-D samples and on hand-made frames."""

from __future__ import annotations

import json
import math
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from cog_ros.core.camera import PinholeCamera
from cog_ros.core.datasets.sunrgbd import (
    SunRgbdFrame,
    depth_mm_to_upright_points,
    find_sunrgbd_frames,
    optical_to_upright,
    read_sunrgbd_frame,
    write_sunrgbd_frame,
)
from cog_ros.core.errors import DatasetError, InputError, ShapeError
from cog_ros.core.scene3d import Cuboid, RoomLayout
from cog_ros.core.synthetic.indoor_stats import (
    IndoorStats,
    camera_height_m,
    camera_pitch_roll_deg,
    compute_indoor_stats,
    format_stats_table,
    supported_mask,
    visible_point_counts,
)
from cog_ros.tools.synth_report import synth_stats_command

REPO = Path(__file__).resolve().parents[2]
DATA = REPO.parent / 'shared' / 'data'
SUN = DATA / 'sunrgbd' / 'SUNRGBD'
IMG_0063 = SUN / 'kv1' / 'b3dodata' / 'img_0063'
KV2 = SUN / 'kv2' / 'align_kv2' / '2014-12-18_11-31-54_260595134347'


@pytest.fixture(scope='module')
def real_frames() -> list[SunRgbdFrame]:
    return [read_sunrgbd_frame(IMG_0063), read_sunrgbd_frame(KV2)]


@pytest.fixture(scope='module')
def real_stats(real_frames) -> IndoorStats:
    return compute_indoor_stats(real_frames)


def _rx(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _ry(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _rz(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def _frame(objects, *, name='kv2/handmade/f0', layout=None, r_tilt=None, rng=None):
    h, w = 30, 40
    rng = rng or np.random.default_rng(3)
    depth = rng.integers(500, 4000, size=(h, w)).astype(np.uint16)
    k = np.array([[35.0, 0, 20.5], [0, 35.0, 15.5], [0, 0, 1]])
    return SunRgbdFrame(
        name=name,
        sensor='kv2',
        rgb=np.full((h, w, 3), 90, np.uint8),
        depth_mm=depth,
        camera=PinholeCamera.from_intrinsics(k, w, h),
        r_tilt=np.eye(3) if r_tilt is None else r_tilt,
        scene='living_room',
        objects=tuple(objects),
        layout=layout,
    )


def _written(tmp_path: Path, frame: SunRgbdFrame) -> SunRgbdFrame:
    folder = tmp_path / frame.name
    write_sunrgbd_frame(folder, frame)
    return read_sunrgbd_frame(folder)


TABLE = Cuboid('table', [0.0, 2.0, -0.8], [1.2, 0.6, 0.75], 0.3)  # top at z = -0.425


def _lamp(bottom_z: float, xy=(0.1, 2.1)) -> Cuboid:
    return Cuboid('lamp', [xy[0], xy[1], bottom_z + 0.2], [0.2, 0.2, 0.4], 1.0)


# --- real frames ----------------------------------------------------------------------------


def test_category_counts_equal_the_annotation_files(real_stats):
    doc = json.loads((IMG_0063 / 'annotation3Dfinal' / 'index.json').read_text())
    names = [o['name'].split(':')[0] for o in doc['objects'] if o and o.get('polygon')]
    expected = Counter(n for n in names if n not in ('wall', 'floor', 'ceiling'))
    assert real_stats.category_counts == dict(expected)
    assert sum(expected.values()) == 7
    assert real_stats.frame_count == 2
    assert real_stats.sensors == {'kv1': 1, 'kv2': 1}
    assert real_stats.image_sizes == {'561x427': 1, '730x530': 1}
    assert real_stats.scenes == {'office': 2}
    opf = real_stats.objects_per_frame
    assert (opf.count, opf.min, opf.max, opf.mean) == (2, 0.0, 7.0, 3.5)
    assert sum(real_stats.yaw_counts) == 7


def test_visible_point_counts_equal_a_brute_force_count(real_frames, real_stats):
    frame = real_frames[0]
    points = depth_mm_to_upright_points(frame.depth_mm, frame.camera, frame.r_tilt).points_m
    brute = []
    for box in frame.objects:
        bev = box.corners_bev()  # counter-clockwise: inside = left of every edge
        inside = (points[:, 2] >= box.z_min_m) & (points[:, 2] <= box.z_max_m)
        for a, b in zip(bev, np.roll(bev, -1, axis=0)):
            cross = (b[0] - a[0]) * (points[:, 1] - a[1]) - (b[1] - a[1]) * (points[:, 0] - a[0])
            inside &= cross >= 0
        brute.append(int(inside.sum()))
    np.testing.assert_array_equal(visible_point_counts(frame.objects, points), brute)
    by_category: dict[str, list[int]] = {}
    for box, n in zip(frame.objects, brute):
        by_category.setdefault(box.category, []).append(n)
    for name, counts in by_category.items():
        assert real_stats.categories[name].visible_points.median == np.median(counts)
    assert min(brute) > 500


def test_depth_missing_fraction_and_camera_height(real_frames, real_stats):
    missing = [float((f.depth_mm == 0).mean()) for f in real_frames]
    s = real_stats.depth_missing_fraction
    assert (s.count, s.min, s.max) == (2, min(missing), max(missing))
    assert s.mean == pytest.approx(np.mean(missing))
    img, kv2 = real_frames
    assert camera_height_m(img) == (1.2, True)  # layout floor at z = -1.20
    z = depth_mm_to_upright_points(kv2.depth_mm, kv2.camera, kv2.r_tilt).points_m[:, 2]
    height, from_layout = camera_height_m(kv2)
    assert not from_layout and height == pytest.approx(-np.percentile(z, 0.5))
    assert 1.0 < height < 1.6
    assert real_stats.camera_height_from_layout == 1
    assert real_stats.camera_height_m.min == pytest.approx(1.2)


def test_real_camera_pitch_and_roll(real_frames, real_stats):
    pitch, roll = camera_pitch_roll_deg(real_frames[0].r_tilt)
    # Rtilt[:, 1] = (0.0025, 0.9799, -0.1997): looking 11.5° down; right axis 1.44° up.
    assert pitch == pytest.approx(-11.52, abs=0.01)
    assert roll == pytest.approx(1.47, abs=0.01)
    assert real_stats.camera_pitch_deg.max == pytest.approx(pitch)


# --- hand-made frames -----------------------------------------------------------------------


@pytest.mark.parametrize(
    ('pitch_deg', 'roll_deg', 'yaw_deg'), [(0, 0, 0), (-20, 0, 0), (15, -7, 0), (-35, 12, 40)]
)
def test_pitch_and_roll_from_a_hand_made_r_tilt(pitch_deg, roll_deg, yaw_deg):
    r_tilt = (
        _rz(math.radians(yaw_deg)) @ _rx(math.radians(pitch_deg)) @ _ry(-math.radians(roll_deg))
    )
    pitch, roll = camera_pitch_roll_deg(r_tilt)
    assert pitch == pytest.approx(pitch_deg, abs=1e-9)
    assert roll == pytest.approx(roll_deg, abs=1e-9)
    # The signs mean what they say: the optical axis rises with pitch, the image's right edge
    # rises with roll.
    forward, right, left = optical_to_upright(
        np.array([[0, 0, 1.0], [1, 0, 0], [-1, 0, 0]]), r_tilt
    )
    assert forward[2] == pytest.approx(math.sin(math.radians(pitch_deg)))
    assert np.sign(right[2] - left[2]) == np.sign(roll_deg)


def test_support_fraction_of_resting_and_floating_lamps(tmp_path):
    resting = _written(tmp_path, _frame([TABLE, _lamp(-0.425)], name='kv2/h/resting'))
    floating = _written(tmp_path, _frame([TABLE, _lamp(-0.225)], name='kv2/h/floating'))
    assert compute_indoor_stats([resting]).support['lamp'].fraction == 1.0
    assert compute_indoor_stats([floating]).support['lamp'].fraction == 0.0
    both = compute_indoor_stats([resting, floating]).support['lamp']
    assert (both.count, both.supported, both.fraction) == (2, 1, 0.5)


def test_support_needs_the_centre_inside_the_rotated_footprint():
    # TABLE is 1.2 x 0.6 m at yaw 0.3: (0.55, 2.17) is inside along the long axis, the
    # axis-aligned neighbour (0.1, 2.45) lies outside the 0.3 m half-width.
    # Both lamps stand 3 cm above the table top (-0.425): within 5 cm, not within 1 cm.
    inside, outside = _lamp(-0.395, (0.55, 2.17)), _lamp(-0.395, (0.1, 2.45))
    pillow_on_floor = Cuboid('Pillow', [0.55, 2.17, -1.2], [0.4, 0.3, 0.2], 0.0)
    objects = [TABLE, inside, outside, pillow_on_floor]
    assert supported_mask(objects).tolist() == [False, True, False, False]
    assert supported_mask(objects, tolerance_m=0.01).tolist() == [False] * 4
    with pytest.raises(InputError, match='tolerance_m: expected >= 0'):
        supported_mask(objects, tolerance_m=-0.1)


def test_support_surfaces_inside_a_box_count():
    """A pillow on the mattress of a bed whose box reaches up to the headboard is supported."""
    bed = Cuboid('bed', [0.0, 3.0, -0.7], [2.0, 1.6, 1.0], 0.0)  # -1.2 .. -0.2 (headboard top)
    on_mattress = Cuboid('pillow', [0.7, 3.0, -0.6], [0.4, 0.6, 0.2], 0.0)  # bottom -0.7
    on_floor_beside = Cuboid('pillow', [0.7, 3.0, -1.1], [0.4, 0.6, 0.2], 0.0)  # bottom -1.2
    assert supported_mask([bed, on_mattress, on_floor_beside]).tolist() == [False, True, False]


def test_sizes_are_sorted_extents_and_yaw_bins_the_long_axis():
    boxes = [
        Cuboid('sofa', [0, 3, -1], [2.0, 0.9, 0.8], 0.1),  # long axis 5.7° -> bin 0
        Cuboid('sofa', [1, 3, -1], [0.9, 2.0, 0.8], 0.1),  # long axis 95.7° -> bin 4
        Cuboid('sofa', [2, 3, -1], [1.8, 1.0, 0.6], -0.3),  # 162.8° -> bin 7
        Cuboid('sofa', [3, 3, -1], [1.9, 0.7, 0.7], 0.1 + math.pi),  # 5.7° again
    ]
    stats = compute_indoor_stats([_frame(boxes)])
    assert stats.yaw_counts == (2, 0, 0, 0, 1, 0, 0, 1)
    assert stats.yaw_bin_edges_deg[:2] == (0.0, 22.5) and stats.yaw_bin_edges_deg[-1] == 180.0
    sofa = stats.categories['sofa']
    assert (sofa.length_m.min, sofa.length_m.max) == (1.8, 2.0)
    assert (sofa.width_m.min, sofa.width_m.max) == (0.7, 1.0)
    assert sofa.height_m.mean == pytest.approx(0.725)
    assert sofa.length_m.std == pytest.approx(np.std([2.0, 2.0, 1.8, 1.9]))


def test_json_export_is_plain_json_and_keeps_the_numbers(real_stats):
    doc = json.loads(json.dumps(real_stats.to_json_dict(), allow_nan=False))
    assert doc['categories']['chair']['count'] == 1
    assert doc['categories']['chair']['visible_points']['median'] == (
        real_stats.categories['chair'].visible_points.median
    )
    assert doc['yaw_counts'] == list(real_stats.yaw_counts)
    assert doc['camera_height_m']['min'] == pytest.approx(1.2)
    empty = compute_indoor_stats([])
    doc = json.loads(json.dumps(empty.to_json_dict(), allow_nan=False))
    assert doc['frame_count'] == 0 and doc['depth_missing_fraction']['mean'] is None


def test_table_puts_reference_numbers_next_to_the_dataset(real_stats):
    synthetic = compute_indoor_stats([_frame([TABLE, _lamp(-0.425), _lamp(-0.425, (0.2, 2))])])
    table = format_stats_table(synthetic, real_stats)
    lines = table.splitlines()
    assert lines[0].split() == ['quantity', 'dataset', 'reference']
    assert next(x for x in lines if x.startswith('frames')).split() == ['frames', '1', '2']
    assert next(x for x in lines if x.startswith('[lamp] count')).split()[-2:] == ['2', '0']
    assert next(x for x in lines if x.startswith('[chair] count')).split()[-2:] == ['0', '1']
    assert next(x for x in lines if x.strip().startswith('lamp')).split()[1:] == [
        '1.00',
        '(2/2)',
        '-',
    ]
    assert 'reference' not in format_stats_table(synthetic).splitlines()[0]
    with pytest.raises(InputError, match='max_categories'):
        format_stats_table(synthetic, max_categories=-1)


def test_input_errors():
    with pytest.raises(ShapeError, match=r'r_tilt: expected shape \(3, 3\)'):
        camera_pitch_roll_deg(np.eye(4))
    with pytest.raises(ShapeError, match='points_m'):
        visible_point_counts([TABLE], np.zeros((5, 2)))


def test_stats_command_prints_and_writes_json(tmp_path, capsys):
    root = tmp_path / 'synthetic'
    layout = RoomLayout(np.array([[-2, 0], [2, 0], [2, 5], [-2, 5.0]]), -1.35, 1.2)
    _written(root, _frame([TABLE, _lamp(-0.425)], name='kv2/h/a', layout=layout))
    _written(root, _frame([TABLE], name='kv2/h/b', r_tilt=_rx(-0.3)))
    out = tmp_path / 'out' / 'stats.json'
    synth_stats_command(root, reference=root / 'kv2' / 'h' / 'b', out_json=out)
    printed = capsys.readouterr().out
    assert '[table] count' in printed and 'reference' in printed
    doc = json.loads(out.read_text())
    assert doc['dataset']['frame_count'] == 2 and doc['reference']['frame_count'] == 1
    assert doc['dataset']['support']['lamp']['fraction'] == 1.0
    assert doc['reference']['camera_pitch_deg']['mean'] == pytest.approx(-math.degrees(0.3))
    assert find_sunrgbd_frames(root) == [root / 'kv2' / 'h' / 'a', root / 'kv2' / 'h' / 'b']
    (tmp_path / 'empty').mkdir()
    with pytest.raises(DatasetError, match='empty: no SUN RGB-D frame folder'):
        synth_stats_command(tmp_path / 'empty', reference=None, out_json=None)
