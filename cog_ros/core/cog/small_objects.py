"""Small-object detection on the support surfaces of large boxes (thesis §3.3.2).

:func:`detect_on_supports` is :func:`~cog_ros.core.cog.detection.detect_models` for models with
``placement`` 'support': the surfaces of the supporting boxes (:mod:`cog_ros.core.cog.support`)
instead of the floor, the same scoring, pre-NMS pool and per-category NMS.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from cog_ros.core.cog.detection import BestWindows, StageClock, shared_parameters
from cog_ros.core.cog.detector import CogModel
from cog_ros.core.cog.scene_features import SceneFeatures
from cog_ros.core.cog.support import SupportSurface, support_surfaces, yaw_support_grids
from cog_ros.core.cog.window_grid import opposite_yaws
from cog_ros.core.errors import InputError
from cog_ros.core.scene3d import Cuboid


def detect_on_supports(
    scene: SceneFeatures,
    models: Sequence[CogModel],
    supports: Sequence[Cuboid],
    *,
    max_detections: int = 20,
    nms_iou: float = 0.25,
    score_threshold: float | Sequence[float] = -math.inf,
    pre_nms: int = 500,
    threads: int = 1,
    timings: dict[str, float] | None = None,
    surfaces_found: list[SupportSurface] | None = None,
    surfaces: Sequence[SupportSurface] | None = None,
) -> list[Cuboid]:
    """Detections of small-object models (``placement`` 'support') on the support surfaces of
    the boxes ``supports`` (:mod:`cog_ros.core.cog.support`), as :func:`detect_models` returns
    them. The models must share ``params`` and ``hypothesis_params``; the surfaces and the
    per-yaw point work are shared by all of them; ``threads`` yaws are scored in parallel (the
    boxes do not depend on it). ``surfaces``: search these instead of ``supports``' surfaces
    (:func:`~cog_ros.core.cog.support.room_surfaces`). The surfaces searched are appended to
    ``surfaces_found``."""
    if max_detections < 0 or pre_nms < 1:
        raise InputError(
            f'expected max_detections >= 0, pre_nms >= 1, got {max_detections}, {pre_nms}'
        )
    if not models or max_detections == 0:
        return []
    for model in models:
        if not model.on_supports:
            raise InputError(f'models: {model.category!r} is not a support-placed model')
    shared_parameters(models)
    clock = StageClock(timings)
    params, hyp = models[0].params, models[0].hypothesis_params
    if surfaces is None:
        surfaces = support_surfaces(scene, supports, hypothesis_params=hyp)
    if surfaces_found is not None:
        surfaces_found += surfaces
    clock.stop('supports')
    thresholds = np.broadcast_to(np.asarray(score_threshold, np.float64), (len(models),))
    best = [BestWindows(pre_nms) for _ in models]
    templates = [m.templates for m in models]

    def one_yaw(pair: tuple[int, int | None]) -> list[tuple]:
        offers = []
        for t, _, grid in yaw_support_grids(
            scene, templates, surfaces, *pair, params=params, hypothesis_params=hyp
        ):
            if len(grid):
                s = grid.scores(models[t].w, params=params)
                above = s > thresholds[t]
                offers.append((t, s[above], grid.centers_m[above], grid.size_m, grid.yaw_rad))
        return offers

    pairs = opposite_yaws(hyp.num_yaws) if surfaces else []
    if threads > 1 and len(pairs) > 1:
        with ThreadPoolExecutor(threads) as pool:  # the compiled kernels release the GIL
            done = list(pool.map(one_yaw, pairs))
    else:
        done = [one_yaw(pair) for pair in pairs]
    for offers in done:  # in yaw order: the same boxes for any thread count
        for t, *offer in offers:
            best[t].offer(*offer)
    clock.stop('support_windows')
    out: list[Cuboid] = []
    for model, keep in zip(models, best):
        out += keep.kept(model.category, iou_threshold=nms_iou, limit=max_detections)
    clock.stop('nms')
    return out
