"""``cog-ros synth road``: procedural road scenes written in the KITTI 2015 scene-flow layout.

The real KITTI samples have no object map, so foreground / background metrics and the scene-flow
stages meant for moving objects are measured here (``eval sceneflow --data DIR``). Each frame is
one scene of :func:`~cog_ros.core.synthetic.stereo_scenes.render_stereo_scene` at KITTI's size and
focal length: ``training/image_2|3/<id>_10|11.png``, ``disp_occ_0|1``, ``disp_noc_0|1``,
``flow_occ|noc``, ``obj_map`` and ``calib_cam_to_cam/<id>.txt`` (``P_rect_02`` / ``P_rect_03``).
Frame i depends only on (seed, i). The folder is written under a temporary name and renamed when
complete, so an interrupted run never leaves a folder that looks like a finished dataset.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import cv2
import numpy as np
from tqdm import tqdm

from cog_ros.core.datasets.kitti_png import write_kitti_disparity_png, write_kitti_flow_png
from cog_ros.core.errors import InputError
from cog_ros.core.synthetic.stereo_scenes import StereoSceneParams, render_stereo_scene
from cog_ros.tools.executor import ExecutorSpec, Failed, open_executor

# KITTI 2015's colour cameras: 1242 x 375 px, f = 721.5 px, baseline 0.54 m.
KITTI_ROAD = StereoSceneParams(width_px=1242, height_px=375, focal_px=721.5377, baseline_m=0.54)
FORMAT = 'cog_ros synthetic road scenes, KITTI 2015 layout'


def _write_rgb(path: Path, rgb: np.ndarray) -> None:
    if not cv2.imwrite(str(path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)):
        raise OSError(f'could not write {path}')


def _calib_text(scene) -> str:
    """calib_cam_to_cam with the colour pair only (cam 2 at the cam-0 origin)."""

    def line(key: str, values: np.ndarray) -> str:
        return f'{key}: ' + ' '.join(f'{v:.12e}' for v in np.ravel(values))

    size = np.array([scene.stereo.left.width_px, scene.stereo.left.height_px], float)
    return '\n'.join(
        [
            line('S_rect_02', size),
            line('P_rect_02', scene.stereo.left.p),
            line('S_rect_03', size),
            line('P_rect_03', scene.stereo.right.p),
            '',
        ]
    )


def write_road_frame(root: Path, frame_id: str, scene) -> None:
    """One scene's files under ``root/training``."""
    base = root / 'training'
    images = {
        ('image_2', '10'): scene.left_0,
        ('image_2', '11'): scene.left_1,
        ('image_3', '10'): scene.right_0,
        ('image_3', '11'): scene.right_1,
    }
    for (folder, t), rgb in images.items():
        _write_rgb(base / folder / f'{frame_id}_{t}.png', rgb)
    gt = scene.ground_truth
    for key in ('disp_occ_0', 'disp_noc_0', 'disp_occ_1', 'disp_noc_1'):
        write_kitti_disparity_png(base / key / f'{frame_id}_10.png', gt[key])
    for key in ('flow_occ', 'flow_noc'):
        write_kitti_flow_png(base / key / f'{frame_id}_10.png', gt[key])
    if not cv2.imwrite(str(base / 'obj_map' / f'{frame_id}_10.png'), gt['obj_map']):
        raise OSError(f'could not write the obj_map of {frame_id}')
    (base / 'calib_cam_to_cam' / f'{frame_id}.txt').write_text(_calib_text(scene))


def _road_frame(job: tuple[Path, str, int, int, StereoSceneParams]) -> str:
    partial, frame_id, seed, index, params = job
    scene = render_stereo_scene(params, rng=np.random.default_rng([seed, index]))
    write_road_frame(partial, frame_id, scene)
    return frame_id


def write_road_dataset(
    out: Path,
    *,
    n_frames: int,
    seed: int,
    params: StereoSceneParams = KITTI_ROAD,
    progress: bool = True,
    executor: ExecutorSpec | None = None,
) -> list[str]:
    """Write ``n_frames`` scenes to the new folder ``out`` on ``executor`` (default: this
    process; the output does not depend on it); returns the frame ids."""
    out = Path(out)
    if n_frames < 1:
        raise InputError(f'--frames must be >= 1, got {n_frames}')
    if out.exists():
        raise InputError(f'{out} already exists; choose a new folder')
    partial = out.with_name(out.name + '.partial')
    if partial.exists():
        shutil.rmtree(partial)
    folders = ['image_2', 'image_3', 'disp_occ_0', 'disp_noc_0', 'disp_occ_1', 'disp_noc_1']
    folders += ['flow_occ', 'flow_noc', 'obj_map', 'calib_cam_to_cam']
    for folder in folders:
        (partial / 'training' / folder).mkdir(parents=True)
    ids = [f'{i:06d}' for i in range(n_frames)]
    jobs = [(partial, frame_id, seed, index, params) for index, frame_id in enumerate(ids)]
    with open_executor(executor or ExecutorSpec(workers=1)) as pool:
        for job, result in zip(
            jobs, tqdm(pool.imap(_road_frame, jobs), total=len(jobs), desc='road',
                       disable=not progress), strict=True,
        ):  # fmt: skip
            if isinstance(result, Failed):  # nothing is read: a failure here is a bug
                raise RuntimeError(f'road frame {job[1]}: {result.error}')
    (partial / 'synthetic.json').write_text(
        json.dumps({'format': FORMAT, 'seed': seed, 'frames': n_frames}, indent=2) + '\n'
    )
    partial.rename(out)
    return ids
