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
# The room-wide search (no support reasoning): surfaces from 0.1 m above the floor, at most 8.
ROOM_MIN_SURFACE_HEIGHT_M = 0.1
ROOM_MAX_SURFACES = 8
ROOM_SURFACE_CATEGORY = 'room'  # the box category of room_surfaces' surfaces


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
    box, the most populated first within a box."""
    points = scene.points_m[scene.normal_band == 0]
    out: list[SupportSurface] = []
    for box in boxes:
        bottom = float(box.center_m[2] - box.size_m[2] / 2)
        low = bottom + SUPPORT_LOW_FRACTION * float(box.size_m[2])
        high = bottom + float(box.size_m[2]) + SUPPORT_ABOVE_M
        out += _surfaces_over(
            scene, points, box, low, high, hypothesis_params.max_supports_per_box,
            hypothesis_params=hypothesis_params,
        )  # fmt: skip
    return out


def room_surfaces(
    scene: SceneFeatures,
    floor_z_m: float,
    *,
    hypothesis_params: HypothesisParams = HypothesisParams(),
    min_height_m: float = ROOM_MIN_SURFACE_HEIGHT_M,
    max_surfaces: int = ROOM_MAX_SURFACES,
) -> list[SupportSurface]:
    """The horizontal surfaces of the whole frame, without support reasoning (the baseline of
    thesis Table 3.3's first rows, ``DetectionParams.small_object_search`` 'room'): the same
    peaks of up-facing point heights as :func:`support_surfaces`, from ``min_height_m`` above
    ``floor_z_m`` to the highest point, over the axis-aligned floor rectangle of all points
    (a box of category :data:`ROOM_SURFACE_CATEGORY`), the ``max_surfaces`` most populated."""
    if scene.num_points == 0:
        return []
    margin = 0.01  # every point over the rectangle, despite rounding at its edges
    lo_xy = scene.points_m[:, :2].min(0) - margin
    hi_xy = scene.points_m[:, :2].max(0) + margin
    top = float(scene.points_m[:, 2].max())
    low = floor_z_m + min_height_m
    if top + SUPPORT_ABOVE_M <= low:
        return []
    center = [*((lo_xy + hi_xy) / 2), (floor_z_m + top) / 2]
    size = [*(hi_xy - lo_xy), max(top - floor_z_m, 1e-3)]
    room = Cuboid(ROOM_SURFACE_CATEGORY, center, size, 0.0)
    points = scene.points_m[scene.normal_band == 0]
    return _surfaces_over(
        scene, points, room, low, top + SUPPORT_ABOVE_M, max_surfaces,
        hypothesis_params=hypothesis_params,
    )  # fmt: skip


def _surfaces_over(
    scene: SceneFeatures,
    up_points_m: np.ndarray,
    box: Cuboid,
    low: float,
    high: float,
    limit: int,
    *,
    hypothesis_params: HypothesisParams,
) -> list[SupportSurface]:
    """The at most ``limit`` most populated local maxima of the heights in [low, high) of the
    up-facing points over ``box``'s floor rectangle (module docstring), most populated first."""
    near = up_points_m[(up_points_m[:, 2] >= low) & (up_points_m[:, 2] < high)]
    heights = near[inside_footprint(box, near[:, :2]), 2]
    if not len(heights):
        return []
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
    out: list[SupportSurface] = []
    for b in peaks:
        z = float(heights[which == b].mean())
        if all(abs(z - other) >= SUPPORT_MIN_GAP_M for other in chosen):
            chosen.append(z)
            out.append(SupportSurface(z, box, float(counts[b])))
        if len(chosen) == limit:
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
