"""The ground plane in disparity space: no surface is seen below it (cascade stage 2).

A plane n·X = h in the left camera's frame is, in disparity space, exactly linear in the pixel:
with X = Z·((x − cx)/f, (y − cy)/f, 1) and d = f·B/Z,

    d_ground(x, y) = (B/h)·(n_x·(x − cx) + n_y·(y − cy) + n_z·f) = a·x + b·y + c.

Where the ray through a pixel hits the ground (d_ground > 0), whatever the pixel shows lies on
or in front of the ground along that ray, so its disparity is at least d_ground. Holes are
filled by the KITTI devkit's background interpolation (the farther of the two row neighbours),
then every disparity is raised to the plane: a hole below the horizon whose row neighbours are
far background is ground, not the building behind it, and an estimate below the plane is a
wrong match (saturated or textureless road, sidewalk, grass). Measured on the three real KITTI
frames with ground truth (SGBM alone): raising estimates to the plane beats removing them and
interpolating (D1-all 6.24 vs 6.50 %; devkit interpolation alone 7.47 %).

The plane is fitted by RANSAC to the lower rows' disparities; a plane that does not fall away
towards the horizon (b <= 0), rolls past 45° or explains too few pixels is not a ground, and
then nothing changes. The ground stays put in disparity space while the camera moves over it
(same height and attitude); raising the second-frame disparities to it as well changed
nothing measurable on the KITTI dev frames (D2-all 8.29 vs 8.21 %, SF-all 9.43 vs 9.46 %), so
only the first frame's are.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cog_ros.core.config import param
from cog_ros.core.errors import check_shape
from cog_ros.core.metrics.interpolate import interpolate_background_disparity

_SAMPLE_POINTS = 6000
_MAX_REFINEMENTS = 10


@dataclass(frozen=True, slots=True)
class GroundParams:
    """Fitting the ground plane and the disparity floor it sets."""

    enabled: bool = param(True, 'fit the ground plane and use it as a floor for disparities')
    lower_rows_fraction: float = param(
        0.5, 'fit on the lowest this fraction of image rows', (0.05, 1.0)
    )
    ransac_iterations: int = param(500, 'RANSAC plane hypotheses', (1, 100000))
    inlier_px: float = param(1.0, 'a disparity this close to the plane supports it', (0.01, 100.0))
    min_inlier_fraction: float = param(
        0.2, 'the plane must explain this fraction of the fitted disparities', (0.0, 1.0)
    )
    floor_margin_px: float = param(
        1.0, 'filled holes and estimates are raised to the plane minus this', (0.0, 1000.0)
    )
    shadow_px: float = param(
        1.0,
        'a moving pixel this close to the plane is road under a moving shadow and keeps the '
        "camera's rigid flow; 0 off",
        (0.0, 100.0),
    )


@dataclass(frozen=True, slots=True)
class GroundPlane:
    """d = a·x + b·y + c in pixels; ``inlier_fraction`` of the fitted disparities it explains."""

    a: float
    b: float
    c: float
    inlier_fraction: float

    def disparity(self, shape: tuple[int, int]) -> np.ndarray:
        """(H, W) float32 ground disparity (<= 0 above the horizon)."""
        h, w = shape
        ys, xs = np.mgrid[0:h, 0:w]
        return (self.a * xs + self.b * ys + self.c).astype(np.float32)


def fit_ground_plane(
    disparity: np.ndarray, *, params: GroundParams = GroundParams(), rng: np.random.Generator
) -> GroundPlane | None:
    """The dominant plane of the lower rows' disparities if it can be the ground, else None."""
    check_shape('disparity', disparity, (None, None))
    h, _ = disparity.shape
    first_row = round((1.0 - params.lower_rows_fraction) * h)
    with np.errstate(invalid='ignore'):
        ys, xs = np.nonzero(np.isfinite(disparity[first_row:]) & (disparity[first_row:] > 0))
    if len(ys) < 3:
        return None
    ys = ys + first_row
    points = np.stack([xs, ys, np.ones_like(xs)], axis=1).astype(np.float64)
    values = disparity[ys, xs].astype(np.float64)
    sample = rng.choice(len(values), min(_SAMPLE_POINTS, len(values)), replace=False)
    coefficients = _ransac(points[sample], values[sample], params, rng)
    if coefficients is None:
        return None
    # Least squares on the inliers among all points until they stop changing: the plane then
    # hardly depends on the RANSAC draw (over 20 seeds on KITTI 000002, mid-image: 1.3 px of
    # spread with 200 draws and 2 rounds, 0.13 px with 500 draws refined to convergence).
    # Stopping when under 0.1 % of the points change sides saves the last few rounds, in which
    # float noise flips a handful of borderline points back and forth.
    inliers = np.zeros(len(values), dtype=bool)
    for _ in range(_MAX_REFINEMENTS):
        support = np.abs(points @ coefficients - values) < params.inlier_px
        if support.sum() < 3:
            return None
        if np.count_nonzero(support != inliers) <= 1e-3 * len(values):
            break
        inliers = support
        chosen = points[inliers]
        coefficients = np.linalg.solve(chosen.T @ chosen, chosen.T @ values[inliers])
    a, b, c = (float(v) for v in coefficients)
    fraction = float((np.abs(points @ coefficients - values) < params.inlier_px).mean())
    if b <= 0 or abs(a) > b or fraction < params.min_inlier_fraction:
        return None
    return GroundPlane(a, b, c, fraction)


def _ransac(
    points: np.ndarray, values: np.ndarray, params: GroundParams, rng: np.random.Generator
) -> np.ndarray | None:
    """Coefficients of the plane with most inliers among ``params.ransac_iterations`` triples
    (hypotheses that rise towards the horizon are skipped)."""
    triples = rng.integers(0, len(values), size=(params.ransac_iterations, 3))
    systems = points[triples]
    solvable = np.abs(np.linalg.det(systems)) > 1e-9
    if not solvable.any():
        return None
    planes = np.linalg.solve(systems[solvable], values[triples[solvable]][..., None])[..., 0]
    planes = planes[planes[:, 1] > 0]
    if len(planes) == 0:
        return None
    support = (np.abs(points @ planes.T - values[:, None]) < params.inlier_px).sum(axis=0)
    return planes[int(np.argmax(support))]


def fill_above_ground(
    disparity: np.ndarray, ground: np.ndarray | None, *, params: GroundParams = GroundParams()
) -> np.ndarray:
    """Dense disparity: holes filled by background interpolation, then everything (estimates
    too) raised to at least ``ground`` (the plane's (H, W) disparity) minus ``floor_margin_px``
    where the ray meets the ground. Without a ground (None) this is the devkit's interpolation
    alone. A new float32 array."""
    if ground is None:
        return interpolate_background_disparity(disparity)
    check_shape('ground', ground, disparity.shape)
    filled = interpolate_background_disparity(disparity)
    floor = ground - params.floor_margin_px
    with np.errstate(invalid='ignore'):
        raise_to_floor = (floor > 0) & ~(filled >= floor)  # NaN (unfillable) included
    filled[raise_to_floor] = floor[raise_to_floor]
    return filled


def on_ground(
    disparity: np.ndarray, ground: np.ndarray, *, params: GroundParams = GroundParams()
) -> np.ndarray:
    """(H, W) bool: pixels whose disparity lies within ``shadow_px`` of the ground plane's
    (``ground``, (H, W)); none when ``shadow_px`` is 0. Whatever moves there is flat on the
    road — a shadow or a reflection of something moving — not a moving object."""
    check_shape('ground', ground, disparity.shape)
    if params.shadow_px <= 0:
        return np.zeros(disparity.shape, dtype=bool)
    with np.errstate(invalid='ignore'):
        return (ground > 0) & (np.abs(disparity - ground) <= params.shadow_px)
