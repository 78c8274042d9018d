"""Synthetic indoor RGB-D frames in the SUN RGB-D raw per-frame layout, with exact ground truth.

Frame ``index`` of a dataset with seed ``seed`` depends only on ``(seed, index)``: its
generators come from ``np.random.SeedSequence([seed, index])`` (one child stream each for the
layout, the sensor noise and the RGB noise), so any subset can be regenerated, in any order and
with any number of worker processes.

Folder: ``<out>/[<split>/]<sensor>/synthetic/<name>/`` (the sensor folder name lets the reader
detect the sensor), with the standard files of :func:`write_sunrgbd_frame` — ``image/<name>.jpg``,
``depth/<name>.png`` (bit-rotated uint16 mm), ``intrinsics.txt``, ``extrinsics/*.txt``,
``scene.txt``, ``annotation3Dfinal/index.json``, ``annotation3Dlayout/index.json`` — plus:

* ``instance/<name>.png``: uint16 per-pixel object ids, 0 = none (room, dressing, nothing, or
  an object too little seen to be annotated), i = object i-1 of ``annotation3Dfinal``
  (annotated objects are those with at least ``min_valid_px`` pixels of valid sensor depth;
  boxes are amodal, as in SUN RGB-D).
* ``depth_gt/<name>.png``: noise-free depth of every pixel, same bit-rotated mm encoding.
* ``support.json``: per annotated object (same order): category, variant, style, box (upright
  frame), ``support_z_m`` (the latent support-surface height of large objects: mattress top,
  table/desk/dresser/night-stand/counter top, seat) and every ``support_surfaces`` entry
  (name, z, floor polygon, free height above), and for every object what it rests on
  (``rests_on`` category or 'floor', ``rests_on_z_m``, ``supported_by`` = annotation index of the
  supporter or null, ``supporter_box``), plus visible/valid pixel counts; the camera height,
  pitch, roll; the layout; seed and index. Heights are upright-frame z (camera at z = 0).
* ``parts.json``: per annotated object its parts (shape, centre, size, yaw, material kind).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from cog_ros.core.datasets.sunrgbd import SunRgbdFrame, encode_sunrgbd_depth, write_sunrgbd_frame
from cog_ros.core.errors import DatasetError, InputError
from cog_ros.core.synthetic.indoor.render import render_view
from cog_ros.core.synthetic.indoor.scene import (
    IndoorScenePlan,
    object_parts_record,
    object_record,
    plan_indoor_scene,
    upright_cuboid,
    upright_layout,
)
from cog_ros.core.synthetic.indoor.sensor import simulate_depth, simulate_rgb, true_depth_mm

SUBSET = 'synthetic'
FORMAT = 'cog_ros synthetic indoor v1'


@dataclass(frozen=True, slots=True, eq=False)
class SyntheticIndoorFrame:
    """A generated frame: the SUN RGB-D frame plus its extra ground truth.

    Attributes:
        frame: image, sensor depth, K, Rtilt, scene, annotated boxes, layout.
        instance: (H, W) uint16 object ids (0 = none, i = ``frame.objects[i - 1]``).
        depth_true_mm: (H, W) uint16 noise-free depth, 0 = no surface.
        support: the ``support.json`` document.
        parts: the ``parts.json`` document.
        plan: the layout it was rendered from (room frame).
    """

    frame: SunRgbdFrame
    instance: np.ndarray
    depth_true_mm: np.ndarray
    support: dict[str, Any]
    parts: dict[str, Any]
    plan: IndoorScenePlan


def frame_rngs(seed: int, index: int) -> tuple[np.random.Generator, ...]:
    """(layout, depth noise, rgb noise) generators of frame ``index``."""
    if seed < 0 or index < 0:
        raise InputError(f'seed and index must be >= 0, got seed={seed}, index={index}')
    children = np.random.SeedSequence([seed, index]).spawn(3)
    return tuple(np.random.default_rng(c) for c in children)


def frame_name(seed: int, index: int, room_type: str | None = None) -> str:
    """File stem of frame ``index``, e.g. ``synth_7_000042``, or ``synth_7_bedroom_000042``
    for a dataset of one room type (another frame than the mixed dataset's frame 42)."""
    return (
        f'synth_{seed}_{index:06d}'
        if room_type is None
        else f'synth_{seed}_{room_type}_{index:06d}'
    )


def plan_frame(
    seed: int, index: int, *, sensor: str | None = None, room_type: str | None = None
) -> IndoorScenePlan:
    """The layout stage of frame ``index`` alone (no rendering): same plan as the full frame."""
    return plan_indoor_scene(frame_rngs(seed, index)[0], sensor=sensor, room_type=room_type)


def synthesize_indoor_frame(
    seed: int,
    index: int,
    *,
    sensor: str | None = None,
    room_type: str | None = None,
    image_scale: float = 1.0,
    min_valid_px: int | None = None,
    threads: int = 0,
    stem: str | None = None,
) -> SyntheticIndoorFrame:
    """Plan, render and sense frame ``index`` of dataset ``seed``.

    ``image_scale`` < 1 renders a smaller image (K scaled accordingly; for tests).
    ``min_valid_px`` = pixels with valid sensor depth an object needs to be annotated
    (default: 4e-4 of the image, at least 12). ``threads``: ray-casting threads (0 = all);
    the result does not depend on it. ``stem``: the frame's name (default
    ``synth_<seed>_<index>``).
    """
    if not 0.05 <= image_scale <= 1.0:
        raise InputError(f'image_scale: expected a value in [0.05, 1], got {image_scale}')
    layout_rng, depth_rng, rgb_rng = frame_rngs(seed, index)
    plan = plan_indoor_scene(layout_rng, sensor=sensor, room_type=room_type)
    camera = plan.sensor.camera(image_scale)
    view = render_view(plan, camera, threads=threads)
    depth_mm = simulate_depth(view, plan.sensor, depth_rng)
    rgb = simulate_rgb(view, rgb_rng)
    if min_valid_px is None:
        min_valid_px = max(12, round(4e-4 * camera.width_px * camera.height_px))

    n_obj = len(plan.objects)
    owner = view.object_index.reshape(-1)
    has = owner >= 0
    visible_px = np.bincount(owner[has], minlength=n_obj)
    valid_px = np.bincount(owner[has & (depth_mm.reshape(-1) > 0)], minlength=n_obj)
    keep = [i for i in range(n_obj) if valid_px[i] >= min_valid_px]
    annotated = {plan_index: k for k, plan_index in enumerate(keep)}
    lookup = np.zeros(n_obj + 1, dtype=np.uint16)
    for plan_index, k in annotated.items():
        lookup[plan_index + 1] = k + 1
    instance = lookup[view.object_index + 1]

    name = frame_name(seed, index) if stem is None else stem
    cuboids = tuple(upright_cuboid(plan, plan.objects[i]) for i in keep)
    frame = SunRgbdFrame(
        name=f'{plan.sensor.name}/{SUBSET}/{name}',
        sensor=plan.sensor.name,
        rgb=rgb,
        depth_mm=depth_mm,
        camera=camera,
        r_tilt=plan.pose.r_tilt,
        scene=plan.room.scene,
        objects=cuboids,
        layout=upright_layout(plan),
    )
    records = []
    for i in keep:
        rec = object_record(plan, i, annotated)
        rec['visible_px'], rec['valid_depth_px'] = int(visible_px[i]), int(valid_px[i])
        records.append(rec)
    layout = frame.layout
    assert layout is not None
    support = {
        'format': FORMAT,
        'frame': frame.name,
        'seed': seed,
        'index': index,
        'scene': plan.room.scene,
        'sensor': plan.sensor.name,
        'coordinates': 'SUN RGB-D upright frame: x right, y forward (camera heading), z up, '
        'metres, camera centre at the origin; size_m = (depth along yaw, width, '
        'height); yaw = direction the object front faces',
        'camera': {
            'height_m': plan.pose.position[2],
            'pitch_down_deg': math.degrees(plan.pose.pitch_rad),
            'roll_deg': math.degrees(plan.pose.roll_rad),
        },
        'layout': {
            'floor_polygon_xy_m': layout.floor_polygon_xy_m.tolist(),
            'floor_z_m': layout.floor_z_m,
            'ceiling_z_m': layout.ceiling_z_m,
            'corners': len(plan.room.polygon),
        },
        'objects': records,
        'unannotated_objects': n_obj - len(keep),
    }
    parts = {
        'format': FORMAT,
        'frame': frame.name,
        'objects': [object_parts_record(plan, i) for i in keep],
    }
    return SyntheticIndoorFrame(frame, instance, true_depth_mm(view), support, parts, plan)


def frame_folder(out: Path, sensor: str, name: str, split: str | None = None) -> Path:
    """``out/[split/]sensor/synthetic/name``."""
    base = Path(out) / split if split else Path(out)
    return base / sensor / SUBSET / name


def _write_png(path: Path, image: np.ndarray) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), image):
        raise DatasetError(f'{path}: cannot write image')


def write_synthetic_indoor_frame(
    out: Path, result: SyntheticIndoorFrame, *, split: str | None = None, jpeg_quality: int = 92
) -> Path:
    """Write one generated frame under ``out`` (see module docstring); returns its folder.

    ``support.json`` is written last, so its presence marks a complete frame.
    """
    stem = result.frame.name.rsplit('/', 1)[-1]
    folder = frame_folder(out, result.frame.sensor, stem, split)
    write_sunrgbd_frame(folder, result.frame, jpeg_quality=jpeg_quality)
    boxes = folder / 'annotation3Dfinal' / 'index.json'
    if not boxes.exists():  # no object seen: still write the (empty) annotation file
        layout_doc = json.loads((folder / 'annotation3Dlayout' / 'index.json').read_text())
        boxes.parent.mkdir(parents=True, exist_ok=True)
        boxes.write_text(json.dumps({**layout_doc, 'objects': []}, indent=4))
    _write_png(folder / 'instance' / f'{stem}.png', result.instance)
    _write_png(folder / 'depth_gt' / f'{stem}.png', encode_sunrgbd_depth(result.depth_true_mm))
    (folder / 'parts.json').write_text(json.dumps(result.parts, indent=1))
    (folder / 'support.json').write_text(json.dumps(result.support, indent=1))
    return folder
