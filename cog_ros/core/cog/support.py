"""Support surfaces of large boxes, and the windows of small objects standing on them (§3.3.2).

Small objects (pillow, lamp, monitor, tv) are not searched on the floor but only on the
horizontal surfaces of large boxes (``HypothesisParams.placement = 'support'``): the boxes the
first stages published at inference, the annotated large boxes in training, so that both see the
same kind of surface.

A support surface of a box is a height where the scene's up-facing points (normal elevation
> 67.5°, ``SceneFeatures.normal_band == 0``) inside the box's floor rectangle pile up: their
heights are histogrammed in ``SUPPORT_BIN_M`` bins from ``SUPPORT_LOW_FRACTION`` of the box
height above its bottom to ``SUPPORT_ABOVE_M`` above its top, weighted by the subsampling
weight; the ``max_supports_per_box`` most populated local maxima with at least
``support_min_points`` points, ``SUPPORT_MIN_GAP_M`` apart, are the box's surfaces, each at the
mean height of its bin's points (a mattress, a seat, a table top; a box with no such peak has
none). The thesis' latent support surface (the h-th of 7 vertical slices, with surface
features, trained by CCCP) is :mod:`cog_ros.core.cog.latent_surface`: it rescores the large
boxes themselves; the small objects are searched on these measured heights, which are finer
than a seventh of a box (heights compared in ``benchmarks/bench_support_surfaces.py``).

Windows on a surface stand at its height and are those whose centre lies over the supporting
box's floor rectangle (:func:`~cog_ros.core.cog.hypotheses.window_grid` with ``footprint``).
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass, replace

import numpy as np

from cog_ros.core.cog.hypotheses import (
    HypothesisParams,
    SizeTemplates,
    inside_footprint,
    window_grid,
    window_grids,
    yaw_points,
)
from cog_ros.core.cog.params import CogParams
from cog_ros.core.cog.scene_features import SceneFeatures
from cog_ros.core.cog.window_grid import WindowGrid, mirrored_grid, opposite_yaws
from cog_ros.core.metrics.sunrgbd import SUNRGBD_10_CLASSES
from cog_ros.core.scene3d import Cuboid

# What can support a small object: the large categories the floor-standing detector finds.
SUPPORT_CATEGORIES = SUNRGBD_10_CLASSES
# The thesis' small objects (box, which mostly stands on the floor, is left to the floor search).
SMALL_OBJECT_CATEGORIES = ('lamp', 'monitor', 'pillow', 'tv')
SUPPORT_BIN_M = 0.03
SUPPORT_LOW_FRACTION = 0.15
SUPPORT_ABOVE_M = 0.05
SUPPORT_MIN_GAP_M = 0.1


@dataclass(frozen=True, slots=True, eq=False)
class SupportSurface:
    """A horizontal surface of a supporting box.

    Attributes:
        z_m: height of the surface (upright frame).
        box: the supporting box; the surface spans its floor rectangle.
        points: weighted up-facing points found at that height.
    """

    z_m: float
    box: Cuboid
    points: float

    def slab(self, thickness_m: float = 0.02) -> Cuboid:
        """The surface as a flat box (for drawing): the supporting box's floor rectangle, its
        category and yaw, ``thickness_m`` thick just below ``z_m``."""
        center = np.array([*self.box.center_m[:2], self.z_m - thickness_m / 2])
        size = np.array([*self.box.size_m[:2], thickness_m])
        return Cuboid(self.box.category, center, size, self.box.yaw_rad)


def small_object_params(
    params: CogParams, hypothesis_params: HypothesisParams, *, heading_cells: int = 0
) -> tuple[CogParams, HypothesisParams]:
    """The feature and window parameters of a small-object model derived from a large one's:
    3×3×3 cells (the thesis' for lamps and pillows), ``heading_cells`` 1 for the thesis'
    monitors and TVs (one cell through their thin depth by 3×3; measured worse than 3×3×3 on
    held-out synthetic frames, ``models/README.md``), windows on support surfaces, and 20
    instead of 50 weighted points for a window (small objects image small)."""
    return replace(params, cells_per_axis=3, heading_cells=heading_cells), replace(
        hypothesis_params, placement='support', min_window_points=20.0
    )


def support_surfaces(
    scene: SceneFeatures,
    boxes: Sequence[Cuboid],
    *,
    hypothesis_params: HypothesisParams = HypothesisParams(),
) -> list[SupportSurface]:
    """The support surfaces of ``boxes`` found in ``scene``'s points (module docstring), box by
    box, highest first within a box."""
    up = scene.normal_band == 0
    points = scene.points_m[up]
    out: list[SupportSurface] = []
    for box in boxes:
        bottom = float(box.center_m[2] - box.size_m[2] / 2)
        low = bottom + SUPPORT_LOW_FRACTION * float(box.size_m[2])
        high = bottom + float(box.size_m[2]) + SUPPORT_ABOVE_M
        near = points[(points[:, 2] >= low) & (points[:, 2] < high)]
        heights = near[inside_footprint(box, near[:, :2]), 2]
        if not len(heights):
            continue
        bins = max(int(np.ceil((high - low) / SUPPORT_BIN_M)), 1)
        which = np.minimum(((heights - low) / SUPPORT_BIN_M).astype(np.int64), bins - 1)
        counts = np.bincount(which, minlength=bins) * scene.point_weight
        padded = np.concatenate([[-1.0], counts, [-1.0]])
        peaks = [
            b
            for b in np.argsort(-counts, kind='stable')
            if counts[b] >= max(hypothesis_params.support_min_points, 1e-9)
            and counts[b] >= padded[b]
            and counts[b] >= padded[b + 2]
        ]
        chosen: list[float] = []
        for b in peaks:
            z = float(heights[which == b].mean())
            if all(abs(z - other) >= SUPPORT_MIN_GAP_M for other in chosen):
                chosen.append(z)
                out.append(SupportSurface(z, box, float(counts[b])))
            if len(chosen) == hypothesis_params.max_supports_per_box:
                break
    return out


def support_window_grids(
    scene: SceneFeatures,
    templates: Sequence[SizeTemplates],
    surfaces: Sequence[SupportSurface],
    *,
    params: CogParams = CogParams(),
    hypothesis_params: HypothesisParams = HypothesisParams(),
) -> Iterator[tuple[int, float, WindowGrid]]:
    """``(templates index, surface height, grid)`` for every yaw, surface, template set and
    size: the windows standing on each surface (module docstring). The per-yaw point work is
    shared by all surfaces and template sets; opposite yaws are mirrored as in
    :func:`~cog_ros.core.cog.hypotheses.window_grids`. Order: yaw, surface, template set, size."""
    if not surfaces:
        return
    for i, opposite in opposite_yaws(hypothesis_params.num_yaws):
        yield from yaw_support_grids(
            scene, templates, surfaces, i, opposite, params=params,
            hypothesis_params=hypothesis_params,
        )  # fmt: skip


def yaw_support_grids(
    scene: SceneFeatures,
    templates: Sequence[SizeTemplates],
    surfaces: Sequence[SupportSurface],
    yaw_index: int,
    opposite: int | None,
    *,
    params: CogParams,
    hypothesis_params: HypothesisParams,
) -> Iterator[tuple[int, float, WindowGrid]]:
    """The part of :func:`support_window_grids` of one binned yaw (and its mirrored opposite),
    so that yaws can be scored in parallel."""
    yaws = hypothesis_params.yaws_rad()
    points = yaw_points(scene, float(yaws[yaw_index]))
    for surface in surfaces:
        for t, sizes in enumerate(templates):
            for k, size in enumerate(sizes.sizes_m):
                grid = window_grid(
                    scene,
                    float(yaws[yaw_index]),
                    size,
                    surface.z_m,
                    template=k,
                    params=params,
                    hypothesis_params=hypothesis_params,
                    points=points,
                    footprint=surface.box,
                )
                yield t, surface.z_m, grid
                if opposite is not None:
                    yield t, surface.z_m, mirrored_grid(grid, float(yaws[opposite]))


def placed_window_grids(
    scene: SceneFeatures,
    templates: SizeTemplates,
    floor_z_m: float,
    *,
    supports: Sequence[Cuboid] = (),
    params: CogParams = CogParams(),
    hypothesis_params: HypothesisParams = HypothesisParams(),
) -> Iterator[tuple[float, WindowGrid]]:
    """``(base height, grid)`` of every window of one category where its placement puts them:
    on the floor (``floor_z_m``; ``supports`` ignored) or on the support surfaces of
    ``supports``."""
    if hypothesis_params.placement == 'floor':
        for grid in window_grids(
            scene, templates, floor_z_m, params=params, hypothesis_params=hypothesis_params
        ):
            yield floor_z_m, grid
        return
    surfaces = support_surfaces(scene, supports, hypothesis_params=hypothesis_params)
    for _, z, grid in support_window_grids(
        scene, [templates], surfaces, params=params, hypothesis_params=hypothesis_params
    ):
        yield z, grid
