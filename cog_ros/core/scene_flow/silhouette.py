"""Recovery from a poor optical flow by the silhouette cost (thesis §4.3, Eq. 4.10).

An object's motion M is fitted to its optical flow (Eq. 4.5); where that flow is wrong, so is M.
The thesis then compares the shape the motion predicts with the object's own second-frame
mask: S(M) is the first-frame mask's points moved by M and projected into the second image,
S⁽²⁾ the second-frame segmentation (here the joint two-frame refinement's,
:mod:`joint_segmentation`), and on the second-frame box B (S⁽²⁾'s, grown by ``box_margin_px``)

    cost(M) = 1/|B| Σ_{i∈B} α S(M)_i C(S⁽²⁾)_i + (1 − α) C(S(M))_i S⁽²⁾_i,

with C(X) the chamfer map (each pixel's distance in px to the nearest pixel of X) and α = 0.5.
An object whose cost exceeds ``max_cost`` (thesis: 0.5) gets its motion refitted with the flow
term of Eq. 4.5 replaced by this cost, keeping the rotation prior ν Σ ρ(angle) (ρ Charbonnier):
the cost is piecewise constant in M (it is rasterized), so the fit is derivative-free — a
coarse Nelder-Mead simplex (``coarse_step_m`` / ``coarse_step_rad``), then a fine one from its
result. The refit motion is kept only when its cost is at most ``keep_ratio`` of the flow-fitted
motion's and it explains the object's appearance clearly better (mean truncated grey difference
between each pixel and where the motion puts it, ``min_photometric_gain`` below the flow fit's):
our second-frame masks come from a motion test and miss textureless parts, so a shape mismatch
alone is not evidence enough that the flow was wrong (on the synthetic road scenes every refit
the shape alone accepted broke a correct motion, Fl-fg 0.8 -> 21 % on one frame).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from scipy.optimize import minimize

from cog_ros.core.camera import StereoCamera
from cog_ros.core.config import param
from cog_ros.core.errors import check_shape
from cog_ros.core.scene_flow.ego_motion import EgoMotion, points_at, project_points
from cog_ros.core.scene_flow.masks import mask_box
from cog_ros.core.scene_flow.recovery import pixel_costs

_CLOSE = np.ones((3, 3), np.uint8)  # closes the gaps of a splatted, magnified mask
_ARENA_PX = 60  # the chamfer map of S(M) is computed this far around B


@dataclass(frozen=True, slots=True)
class SilhouetteParams:
    """The silhouette cost of Eq. 4.10 and the motion refit it triggers."""

    enabled: bool = param(True, 'refit the motions of objects whose silhouette cost is high')
    alpha: float = param(0.5, 'Eq. 4.10: weight of S(M) * C(S2) against C(S(M)) * S2', (0.0, 1.0))
    max_cost: float = param(
        0.5,
        'objects whose silhouette cost (px) exceeds this are refitted (thesis: 0.5)',
        (0.0, 1e3),
    )
    box_margin_px: int = param(10, "B: the second-frame mask's box grown by this", (0, 500))
    max_points: int = param(20000, 'first-frame points moved per evaluation', (100, 10**6))
    coarse_step_m: float = param(0.5, 'first simplex: translation steps', (1e-3, 10.0))
    coarse_step_rad: float = param(0.05, 'first simplex: rotation steps', (1e-4, 1.0))
    max_evaluations: int = param(300, 'cost evaluations per simplex', (10, 10**5))
    keep_ratio: float = param(
        0.5, 'the refit is kept when its cost is at most this times the flow fit', (0.0, 1.0)
    )
    rotation_prior: float = param(1.0, 'nu of the rotation prior nu * sum rho(angle)', (0.0, 1e3))
    min_photometric_gain: float = param(
        0.2,
        'the refit is kept when its mean grey difference is this fraction below the flow fit',
        (0.0, 1.0),
    )


@dataclass(frozen=True, slots=True, eq=False)
class SilhouetteFit:
    """The outcome for one object: the cost of its flow-fitted motion, of the refit (equal
    when none ran), and the motion to use (``refitted``: the refit was kept)."""

    cost_before: float
    cost_after: float
    r: np.ndarray
    t: np.ndarray
    refitted: bool


def chamfer_map(mask: np.ndarray) -> np.ndarray:
    """(H, W) distance in px from each pixel to the nearest pixel of ``mask`` (a large value
    everywhere when the mask is empty)."""
    if not mask.any():
        return np.full(mask.shape, float(sum(mask.shape)), np.float32)
    return cv2.distanceTransform((~mask).astype(np.uint8), cv2.DIST_L2, 5)


def project_mask(
    points: np.ndarray, r: np.ndarray, t: np.ndarray, stereo: StereoCamera
) -> np.ndarray:
    """S(M): the (H, W) bool second-image mask of the (N, 3) first-frame ``points`` moved by
    X' = r X + t (points behind the camera or outside the image drop out)."""
    camera = stereo.left
    h, w = camera.height_px, camera.width_px
    moved = points @ np.asarray(r).T + np.asarray(t).ravel()
    front = moved[:, 2] > 1e-6
    moved = moved[front]
    x = np.rint(camera.fx * moved[:, 0] / moved[:, 2] + camera.cx)
    y = np.rint(camera.fy * moved[:, 1] / moved[:, 2] + camera.cy)
    inside = (x >= 0) & (x < w) & (y >= 0) & (y < h)
    splat = np.zeros((h, w), np.uint8)
    splat[y[inside].astype(int), x[inside].astype(int)] = 1
    return cv2.morphologyEx(splat, cv2.MORPH_CLOSE, _CLOSE).astype(bool)


def silhouette_cost(
    moved: np.ndarray,
    second: np.ndarray,
    *,
    alpha: float,
    box_margin_px: int,
    second_chamfer: np.ndarray | None = None,
) -> float:
    """Eq. 4.10 for the (H, W) bool masks S(M) (``moved``) and S⁽²⁾ (``second``, non-empty);
    ``second_chamfer``: C(S⁽²⁾) when already computed."""
    check_shape('moved', moved, second.shape)
    rows, cols = mask_box(second, box_margin_px)
    if second_chamfer is None:
        second_chamfer = chamfer_map(second)
    h, w = second.shape
    arena_rows = slice(max(rows.start - _ARENA_PX, 0), min(rows.stop + _ARENA_PX, h))
    arena_cols = slice(max(cols.start - _ARENA_PX, 0), min(cols.stop + _ARENA_PX, w))
    moved_chamfer = chamfer_map(moved[arena_rows, arena_cols])
    inner = (
        slice(rows.start - arena_rows.start, rows.stop - arena_rows.start),
        slice(cols.start - arena_cols.start, cols.stop - arena_cols.start),
    )
    in_box = moved[rows, cols]
    first = float(second_chamfer[rows, cols][in_box].sum())
    other = float(moved_chamfer[inner][second[rows, cols]].sum())
    area = (rows.stop - rows.start) * (cols.stop - cols.start)
    return (alpha * first + (1.0 - alpha) * other) / area


def _charbonnier(x: np.ndarray) -> float:
    return float(np.sum(np.sqrt(1.0 + x * x) - 1.0))


def fit_to_silhouette(
    mask: np.ndarray,
    filled_disparity: np.ndarray,
    second: np.ndarray,
    r: np.ndarray,
    t: np.ndarray,
    stereo: StereoCamera,
    *,
    greys: tuple[np.ndarray, np.ndarray],
    params: SilhouetteParams,
) -> SilhouetteFit:
    """The silhouette check and refit (module doc) of one object: its first-frame ``mask``, the
    filled first-frame disparity, its second-frame mask ``second``, its motion (r, t) and the
    two grey left images."""
    check_shape('second', second, mask.shape)
    ys, xs = np.nonzero(mask & np.isfinite(filled_disparity) & (filled_disparity > 0))
    if ys.size > params.max_points:
        step = int(np.ceil(ys.size / params.max_points))
        ys, xs = ys[::step], xs[::step]
    points = points_at(xs, ys, filled_disparity[ys, xs].astype(np.float64), stereo)
    r, t = np.asarray(r, np.float64), np.asarray(t, np.float64).ravel()
    if not second.any() or points.shape[0] == 0:
        return SilhouetteFit(0.0, 0.0, r, t, False)
    second_chamfer = chamfer_map(second)

    def cost_of(rotation: np.ndarray, translation: np.ndarray) -> float:
        moved = project_mask(points, rotation, translation, stereo)
        return silhouette_cost(
            moved, second, alpha=params.alpha, box_margin_px=params.box_margin_px,
            second_chamfer=second_chamfer,
        )  # fmt: skip

    before = cost_of(r, t)
    if not params.enabled or before <= params.max_cost:
        return SilhouetteFit(before, before, r, t, False)
    start_rvec = cv2.Rodrigues(r)[0].ravel()

    def objective(x: np.ndarray) -> float:
        rotation = cv2.Rodrigues(x[:3])[0]
        return cost_of(rotation, x[3:]) + params.rotation_prior * _charbonnier(x[:3])

    x = np.concatenate([start_rvec, t])
    for scale in (1.0, 0.1):
        steps = np.array([params.coarse_step_rad] * 3 + [params.coarse_step_m] * 3) * scale
        simplex = np.vstack([x, x + np.diag(steps)])
        found = minimize(
            objective, x, method='Nelder-Mead',
            options={'initial_simplex': simplex, 'maxfev': params.max_evaluations,
                     'xatol': 1e-4, 'fatol': 1e-4},
        )  # fmt: skip
        x = found.x
    rotation = cv2.Rodrigues(x[:3])[0]
    after = cost_of(rotation, x[3:])
    keep = after <= params.keep_ratio * before
    if keep:
        refit = _photometric_cost(mask, filled_disparity, rotation, x[3:], stereo, greys)
        flow_fit = _photometric_cost(mask, filled_disparity, r, t, stereo, greys)
        keep = refit < (1.0 - params.min_photometric_gain) * flow_fit
    if not keep:
        return SilhouetteFit(before, after, r, t, False)
    return SilhouetteFit(before, after, rotation, x[3:].copy(), True)


def _photometric_cost(
    mask: np.ndarray,
    filled_disparity: np.ndarray,
    r: np.ndarray,
    t: np.ndarray,
    stereo: StereoCamera,
    greys: tuple[np.ndarray, np.ndarray],
) -> float:
    moved, _ = project_points(filled_disparity, stereo, EgoMotion(r, t, 0, 0), mask)
    return float(pixel_costs(mask, moved, *greys).mean())
