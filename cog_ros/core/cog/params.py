"""Tunables and the descriptor layout of the COG cuboid features (thesis Sec. 3.2.1, 3.3.1).

Descriptor layout for the ``cell_shape`` ``(h, n, n)`` (``n = cells_per_axis``, ``h`` =
``heading_cells`` or ``n``; D = h · n² · 35 + 11 + 1; 7572 for 6×6×6):

* ``[0, h · n² · 35)``: one 35-value block per cell. Cells are ordered C-style over
  (heading index, side index, z index), z fastest; index 0 is the -heading / -side / bottom end.
  Within a block (``CELL_CHANNELS``):

  - ``0``: point density ``N_cell / A_cell`` (``A_cell`` = image area of the cell's silhouette in
    px²; ``N_cell`` counts points scaled back to the full cloud when it was subsampled), about the
    fraction of the silhouette covered by valid depth, so it does not fall with distance.
  - ``1..25``: the same density split by surface-normal orientation in the cuboid frame (bins in
    :mod:`cog_ros.core.cog.binning`); the 25 values sum to the density.
  - ``26..34``: COG, 9 orientation bins, magnitude-weighted, then ``phi / sqrt(|phi|² + eps)``.
    With ``orientation_bins='image'`` (the Geom+HOG ablation) the same channels hold a HOG-style
    histogram: the gradient's unsigned image angle in fixed 2D bins of 20°, not corrected for
    the cuboid's 3D pose (thesis §3.4.1, "HOG versus COG").

* next 11: view-to-camera RBFs ``exp(-(x - mu)² / (2 sigma²))``, mu = -1, -0.8, ..., 1, where
  ``x = heading · (camera -> cuboid centre ray)`` in the floor plane (x = -1 when the cuboid's
  heading points at the camera).
* with ``layout_rbf`` only, next 17: the scene-layout feature of thesis §3.3.1
  (:mod:`cog_ros.core.cog.layout_features`): 11 RBFs of the distance from the cuboid centre to
  the nearest wall of the room box estimated from the frame's points (centres 0, 0.5, ..., 5
  m, σ 0.5 m), then 6 RBFs of ``|cos|`` of the angle between the cuboid heading and that wall
  (centres 0, 0.2, ..., 1, σ 0.5); all 0 when the frame has no room estimate.
* last: bias 1.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import MappingProxyType

import numpy as np

from cog_ros.core.config import param
from cog_ros.core.errors import InputError

NORMAL_BINS = 25
COG_BINS = 9
CELL_CHANNELS = 1 + NORMAL_BINS + COG_BINS
DENSITY_CHANNEL = 0
NORMAL_CHANNELS = slice(1, 1 + NORMAL_BINS)
COG_CHANNELS = slice(1 + NORMAL_BINS, CELL_CHANNELS)
VIEW_RBF_CENTERS = np.round(np.linspace(-1.0, 1.0, 11), 10)
LAYOUT_DISTANCE_CENTERS_M = np.round(np.arange(11) * 0.5, 10)
LAYOUT_COSINE_CENTERS = np.round(np.linspace(0.0, 1.0, 6), 10)
LAYOUT_RBF_DIM = len(LAYOUT_DISTANCE_CENTERS_M) + len(LAYOUT_COSINE_CENTERS)
NORMAL_METHODS = ('knn', 'organized')
FEATURE_SETS = ('geom+cog', 'geom', 'geom+hog', 'cog')
ORIENTATION_BINS = ('cog', 'image')


def _opposite_yaw_channels(orientation_bins: str) -> np.ndarray:
    """(35,) source channel of each cell channel when the yaw turns by π (heading and side
    axes negated): normal azimuth sectors shift by 4 of 8 (up/down unchanged), COG angle α
    becomes π - α (bin b -> (9 - b) mod 9), image-angle (HOG) bins do not depend on the yaw,
    density unchanged. An involution."""
    normal = [0] + [1 + 8 * (k // 8) + (k % 8 + 4) % 8 for k in range(NORMAL_BINS - 1)]
    flip = orientation_bins == 'cog'
    cog = [1 + NORMAL_BINS + ((COG_BINS - b) % COG_BINS if flip else b) for b in range(COG_BINS)]
    return np.array([DENSITY_CHANNEL, *(1 + np.array(normal)), *cog], np.int64)


OPPOSITE_YAW_CHANNELS = MappingProxyType(
    {bins: _opposite_yaw_channels(bins) for bins in ORIENTATION_BINS}
)


@dataclass(frozen=True, slots=True)
class CogParams:
    """Per-image (``prepare_scene``) and per-hypothesis (``cuboid_features``) tunables."""

    cells_per_axis: int = param(6, 'cells per cuboid axis (6 in CVPR16, 5 later)', (1, 32))
    heading_cells: int = param(
        0,
        'cells along the heading axis, 0: cells_per_axis (thesis: 1 for monitors and TVs, '
        'whose heading axis is their thin depth: 3x1x3)',
        (0, 32),
    )
    normal_method: str = param(
        'knn', "'knn': plane fit to k nearest 3D neighbours; 'organized': to a pixel window"
    )
    normal_neighbors: int = param(15, 'k of the knn plane fit (thesis: 15)', (3, 200))
    normal_window_px: int = param(5, 'odd window side of the organized plane fit', (3, 31))
    max_points: int = param(
        60_000,
        'valid points are subsampled (rng) to at most this many: the per-frame cost is linear '
        'in it (60k: about 4x faster than 250k, AP within noise on held-out synthetic beds)',
        (100, 100_000_000),
    )
    cog_eps: float = param(
        1e-2, 'eps of phi / sqrt(|phi|^2 + eps); gradients in intensity/255 units', (1e-12, 1e6)
    )
    view_rbf_sigma: float = param(0.5, 'bandwidth of the view-to-camera RBFs', (1e-3, 10))
    near_clip_m: float = param(
        0.05, 'cell corners nearer than this (optical z) are clamped to it', (1e-4, 10)
    )
    min_cell_area_px: float = param(
        1.0, 'silhouette areas are floored to this before dividing', (1e-6, 1e6)
    )
    index_cell_m: float = param(0.1, 'bucket side of the upright point index', (0.01, 10))
    orientation_bins: str = param(
        'cog',
        "'cog': 3D orientation bins corrected for perspective (the detector); 'image': fixed "
        '2D image-angle bins, HOG-style (the Geom+HOG ablation of thesis Table 3.1)',
    )
    layout_rbf: bool = param(
        False,
        'add the scene-layout RBFs (distance and angle to the nearest wall of the room box '
        'estimated from the points, thesis 3.3.1) to the descriptor',
    )

    def __post_init__(self) -> None:
        if self.orientation_bins not in ORIENTATION_BINS:
            raise InputError(
                f'orientation_bins: expected one of {ORIENTATION_BINS}, '
                f'got {self.orientation_bins!r}'
            )
        if self.normal_method not in NORMAL_METHODS:
            raise InputError(
                f'normal_method: expected one of {NORMAL_METHODS}, got {self.normal_method!r}'
            )
        if self.normal_window_px % 2 != 1:
            raise InputError(
                f'normal_window_px: expected an odd number, got {self.normal_window_px}'
            )
        if not 1 <= self.cells_per_axis <= 32:
            raise InputError(f'cells_per_axis: expected 1..32, got {self.cells_per_axis}')
        if not 0 <= self.heading_cells <= 32:
            raise InputError(f'heading_cells: expected 0..32, got {self.heading_cells}')

    @property
    def cell_shape(self) -> tuple[int, int, int]:
        """Cells of a cuboid along (heading, side, z)."""
        n = self.cells_per_axis
        return (self.heading_cells or n, n, n)

    @property
    def cells(self) -> int:
        h, n, _ = self.cell_shape
        return h * n * n

    @property
    def extras_dim(self) -> int:
        """Per-window entries between the cells and the bias: view (and layout) RBFs."""
        return len(VIEW_RBF_CENTERS) + (LAYOUT_RBF_DIM if self.layout_rbf else 0)

    @property
    def descriptor_dim(self) -> int:
        return self.cells * CELL_CHANNELS + self.extras_dim + 1


# The CogParams that change a prepared scene (``prepare_scene``); the rest only change how
# hypotheses are described, so models that differ only there share one prepared scene.
SCENE_FIELDS = (
    'normal_method',
    'normal_neighbors',
    'normal_window_px',
    'max_points',
    'index_cell_m',
    'orientation_bins',
)


def scene_key(params: CogParams) -> tuple[tuple[str, object], ...]:
    """The ``SCENE_FIELDS`` of ``params`` as (name, value) pairs (hashable, JSON-able)."""
    return tuple((name, getattr(params, name)) for name in SCENE_FIELDS)


def check_feature_set(feature_set: str) -> None:
    """Raises InputError unless ``feature_set`` is one of :data:`FEATURE_SETS`."""
    if feature_set not in FEATURE_SETS:
        raise InputError(f'feature_set: expected one of {FEATURE_SETS}, got {feature_set!r}')


def feature_set_orientation_bins(feature_set: str) -> str:
    """The ``CogParams.orientation_bins`` a feature set is computed with: 'image' for
    ``'geom+hog'``, else 'cog' (``'geom'`` masks those channels, so any would do)."""
    check_feature_set(feature_set)
    return 'image' if feature_set == 'geom+hog' else 'cog'


def descriptor_mask(params: CogParams, feature_set: str) -> np.ndarray | None:
    """(D,) float32 0/1 mask of the descriptor entries ``feature_set`` keeps, None for all.

    ``'geom+cog'``: everything (the detector); ``'geom+hog'``: everything, with ``params``
    binning orientations in the image (:func:`feature_set_orientation_bins`); ``'geom'``: point
    density, normal bins, view-to-camera RBFs and bias, without the COG channels (the "Geom"
    row of thesis Table 3.1); ``'cog'``: every cell channel and the bias, without the
    view-to-camera (and scene-layout) RBFs (the "COG" row of thesis Table 3.3, before
    "+view"). A model trained on masked descriptors has zero weights on the masked entries, so
    detection needs no mask.

    Raises:
        InputError: ``params.orientation_bins`` is not the one ``feature_set`` needs.
    """
    expected = feature_set_orientation_bins(feature_set)
    if feature_set != 'geom' and params.orientation_bins != expected:
        raise InputError(
            f'feature_set {feature_set!r} needs orientation_bins {expected!r}, '
            f'got {params.orientation_bins!r}'
        )
    if feature_set in ('geom+cog', 'geom+hog'):
        return None
    mask = np.ones(params.descriptor_dim, np.float32)
    split = params.cells * CELL_CHANNELS
    if feature_set == 'cog':
        mask[split:-1] = 0.0
        return mask
    mask[:split].reshape(params.cells, CELL_CHANNELS)[:, COG_CHANNELS] = 0.0
    return mask
