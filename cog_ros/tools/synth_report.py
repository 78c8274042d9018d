"""``cog-ros synth stats`` and ``cog-ros synth sheet``: check SUN RGB-D-format frames (real or
synthetic) against the real samples, as numbers and as a picture."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from cog_ros.core.datasets.sunrgbd import SunRgbdFrame, find_sunrgbd_frames, read_sunrgbd_frame
from cog_ros.core.datasets.sunrgbd_sources import sunrgbd_frame_sources
from cog_ros.core.errors import DatasetError, InputError
from cog_ros.core.render import save_png
from cog_ros.core.synthetic.contact_sheet import contact_sheet
from cog_ros.core.synthetic.indoor_stats import compute_indoor_stats, format_stats_table

REPO = Path(__file__).resolve().parents[2]
# The real SUN RGB-D samples (every form sunrgbd_frame_sources reads): the default reference.
DEFAULT_REFERENCE = REPO.parent / 'shared' / 'data' / 'sunrgbd'


def _frame_folders(root: Path) -> list[Path]:
    folders = find_sunrgbd_frames(root)
    if not folders:
        raise DatasetError(f'{root}: no SUN RGB-D frame folder (image/, depth/, intrinsics.txt)')
    return folders


def _read_all(root: Path) -> Iterator[SunRgbdFrame]:
    """Every SUN RGB-D frame under ``root`` (``sunrgbd_frame_sources``: raw layout, then
    VoteNet-processed ones with their points turned back into depth images, then VoteNet RGB-D
    frames), so real samples of every form count."""
    for load in sunrgbd_frame_sources(root).values():
        yield load()


def synth_stats_command(root: Path, *, reference: Path | None, out_json: Path | None) -> None:
    """Print the statistics table of the frames under ``root`` next to a reference set.

    ``reference=None`` uses the real samples (``DEFAULT_REFERENCE``) when they are present, else
    prints the dataset column alone. ``out_json`` receives ``{'dataset': ..., 'reference': ...}``
    (``reference`` null when there is none).
    """
    stats = compute_indoor_stats(_read_all(root))
    if reference is None and DEFAULT_REFERENCE.is_dir():
        reference = DEFAULT_REFERENCE
    ref_stats = None
    if reference is not None:
        ref_stats = compute_indoor_stats(_read_all(reference))
    print(f'dataset: {root}')
    print(f'reference: {reference if reference is not None else "(none)"}')
    print(format_stats_table(stats, ref_stats))
    if out_json is not None:
        doc = {
            'dataset': {'root': str(root), **stats.to_json_dict()},
            'reference': None
            if ref_stats is None
            else {'root': str(reference), **ref_stats.to_json_dict()},
        }
        out_json.parent.mkdir(parents=True, exist_ok=True)
        out_json.write_text(json.dumps(doc, indent=2, allow_nan=False) + '\n')
        print(f'statistics: {out_json}')


def contact_sheet_command(root: Path, out_png: Path, *, count: int = 16, seed: int = 0) -> None:
    """Write a contact sheet of ``count`` frames under ``root`` drawn at random (``seed``).

    Frames appear in folder order; all of them when there are at most ``count``.
    """
    if count < 1:
        raise InputError(f'count: expected >= 1, got {count}')
    folders = _frame_folders(root)
    rng = np.random.default_rng(seed)
    chosen = sorted(rng.choice(len(folders), size=min(count, len(folders)), replace=False))
    sheet = contact_sheet([read_sunrgbd_frame(folders[i]) for i in chosen])
    out_png.parent.mkdir(parents=True, exist_ok=True)
    save_png(out_png, sheet)
    print(f'contact sheet of {len(chosen)} frame(s): {out_png}')
