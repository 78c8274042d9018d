"""``cog-ros synth indoor`` (tools layer): dataset folders, worker-count independence, resume."""

from __future__ import annotations

from pathlib import Path

import pytest

from cog_ros.core.datasets.sunrgbd import find_sunrgbd_frames, read_sunrgbd_frame
from cog_ros.core.errors import InputError
from cog_ros.tools.synth_indoor import synth_indoor_command

SEED = 99


def _files(root: Path) -> dict[str, bytes]:
    return {
        str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob('*')) if p.is_file()
    }


def test_command_writes_the_same_frames_with_one_or_two_workers(tmp_path):
    one, two = tmp_path / 'one', tmp_path / 'two'
    synth_indoor_command(one, 3, SEED, 'train', False, workers=1)
    synth_indoor_command(two, 3, SEED, 'train', False, workers=2)
    frames = find_sunrgbd_frames(one / 'train')
    assert [f.name for f in frames] == sorted(f'synth_{SEED}_{i:06d}' for i in range(3))
    for folder in frames:
        frame = read_sunrgbd_frame(folder)
        assert frame.sensor == folder.parents[1].name and frame.objects
    assert _files(one) == _files(two)


def test_command_resumes_an_interrupted_run(tmp_path):
    synth_indoor_command(tmp_path, 2, SEED, None, False, workers=1)
    before = _files(tmp_path)
    folder = find_sunrgbd_frames(tmp_path)[1]
    (folder / 'support.json').unlink()  # as if killed before the last file
    (folder / 'depth' / f'{folder.name}.png').unlink()
    synth_indoor_command(tmp_path, 2, SEED, None, False, workers=1)
    assert _files(tmp_path) == before


def test_one_room_type_names_its_frames_apart_from_the_mixed_dataset(tmp_path):
    synth_indoor_command(tmp_path, 2, SEED, None, False, workers=1)
    mixed = _files(tmp_path)
    synth_indoor_command(tmp_path, 3, SEED, None, False, workers=1, room_type='bathroom')
    frames = find_sunrgbd_frames(tmp_path)
    names = sorted(f.name for f in frames)
    assert names == sorted(
        [f'synth_{SEED}_{i:06d}' for i in range(2)]
        + [f'synth_{SEED}_bathroom_{i:06d}' for i in range(3)]
    )
    assert {k: v for k, v in _files(tmp_path).items() if 'bathroom' not in k} == mixed
    scenes = [read_sunrgbd_frame(f).scene for f in frames if 'bathroom' in f.name]
    assert scenes == ['bathroom'] * 3


def test_command_rejects_bad_arguments(tmp_path):
    with pytest.raises(InputError, match='--scenes: expected >= 1'):
        synth_indoor_command(tmp_path, 0, SEED, None, False)
    with pytest.raises(InputError, match='--split: expected a plain folder name'):
        synth_indoor_command(tmp_path, 1, SEED, 'kv1', False)
    with pytest.raises(InputError, match=r"--room-type: expected one of bedroom, .*got 'attic'"):
        synth_indoor_command(tmp_path, 1, SEED, None, False, room_type='attic')
