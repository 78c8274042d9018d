"""Surface normals by local plane fits, oriented towards the camera (thesis Sec. 3.2.1).

Two estimators with the same output (unit normals, float32, pointing to the camera centre):

* :func:`knn_normals`: smallest principal axis of the k nearest 3D neighbours (thesis: k = 15,
  scipy ``cKDTree``; covariance and 3x3 eigenvector in one compiled loop).
* :func:`organized_normals`: the same plane fit over a square pixel window of the organised
  point map, moments by box filters: about 0.25 s (its batched 3x3 ``eigh`` dominates). It
  mixes surfaces across depth discontinuities, which the 3D neighbourhood avoids, so it is the
  approximation, not the default.
"""

from __future__ import annotations

import math

import cv2
import numba
import numpy as np
from scipy.spatial import cKDTree

from cog_ros.core.errors import InputError, check_shape


def _smallest_axis(cov: np.ndarray) -> np.ndarray:
    # eigh sorts eigenvalues ascending; the plane normal is the first eigenvector.
    _, vectors = np.linalg.eigh(cov)
    return vectors[..., :, 0]


def _orient_to_camera(normals: np.ndarray, points: np.ndarray) -> np.ndarray:
    # The camera centre is the origin, so a normal facing it has a negative dot with the point.
    flip = np.einsum('ij,ij->i', normals, points) > 0
    normals[flip] *= -1
    return normals.astype(np.float32)


@numba.njit(cache=True, nogil=True)
def _neighbourhood_normals(cloud, query, index):  # pragma: no cover
    """(M, 3) float64 smallest principal axes of the neighbourhoods ``cloud[index[m]]``
    (covariance about their mean, cyclic Jacobi rotations), oriented so that the dot with
    ``query[m]`` is <= 0 (the camera centre is the origin)."""
    m, k = index.shape
    out = np.empty((m, 3))
    a = np.empty((3, 3))
    v = np.empty((3, 3))
    for row in range(m):
        mean = np.zeros(3)
        for t in range(k):
            for i in range(3):
                mean[i] += cloud[index[row, t], i] - query[row, i]
        mean /= k
        a[:] = 0.0
        for t in range(k):
            d0 = cloud[index[row, t], 0] - query[row, 0] - mean[0]
            d1 = cloud[index[row, t], 1] - query[row, 1] - mean[1]
            d2 = cloud[index[row, t], 2] - query[row, 2] - mean[2]
            a[0, 0] += d0 * d0
            a[0, 1] += d0 * d1
            a[0, 2] += d0 * d2
            a[1, 1] += d1 * d1
            a[1, 2] += d1 * d2
            a[2, 2] += d2 * d2
        a[1, 0], a[2, 0], a[2, 1] = a[0, 1], a[0, 2], a[1, 2]
        v[:] = 0.0
        v[0, 0] = v[1, 1] = v[2, 2] = 1.0
        scale = a[0, 0] * a[0, 0] + a[1, 1] * a[1, 1] + a[2, 2] * a[2, 2]
        for _ in range(32):
            off = a[0, 1] * a[0, 1] + a[0, 2] * a[0, 2] + a[1, 2] * a[1, 2]
            if off <= 1e-30 * scale:
                break
            for p, q, r in ((0, 1, 2), (0, 2, 1), (1, 2, 0)):
                apq = a[p, q]
                if apq == 0.0:
                    continue
                theta = (a[q, q] - a[p, p]) / (2.0 * apq)
                t = 1.0 / (abs(theta) + math.sqrt(theta * theta + 1.0))
                if theta < 0.0:
                    t = -t
                c = 1.0 / math.sqrt(t * t + 1.0)
                s = t * c
                a[p, p] -= t * apq
                a[q, q] += t * apq
                a[p, q] = a[q, p] = 0.0
                arp, arq = a[r, p], a[r, q]
                a[r, p] = a[p, r] = c * arp - s * arq
                a[r, q] = a[q, r] = s * arp + c * arq
                for i in range(3):
                    vip, viq = v[i, p], v[i, q]
                    v[i, p] = c * vip - s * viq
                    v[i, q] = s * vip + c * viq
        best = 0
        if a[1, 1] < a[best, best]:
            best = 1
        if a[2, 2] < a[best, best]:
            best = 2
        dot = 0.0
        for i in range(3):
            out[row, i] = v[i, best]
            dot += v[i, best] * query[row, i]
        if dot > 0.0:
            for i in range(3):
                out[row, i] = -out[row, i]
    return out


def knn_normals(
    query_m: np.ndarray, cloud_m: np.ndarray, *, neighbors: int, tree: cKDTree | None = None
) -> np.ndarray:
    """(M, 3) unit normals of ``query_m`` from plane fits to their k nearest ``cloud_m`` points.

    Both clouds are (N, 3) in a frame whose origin is the camera centre (upright or optical).
    """
    check_shape('query_m', query_m, (None, 3))
    check_shape('cloud_m', cloud_m, (None, 3))
    if neighbors < 3:
        raise InputError(f'neighbors: expected >= 3, got {neighbors}')
    if len(query_m) == 0:
        return np.zeros((0, 3), np.float32)
    if len(cloud_m) < 3:
        raise InputError(
            f'cloud_m: expected at least 3 points for a plane fit, got {len(cloud_m)}'
        )
    k = min(neighbors, len(cloud_m))
    tree = cKDTree(cloud_m) if tree is None else tree
    _, index = tree.query(query_m, k=k, workers=-1)
    return _neighbourhood_normals(
        np.ascontiguousarray(cloud_m, np.float64),
        np.ascontiguousarray(query_m, np.float64),
        np.ascontiguousarray(index, np.int64),
    ).astype(np.float32)


def organized_normals(
    points_hw3: np.ndarray, *, window_px: int, pixels: np.ndarray | None = None
) -> np.ndarray:
    """(H, W, 3) unit normals from plane fits over ``window_px`` pixel windows.

    ``points_hw3`` is an organised (H, W, 3) point map with NaN where invalid; invalid pixels
    and pixels with fewer than 3 valid window neighbours get NaN normals. With ``pixels`` (flat
    indices into H × W) only those are fitted and the result is (len(pixels), 3): the window
    moments are box filters over the whole image either way, the per-pixel ``eigh`` is what costs.
    """
    check_shape('points_hw3', points_hw3, (None, None, 3))
    if window_px < 3 or window_px % 2 != 1:
        raise InputError(f'window_px: expected an odd number >= 3, got {window_px}')
    valid = np.all(np.isfinite(points_hw3), axis=-1)
    # Centre coordinates on the image mean for numerically stable second moments.
    centre = points_hw3[valid].mean(axis=0) if valid.any() else np.zeros(3)
    p = np.where(valid[..., None], points_hw3 - centre, 0.0)
    ksize = (window_px, window_px)

    def box(image: np.ndarray) -> np.ndarray:
        return cv2.boxFilter(
            image, cv2.CV_64F, ksize, normalize=False, borderType=cv2.BORDER_CONSTANT
        )

    chosen: slice | np.ndarray
    if pixels is None:
        chosen = slice(None)  # every pixel, as views
    else:
        chosen = np.asarray(pixels, np.int64).reshape(-1)
        if len(chosen) and (chosen.min() < 0 or chosen.max() >= valid.size):
            raise InputError(
                f'pixels: expected flat indices in [0, {valid.size}), got out of range'
            )
    count = box(valid.astype(np.float64)).reshape(-1)[chosen]
    means = [box(p[..., i]).reshape(-1)[chosen] for i in range(3)]
    cov = np.empty((len(count), 3, 3))
    with np.errstate(divide='ignore', invalid='ignore'):
        means = [m / count for m in means]
        for i in range(3):
            for j in range(i, 3):
                second = box(p[..., i] * p[..., j]).reshape(-1)[chosen] / count
                cov[:, i, j] = cov[:, j, i] = second - means[i] * means[j]
    usable = valid.reshape(-1)[chosen] & (count >= 3)
    normals = np.full((len(count), 3), np.nan, np.float32)
    if usable.any():
        normals[usable] = _orient_to_camera(
            _smallest_axis(cov[usable]),
            points_hw3.reshape(-1, 3)[chosen][usable].astype(np.float64),
        )
    return normals if pixels is not None else normals.reshape(*valid.shape, 3)
