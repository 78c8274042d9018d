"""Support-surface heights vs the generator's truth (not a test: prints numbers).

For the synthetic frames under ``--data`` (``cog-ros synth indoor``; their ``support.json`` says
which box every small object rests on and at what height), prints per small-object category:

* ``GT box``: the height error of the nearest surface that
  :func:`~cog_ros.core.cog.support.support_surfaces` finds in the annotated supporting box
  (what training searches), and how often that box yields no surface;
* ``published``: the same for the surfaces the node's pipeline searched (``--model`` with its
  small-object models, the node's defaults: the published large boxes at least
  ``detection.support_min_confidence`` confident), in the box that overlaps the supporting box
  most (IoU >= 0.25), and how often no searched surface lies in such a box (then the object
  cannot be found at inference); for the categories ``detection.small_object_search`` sends
  room-wide, the nearest of the frame's surfaces searched (no box needed; none: no surface);
* ``latent``: where the large models carry a latent support surface
  (:mod:`cog_ros.core.cog.latent_surface`), the error of the annotated supporting box's
  inferred surface (the middle of its best slice of 7).

Errors in centimetres (median, 90th percentile, share within 5 cm); also the median time of
``support_surfaces`` per frame.

    .venv/bin/python benchmarks/bench_support_surfaces.py --data test200 [--max-frames 100]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from pathlib import Path

os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')

import numpy as np

from cog_ros.core.cog.descriptor import cuboid_features
from cog_ros.core.cog.latent_surface import support_height_m, surface_scores, surface_slices
from cog_ros.core.cog.params import scene_key
from cog_ros.core.cog.pipeline import detect_rgbd, prepare_scenes
from cog_ros.core.cog.scene_features import prepare_sunrgbd_scene, sunrgbd_rgbd
from cog_ros.core.cog.support import (
    ROOM_SURFACE_CATEGORY,
    SMALL_OBJECT_CATEGORIES,
    support_surfaces,
)
from cog_ros.core.datasets.sunrgbd import read_sunrgbd_frame
from cog_ros.core.metrics.sunrgbd import cuboid_iou_matrix
from cog_ros.core.scene3d import Cuboid
from cog_ros.tools.eval_detection import (
    load_models,
    load_stage_cascade,
    node_detection_params,
    packaged_model_dir,
)


def _box(doc: dict) -> Cuboid:
    return Cuboid(
        doc['category'], np.array(doc['center_m']), np.array(doc['size_m']), doc['yaw_rad']
    )


def _summary(errors: list[float], missing: int) -> str:
    if not errors:
        return f'{"-":>6s} {"-":>6s} {"-":>6s} {missing:>8d}'
    cm = 100 * np.array(errors)
    return (
        f'{np.median(cm):6.1f} {np.percentile(cm, 90):6.1f} {np.mean(cm < 5):6.2f} {missing:>8d}'
    )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--data', type=Path, required=True)
    parser.add_argument('--model', type=Path, default=None)
    parser.add_argument('--max-frames', type=int, default=100)
    args = parser.parse_args()
    files = sorted(args.data.glob('**/support.json'))[: args.max_frames]
    if not files:
        raise SystemExit(f'{args.data}: no support.json (synthetic frames) found')
    folder = packaged_model_dir() if args.model is None else args.model
    models = load_models(folder)
    small_models = [m for m in models if m.on_supports]
    if not small_models:
        raise SystemExit(f'{folder}: no small-object model (their surfaces are what is measured)')
    detection = node_detection_params()
    cascade = load_stage_cascade(folder, detection, models)
    params, hyp = small_models[0].params, small_models[0].hypothesis_params
    truth_err = {c: [] for c in SMALL_OBJECT_CATEGORIES}
    found_err = {c: [] for c in SMALL_OBJECT_CATEGORIES}
    no_surface = dict.fromkeys(SMALL_OBJECT_CATEGORIES, 0)
    not_published = dict.fromkeys(SMALL_OBJECT_CATEGORIES, 0)
    latent_err = {c: [] for c in SMALL_OBJECT_CATEGORIES}
    latent = {m.category: m for m in models if m.surface is not None}
    seconds = []
    for path in files:
        doc = json.loads(path.read_text())
        small = [
            o
            for o in doc['objects']
            if o['category'] in SMALL_OBJECT_CATEGORIES and o.get('supporter_box')
        ]
        if not small:
            continue
        frame = read_sunrgbd_frame(path.parent)
        frame_scene = prepare_sunrgbd_scene(frame, params=params)
        searched: list = []  # the surfaces the pipeline searched, as the node publishes them
        detect_rgbd(
            *sunrgbd_rgbd(frame), models, params=detection, cascade=cascade, surfaces=searched
        )
        room = [s.z_m for s in searched if s.box.category == ROOM_SURFACE_CATEGORY]
        boxes = [s.box for s in searched if s.box.category != ROOM_SURFACE_CATEGORY]
        boxes = list({id(b): b for b in boxes}.values())
        scenes = prepare_scenes(*sunrgbd_rgbd(frame), models, max_depth_m=detection.max_depth_m)
        for obj in small:
            category, height = obj['category'], float(obj['rests_on_z_m'])
            supporter = _box(obj['supporter_box'])
            large = latent.get(supporter.category)
            if large is not None:
                scene = scenes[scene_key(large.params)]
                z = cuboid_features(scene, [supporter], params=large.params) @ large.w
                slices = surface_slices(scene, [supporter], params=large.params)
                _, h = surface_scores(z, slices, large.surface)
                z_m = support_height_m(supporter, int(h[0]), large.surface.slices)
                latent_err[category].append(abs(z_m - height))
            started = time.perf_counter()
            surfaces = support_surfaces(frame_scene, [supporter], hypothesis_params=hyp)
            seconds.append(time.perf_counter() - started)
            if surfaces:
                truth_err[category].append(min(abs(s.z_m - height) for s in surfaces))
            else:
                no_surface[category] += 1
            if detection.search_of(category) == 'room':
                if room:
                    found_err[category].append(min(abs(z - height) for z in room))
                else:
                    not_published[category] += 1
                continue
            overlap = cuboid_iou_matrix([supporter], boxes)[0] if boxes else np.zeros(0)
            if not len(overlap) or overlap.max() < 0.25:
                not_published[category] += 1
                continue
            box = boxes[int(np.argmax(overlap))]
            found = [s.z_m for s in searched if s.box is box]
            found_err[category].append(min(abs(z - height) for z in found))
    print(f'{len(files)} frames of {args.data}; heights in cm\n')
    head = f'{"median":>6s} {"p90":>6s} {"<5cm":>6s}'
    print(f'{"":15s} {"GT box":^30s}   {"published box (or room-wide)":^30s}')
    print(f'{"category":10s} {"n":>4s} {head} {"none":>8s}   {head} {"not found":>8s}')
    for c in SMALL_OBJECT_CATEGORIES:
        truth, found = (
            _summary(truth_err[c], no_surface[c]),
            _summary(found_err[c], not_published[c]),
        )
        count = len(truth_err[c]) + no_surface[c]
        where = ' (room-wide)' if detection.search_of(c) == 'room' else ''
        print(f'{c:10s} {count:4d} {truth}   {found}{where}')
    if latent:
        print(f'\nlatent surface of the annotated supporting box:\n{"category":10s} {head}')
        for c in SMALL_OBJECT_CATEGORIES:
            print(f'{c:10s} {_summary(latent_err[c], 0)[:20]}')
    if seconds:
        print(f'\nsupport_surfaces: median {1e3 * statistics.median(seconds):.2f} ms per box')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
