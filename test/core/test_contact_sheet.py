"""Contact sheets: projected box edges land where the pinhole model puts them."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from cog_ros.core.camera import PinholeCamera
from cog_ros.core.datasets.sunrgbd import SunRgbdFrame, read_sunrgbd_frame, write_sunrgbd_frame
from cog_ros.core.errors import InputError
from cog_ros.core.scene3d import Cuboid
from cog_ros.core.synthetic.contact_sheet import (
    category_color,
    colorize_depth,
    contact_sheet,
    draw_cuboids,
    frame_tile,
    project_cuboid_edges,
)
from cog_ros.tools.synth_report import contact_sheet_command

REPO = Path(__file__).resolve().parents[2]
DATA = REPO.parent / 'shared' / 'data'
SUN = DATA / 'sunrgbd' / 'SUNRGBD'
IMG_0063 = SUN / 'kv1' / 'b3dodata' / 'img_0063'
KV2 = SUN / 'kv2' / 'align_kv2' / '2014-12-18_11-31-54_260595134347'

W, H = 160, 120
K = np.array([[100.0, 0, 80.5], [0, 100.0, 60.5], [0, 0, 1]])  # 1-based centre of 160 x 120
CHAIR = Cuboid('chair', [0.2, 3.0, -0.3], [0.6, 0.5, 0.8], 0.2)
GAP, CAPTION = 4, 20  # contact sheet layout constants


def _frame(objects=(CHAIR,), *, name='kv2/handmade/f0', rng=None) -> SunRgbdFrame:
    depth = np.full((H, W), 2500, np.uint16)
    if rng is not None:
        depth = rng.integers(300, 7000, size=(H, W)).astype(np.uint16)
    depth[:10, :10] = 0
    return SunRgbdFrame(
        name=name,
        sensor='kv2',
        rgb=np.full((H, W, 3), 128, np.uint8),
        depth_mm=depth,
        camera=PinholeCamera.from_intrinsics(K, W, H),
        r_tilt=np.eye(3),
        objects=tuple(objects),
    )


def _project_0_based(points_upright: np.ndarray) -> np.ndarray:
    # Identity Rtilt: optical (x, y, z) = upright (x, -z, y); K's centre is 1-based.
    x, y, z = points_upright[:, 0], -points_upright[:, 2], points_upright[:, 1]
    return np.column_stack([K[0, 0] * x / z + K[0, 2] - 1, K[1, 1] * y / z + K[1, 2] - 1])


def _sheet_px(uv: np.ndarray, scale: int) -> tuple[int, int]:
    """0-based source pixel (u, v) -> (column, row) of a one-tile sheet scaled by ``scale``."""
    return round((uv[0] + 0.5) * scale - 0.5) + GAP, round((uv[1] + 0.5) * scale - 0.5) + GAP


def test_projected_box_corner_is_drawn_in_the_category_colour():
    box = Cuboid('chair', [-0.7, 3.0, -0.3], [0.6, 0.5, 0.8], 0.0)  # x -1..-0.4, y 2.75..3.25
    sheet = contact_sheet([_frame([box])], tile_width_px=4 * W)  # panels scaled by 4
    color = np.array(category_color('chair'))
    is_box = (sheet == color).all(axis=2)
    corners = _project_0_based(box.corners())
    col, row = _sheet_px(corners[np.argmax(corners[:, 1])], 4)  # lowest corner: off the label
    assert is_box[row - 1 : row + 2, col - 1 : col + 2].sum() >= 3
    # Halfway up, the front-left vertical edge (x = -1, y = 2.75) is centred where the pinhole
    # model with the 1-based principal point puts it (a 1 px error would move it by 4).
    front_left = _project_0_based(np.array([[-1.0, 2.75, -0.3]]))[0]
    col, row = _sheet_px(front_left, 4)
    hits = np.flatnonzero(is_box[row, col - 3 : col + 4]) + col - 3
    assert len(hits) >= 2 and abs(hits.mean() - col) <= 0.5
    # Likewise the front bottom edge (y = 2.75, z = -0.7) at its middle.
    col, row = _sheet_px(_project_0_based(np.array([[-0.7, 2.75, -0.7]]))[0], 4)
    hits = np.flatnonzero(is_box[row - 3 : row + 4, col]) + row - 3
    assert len(hits) >= 2 and abs(hits.mean() - row) <= 0.5
    # Far from every edge the image is untouched; the colour appears nowhere in the depth half.
    col, row = _sheet_px(_project_0_based(np.array([[0.6, 3.0, -0.3]]))[0], 4)
    assert (sheet[row, col] == 128).all()
    assert not is_box[:, GAP + 4 * W :].any()


def test_sheet_shape_is_a_grid_of_rgb_and_depth_tiles():
    frames = [_frame(name=f'kv2/handmade/f{i}') for i in range(16)]
    sheet = contact_sheet(frames, columns=4, tile_width_px=64)
    tile_h = round(H * 64 / W) + CAPTION
    assert sheet.shape == (GAP + 4 * (tile_h + GAP), GAP + 4 * (2 * 64 + GAP), 3)
    assert sheet.dtype == np.uint8
    five = contact_sheet(frames[:5], columns=4, tile_width_px=64)
    assert five.shape == (GAP + 2 * (tile_h + GAP), GAP + 4 * (2 * 64 + GAP), 3)
    assert contact_sheet(frames[:2], columns=4, tile_width_px=64).shape[1] == GAP + 2 * 132


def test_sheet_is_deterministic_and_colours_depend_only_on_the_name():
    rng = np.random.default_rng(5)
    frames = [_frame(name='kv2/a/x', rng=rng), _frame(name='kv2/a/y', rng=rng)]
    np.testing.assert_array_equal(contact_sheet(frames), contact_sheet(frames))
    assert category_color('chair') == category_color('chair')
    assert category_color('chair') != category_color('table')
    assert all(0 <= c <= 255 for c in category_color('night_stand'))


def test_depth_panel_is_coloured_with_missing_pixels_black():
    frame = _frame(rng=np.random.default_rng(8))
    tile = frame_tile(frame, tile_width_px=W)
    depth_panel = tile[:H, W:]
    np.testing.assert_array_equal(depth_panel, colorize_depth(frame.depth_mm))
    assert (depth_panel[:10, :10] == 0).all()
    assert (depth_panel[10:].reshape(-1, 3).max(axis=1) > 0).all()
    near, far = colorize_depth(np.array([[600, 5800]], np.uint16))[0]
    assert near[2] > near[0] and far[0] > far[2]  # turbo: near blue, far red
    with pytest.raises(InputError, match='max_depth_m > min_depth_m'):
        colorize_depth(frame.depth_mm, min_depth_m=3.0, max_depth_m=2.0)


def test_edges_are_clipped_at_the_near_plane():
    cam = PinholeCamera.from_intrinsics(K, W, H)
    in_front = project_cuboid_edges(CHAIR, cam, np.eye(3))
    assert in_front.shape == (12, 2, 2)
    corners = _project_0_based(CHAIR.corners())
    np.testing.assert_allclose(in_front[0], corners[[0, 1]])
    # A box from y = -1 to 3 m: its back face (y = -1) is behind the camera.
    around = Cuboid('bed', [0.0, 1.0, -0.5], [1.0, 4.0, 0.6], 0.0)
    edges = project_cuboid_edges(around, cam, np.eye(3), near_m=0.1)
    assert edges.shape == (8, 2, 2) and np.isfinite(edges).all()
    cut = _project_0_based(np.array([[-0.5, 0.1, -0.8], [0.5, 0.1, -0.2]]))
    assert any(np.allclose(p, cut[0]) for p in edges.reshape(-1, 2))
    assert any(np.allclose(p, cut[1]) for p in edges.reshape(-1, 2))
    behind = Cuboid('bed', [0.0, -2.0, -0.5], [1.0, 1.0, 0.6], 0.0)
    assert project_cuboid_edges(behind, cam, np.eye(3)).shape == (0, 2, 2)
    image = np.full((H, W, 3), 128, np.uint8)
    np.testing.assert_array_equal(draw_cuboids(image, [behind], cam, np.eye(3)), image)
    with pytest.raises(InputError, match='near_m: expected > 0'):
        project_cuboid_edges(CHAIR, cam, np.eye(3), near_m=0.0)


def test_real_frames_boxes_drawn_only_where_annotated():
    frames = [read_sunrgbd_frame(IMG_0063), read_sunrgbd_frame(KV2)]
    width = 160
    for frame in frames:
        tile = frame_tile(frame, tile_width_px=width)
        height = round(frame.camera.height_px * width / frame.camera.width_px)
        plain = cv2.resize(frame.rgb, (width, height), interpolation=cv2.INTER_AREA)
        changed = (tile[:height, :width] != plain).any(axis=2).mean()
        if frame.objects:
            assert changed > 0.01, frame.name
        else:
            assert changed == 0.0, frame.name
    sheet = contact_sheet(frames, tile_width_px=width)
    assert sheet.shape[1] == GAP + 2 * (2 * width + GAP)


def test_sheet_command_writes_the_png_of_a_seeded_choice(tmp_path, capsys):
    root = tmp_path / 'frames'
    for i in range(3):
        write_sunrgbd_frame(root / 'kv2' / 'h' / f'f{i}', _frame(name=f'kv2/h/f{i}'))
    out = tmp_path / 'sheets' / 'a.png'
    contact_sheet_command(root, out, count=2, seed=1)
    assert 'contact sheet of 2 frame(s)' in capsys.readouterr().out
    written = cv2.imread(str(out), cv2.IMREAD_COLOR)[..., ::-1]
    assert written.shape[1] == GAP + 2 * (2 * 320 + GAP)
    contact_sheet_command(root, tmp_path / 'b.png', count=2, seed=1)
    assert out.read_bytes() == (tmp_path / 'b.png').read_bytes()
    contact_sheet_command(root, tmp_path / 'all.png', count=16)
    folders = sorted((root / 'kv2' / 'h').iterdir())
    expected = contact_sheet([read_sunrgbd_frame(f) for f in folders])
    np.testing.assert_array_equal(cv2.imread(str(tmp_path / 'all.png'))[..., ::-1], expected)
    with pytest.raises(InputError, match='count: expected >= 1'):
        contact_sheet_command(root, out, count=0)


def test_sheet_input_errors():
    with pytest.raises(InputError, match='at least one frame'):
        contact_sheet([])
    with pytest.raises(InputError, match='columns: expected >= 1'):
        contact_sheet([_frame()], columns=0)
    with pytest.raises(InputError, match='tile_width_px'):
        frame_tile(_frame(), tile_width_px=4)
