"""Fast path for sliding windows: one cell volume per (yaw, cell size), windows are slices.

For hypotheses of one yaw whose cells lie on a common grid (same cell size, starts on the
grid), every cell feature (density, normal histogram, normalised COG) depends on the cell alone,
not on the window: bins depend only on the yaw, the silhouette area only on the cell's 3D
position, and the COG normalisation is per cell. So the whole scene is binned once into a
``(X, Y, Z, 35)`` volume and a window's descriptor is the block ``V[i:i+n, j:j+n, k:k+n]``
plus its view-to-camera RBFs and bias (thesis Sec. 3.2.2 sliding windows; DPM-style).
:func:`window_features` equals :func:`cog_ros.core.cog.descriptor.cuboid_features` on
:meth:`CellVolume.window_cuboids` up to float rounding at cell boundaries.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cog_ros.core.cog.binning import YawBins, grid_cell_areas, yaw_axes, yaw_bins
from cog_ros.core.cog.descriptor import finish_descriptors
from cog_ros.core.cog.fused import accumulate_cells, finish_cells
from cog_ros.core.cog.params import CELL_CHANNELS, CogParams
from cog_ros.core.cog.scene_features import SceneFeatures, check_scene_params
from cog_ros.core.errors import InputError, check_shape
from cog_ros.core.scene3d import Cuboid


@dataclass(frozen=True, slots=True, eq=False)
class CellVolume:
    """Finished per-cell features of a yaw-frame grid (frames: :mod:`cog_ros.core.cog.binning`).

    Attributes:
        yaw_rad: yaw of every window.
        cell_m: (3,) cell size along heading, side, z.
        origin_q: (3,) yaw-frame coordinates of the lower corner of cell (0, 0, 0).
        cells: (X, Y, Z, 35) float32 cell blocks (layout: :mod:`cog_ros.core.cog.params`).
        counts: (X, Y, Z) float64 points binned in each cell (not weighted by subsampling).
    """

    yaw_rad: float
    cell_m: np.ndarray
    origin_q: np.ndarray
    cells: np.ndarray
    counts: np.ndarray

    @property
    def shape(self) -> tuple[int, int, int]:
        x, y, z, _ = self.cells.shape
        return x, y, z

    def window_starts(self, cells: int | tuple[int, int, int], *, stride: int = 1) -> np.ndarray:
        """(M, 3) int64 first cells of every window of ``cells`` (n: n³; or (h, n, n)) cells
        that fits, at ``stride``."""
        if stride < 1:
            raise InputError(f'stride: expected >= 1, got {stride}')
        ranges = [np.arange(0, s - c + 1, stride) for s, c in zip(self.shape, _shape(cells))]
        grid = np.meshgrid(*ranges, indexing='ij')
        return np.stack([g.ravel() for g in grid], axis=1).astype(np.int64)

    def window_centers(self, starts: np.ndarray, cells: int | tuple[int, int, int]) -> np.ndarray:
        """(M, 3) upright-frame centres of the windows of ``cells`` starting at ``starts``."""
        half = np.array(_shape(cells), np.float64) / 2
        q = self.origin_q + (np.asarray(starts, np.float64) + half) * self.cell_m
        return q @ yaw_axes(self.yaw_rad)

    def window_cuboids(
        self, starts: np.ndarray, cells: int | tuple[int, int, int], category: str = ''
    ) -> list[Cuboid]:
        """The windows as cuboids (size = cells · cell_m, this volume's yaw)."""
        size = np.array(_shape(cells), np.float64) * self.cell_m
        return [
            Cuboid(category, center, size, self.yaw_rad)
            for center in self.window_centers(starts, cells)
        ]


def _shape(cells: int | tuple[int, int, int]) -> tuple[int, int, int]:
    return (cells, cells, cells) if isinstance(cells, int) else tuple(cells)


def accumulate_cell_volume(
    scene: SceneFeatures,
    yaw_rad: float,
    cell_m: np.ndarray,
    *,
    params: CogParams = CogParams(),
    origin_q: np.ndarray | None = None,
    shape: tuple[int, int, int] | None = None,
    bins: YawBins | None = None,
) -> CellVolume:
    """Bin the whole scene into yaw-frame cells of size ``cell_m`` (3,) (heading, side, z).

    By default the grid starts at the points' minimum rounded down to a multiple of ``cell_m``
    and covers every point; pass ``origin_q`` (3,) and ``shape`` to fix it (e.g. to put a cell
    boundary at the floor). Points outside the grid are ignored. Memory: 35 float32 per cell.
    ``bins``: ``yaw_bins(scene, yaw_rad)`` when the caller already has it (it depends on the yaw
    only, so the volumes of all cell sizes of one yaw can share it); None: computed here.
    """
    if not isinstance(scene, SceneFeatures):
        raise InputError(f'scene: expected SceneFeatures, got {type(scene).__name__}')
    check_scene_params(scene, params)
    cell = np.asarray(cell_m, dtype=np.float64).reshape(-1)
    if cell.shape != (3,) or not np.all(np.isfinite(cell) & (cell > 0)):
        raise InputError(f'cell_m: expected 3 positive sizes, got {cell_m!r}')
    if not math.isfinite(yaw_rad):
        raise InputError(f'yaw_rad: expected a finite angle, got {yaw_rad}')
    if bins is None:
        bins = yaw_bins(scene, float(yaw_rad))
    elif bins.yaw_rad != float(yaw_rad) or bins.points_q.shape[1] != scene.num_points:
        raise InputError(
            f'bins: expected the bins of all {scene.num_points} points at yaw {yaw_rad}, got '
            f'{bins.points_q.shape[1]} points at yaw {bins.yaw_rad}'
        )
    q = bins.points_q
    if origin_q is None:
        lower = q.min(axis=1) if q.shape[1] else np.zeros(3)
        origin = np.floor(lower / cell) * cell
    else:
        origin = np.asarray(origin_q, dtype=np.float64).reshape(-1)
        check_shape('origin_q', origin, (3,))
    if shape is None:
        upper = np.floor((q.max(axis=1) - origin) / cell) if q.shape[1] else np.zeros(3)
        shape = tuple(int(u) + 1 for u in upper)
    if len(shape) != 3 or min(shape) < 1:
        raise InputError(f'shape: expected 3 positive cell counts, got {shape}')
    nx, ny, nz = (int(s) for s in shape)
    counts, normals, cog = accumulate_cells(
        q, bins.normal_bin, bins.cog_low, bins.cog_weight_low, bins.cog_weight_high, origin, cell,
        nx, ny, nz,
    )  # fmt: skip
    area = grid_cell_areas(
        origin[None],
        cell[None],
        (nx, ny, nz),
        np.array([float(yaw_rad)]),
        scene.camera,
        scene.r_upright_optical,
        params=params,
    )[0]
    cells = finish_cells(
        counts,
        normals,
        cog,
        area,
        float(scene.point_weight),
        float(params.min_cell_area_px),
        float(params.cog_eps),
    )
    for array in (cell, origin, cells, counts):
        array.setflags(write=False)
    return CellVolume(float(yaw_rad), cell, origin, cells, counts)


def window_features(
    volume: CellVolume, starts: np.ndarray, *, params: CogParams = CogParams()
) -> np.ndarray:
    """(M, D) float32 descriptors of the windows of ``params.cell_shape`` cells starting at the
    (M, 3) integer cells ``starts`` (same layout as ``cuboid_features``; the scene-layout RBFs
    of ``params.layout_rbf`` are 0 here: :meth:`WindowGrid.features` fills them)."""
    shape = params.cell_shape
    starts = np.asarray(starts)
    check_shape('starts', starts, (None, 3))
    if not np.issubdtype(starts.dtype, np.integer):
        raise InputError(f'starts: expected integer cell indices, got dtype {starts.dtype.name}')
    limit = np.array(volume.shape) - np.array(shape)
    bad = np.flatnonzero(np.any((starts < 0) | (starts > limit), axis=1))
    if len(bad):
        raise InputError(
            f'starts: expected 0 <= start <= {limit.tolist()} (volume {volume.shape}, '
            f'{shape} cells per window), got {starts[bad[0]].tolist()} at row {bad[0]}'
        )
    i = (starts[:, 0, None] + np.arange(shape[0]))[:, :, None, None]
    j = (starts[:, 1, None] + np.arange(shape[1]))[:, None, :, None]
    k = (starts[:, 2, None] + np.arange(shape[2]))[:, None, None, :]
    blocks = volume.cells[i, j, k].reshape(len(starts), params.cells, CELL_CHANNELS)
    centers = volume.window_centers(starts, shape)
    yaws = np.full(len(starts), volume.yaw_rad)
    return finish_descriptors(blocks, centers, yaws, params=params)
