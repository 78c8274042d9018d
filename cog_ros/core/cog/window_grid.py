"""The windows of one (yaw, size) cell volume and their scores (thesis Sec. 3.2.2).

A :class:`WindowGrid` scores all its windows at once: with the z start fixed, the score of the
window at cell (i, j) is ``sum_{a,b} T[i+a, j+b, a, b]`` with ``T = V.reshape(X*Y, n*35) @ W``
(``W`` the cell part of ``w`` arranged per (a, b)), plus the view and bias terms — the same
number as ``window_features(...) @ w`` without building any (M, D) descriptor.

A yaw + π needs no binning of its own: :func:`mirrored_grid` reads its windows from the cells
of the opposite yaw.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cog_ros.core.cog.cell_volume import CellVolume, window_features
from cog_ros.core.cog.fused import window_sums
from cog_ros.core.cog.layout_features import mirrored_extras
from cog_ros.core.cog.params import CELL_CHANNELS, OPPOSITE_YAW_CHANNELS, CogParams
from cog_ros.core.errors import InputError
from cog_ros.core.scene3d import Cuboid


@dataclass(frozen=True, slots=True, eq=False)
class WindowGrid:
    """The kept windows of one (yaw, size template) cell volume.

    Attributes:
        volume: cell volume with exactly ``n`` cells in z (z start 0 = the floor); for a
            ``mirrored`` grid the volume of the opposite yaw (``yaw_rad - π``).
        template: index into the templates' sizes.
        size_m: (3,) window size.
        starts: (M, 3) int64 first cells of the kept windows (z = 0), in this grid's own yaw
            frame (for a mirrored grid: of ``volume`` turned by π, see :func:`mirrored_grid`).
        centers_m: (M, 3) upright-frame window centres.
        view: (M, ``params.extras_dim``) float32 view-to-camera RBFs of the windows, then
            their scene-layout RBFs (``CogParams.layout_rbf``).
        points: (M,) weighted point counts of the windows.
        yaw_rad: the windows' yaw.
        mirrored: the windows are those of ``volume`` seen from the opposite heading.
    """

    volume: CellVolume
    template: int
    size_m: np.ndarray
    starts: np.ndarray
    centers_m: np.ndarray
    view: np.ndarray
    points: np.ndarray
    yaw_rad: float
    mirrored: bool = False

    def __len__(self) -> int:
        return len(self.starts)

    def _volume_starts(self) -> np.ndarray:
        """(M, 2) the windows' first cells in ``volume``'s own indexing."""
        if not self.mirrored:
            return self.starts[:, :2]
        return np.array(self.volume.shape[:2]) - self.window_cells[:2] - self.starts[:, :2]

    @property
    def window_cells(self) -> np.ndarray:
        """(3,) cells of one window along (heading, side, z), from the window size."""
        return np.rint(self.size_m / self.volume.cell_m).astype(np.int64)

    def scores(self, w: np.ndarray, *, params: CogParams) -> np.ndarray:
        """(M,) float64 ``w · φ`` of every kept window."""
        if len(self.starts) == 0:
            return np.zeros(0)
        h, n, nz_window = params.cell_shape
        split = params.cells * CELL_CHANNELS
        nx, ny, nz = self.volume.shape
        assert nz == nz_window and tuple(self.window_cells) == params.cell_shape
        w_cells = np.asarray(w[:split], np.float32).reshape(h, n, nz, CELL_CHANNELS)
        if self.mirrored:  # the mirrored window's cell (a, b) is the volume's (h-1-a, n-1-b)
            w_cells = w_cells[::-1, ::-1][..., OPPOSITE_YAW_CHANNELS[params.orientation_bins]]
        w_cells = w_cells.reshape(h * n, nz * CELL_CHANNELS)
        table = (self.volume.cells.reshape(nx * ny, nz * CELL_CHANNELS) @ w_cells.T).reshape(
            nx, ny, h, n
        )
        full = window_sums(table, nx - h + 1, ny - n + 1)
        view_bias = self.view.astype(np.float64) @ w[split:-1] + w[-1]
        at = self._volume_starts()
        return full[at[:, 0], at[:, 1]] + view_bias

    def features(self, index: np.ndarray, *, params: CogParams) -> np.ndarray:
        """(m, D) float32 descriptors of the kept windows ``index``."""
        index = np.asarray(index)
        split = params.cells * CELL_CHANNELS
        if not self.mirrored:
            out = window_features(self.volume, self.starts[index], params=params)
        else:
            at = np.column_stack([self._volume_starts()[index], self.starts[index, 2]])
            out = window_features(self.volume, at, params=params)
            cells = out[:, :split].reshape(len(at), *params.cell_shape, CELL_CHANNELS)
            opposite = OPPOSITE_YAW_CHANNELS[params.orientation_bins]
            out[:, :split] = cells[:, ::-1, ::-1][..., opposite].reshape(len(at), split)
        out[:, split:-1] = self.view[index]
        return out

    def cuboids(self, index: np.ndarray, category: str = '') -> list[Cuboid]:
        """The kept windows ``index`` as cuboids."""
        return [
            Cuboid(category, self.centers_m[i], self.size_m, self.yaw_rad)
            for i in np.asarray(index).reshape(-1)
        ]


def mirrored_grid(grid: WindowGrid, yaw_rad: float) -> WindowGrid:
    """The windows of the opposite yaw (``yaw_rad`` = ``grid.yaw_rad`` + π, passed exactly)
    read from ``grid``'s cells, without binning again.

    Turning the yaw frame by π negates the heading and side axes: the same physical cells,
    indexed from the other end, with each cell's channels permuted
    (:data:`~cog_ros.core.cog.params.OPPOSITE_YAW_CHANNELS`), the same silhouette areas and
    counts, and the view-to-camera input negated (the RBF centres are symmetric, so the RBF
    vector reverses; the scene-layout RBFs stay). So this equals
    :func:`~cog_ros.core.cog.hypotheses.window_grid` at ``yaw_rad`` up to float rounding at
    cell and bin boundaries, in the same window order.
    """
    if grid.mirrored:
        raise InputError('grid: expected a grid binned at its own yaw, got a mirrored one')
    if abs(math.remainder(yaw_rad - grid.yaw_rad - math.pi, 2 * math.pi)) > 1e-9:
        raise InputError(f'yaw_rad: expected the opposite of {grid.yaw_rad} (+ pi), got {yaw_rad}')
    nx, ny, _ = grid.volume.shape
    h, n, _ = grid.window_cells
    back = grid.starts[::-1]
    starts = np.column_stack([nx - h - back[:, 0], ny - n - back[:, 1], back[:, 2]])
    view = np.ascontiguousarray(mirrored_extras(grid.view))
    centers = np.ascontiguousarray(grid.centers_m[::-1])
    points = np.ascontiguousarray(grid.points[::-1])
    for array in (starts, view, centers, points):
        array.setflags(write=False)
    return WindowGrid(
        grid.volume, grid.template, grid.size_m, starts, centers, view, points,
        float(yaw_rad), mirrored=True,
    )  # fmt: skip


def opposite_yaws(num_yaws: int) -> list[tuple[int, int | None]]:
    """Yaw indices binned at their own yaw, each with the index of its opposite (+ π) whose
    windows are mirrored from it, or None (odd ``num_yaws``: every yaw binned)."""
    if num_yaws % 2:
        return [(i, None) for i in range(num_yaws)]
    half = num_yaws // 2
    return [(i, i + half) for i in range(half)]
