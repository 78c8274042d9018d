"""Out-of-frame flow fusion (thesis §4.2.4, Eq. 4.8): per pixel a binary choice between a
refined optical flow and the motion flow.

A candidate whose match lands inside the second image pays its matching cost (the per-pixel
CSAD-like cost of :mod:`cog_ros.core.scene_flow.flow_matching` averaged over a box of the inside
matches); a candidate whose match leaves the image, or any candidate of a pixel found occluded,
pays ω₁·|U − motion flow|₁, so such pixels keep the motion flow, the only prediction there is
outside the camera's view; 4-neighbours of one segment pay ω₂·|U_i − U_j|₁. Inference: binary
min-sum loopy belief propagation, red-black schedule (the thesis uses TRW; a binary grid with a
few iterations does not need it).
"""

from __future__ import annotations

import cv2
import numba as nb
import numpy as np

from cog_ros.core.scene_flow.flow_matching import NEIGHBOURS, OPPOSITE, pixel_costs


def fuse_candidates(
    census_0: np.ndarray,
    census_1: np.ndarray,
    grey_0: np.ndarray,
    grey_1: np.ndarray,
    optical: np.ndarray,
    motion: np.ndarray,
    seg: np.ndarray,
    occluded: np.ndarray,
    *,
    grey_weight: float,
    grey_truncation: float,
    omega_1_per_px: float,
    omega_2_per_px: float,
    window_px: int,
    iterations: int,
) -> np.ndarray:
    """Per pixel ``optical`` or ``motion`` flow ((H, W, 2) float32 px) by the binary CRF of
    the module doc; ``census_*`` / ``grey_*``: :func:`.flow_matching.census_transform` codes, grey
    images of both frames; ``seg``: (H, W) int32 segment ids (no edge between segments);
    ``occluded``: (H, W) bool pixels treated as out of frame. Returns (H, W, 2) float32."""
    candidates = np.stack([optical, motion])  # (2, H, W, 2)
    weight, truncation = np.float32(grey_weight), np.float32(grey_truncation)
    size = (window_px, window_px)
    boxed, inside = [], []
    for c in range(2):
        cost, seen = pixel_costs(census_0, census_1, grey_0, grey_1, candidates[c], weight,
                                 truncation)  # fmt: skip
        summed = cv2.blur(cost * seen, size, borderType=cv2.BORDER_REPLICATE)
        count = cv2.blur(seen, size, borderType=cv2.BORDER_REPLICATE)
        boxed.append(summed / np.maximum(count, np.float32(1e-6)))
        inside.append(seen)
    data, valid = _fusion_data(
        candidates, np.stack(boxed), np.stack(inside), occluded, np.float32(omega_1_per_px)
    )
    choice = _fusion_bp(data, candidates, seg, valid, np.float32(omega_2_per_px), iterations)
    return np.where(choice[..., None] == 0, optical, motion).astype(np.float32)


@nb.njit(cache=True)
def _fusion_data(candidates, boxed, inside, occluded, omega_1):
    """(H, W, 2) data costs of the two candidates and (H, W) pixels where both are finite;
    NaN candidates are zeroed in place (they take no part)."""
    _, h, w, _ = candidates.shape
    data = np.zeros((h, w, 2), np.float32)
    valid = np.zeros((h, w), np.bool_)
    for y in range(h):
        for x in range(w):
            ok = True
            for c in range(2):
                ok = ok and np.isfinite(candidates[c, y, x, 0])
                ok = ok and np.isfinite(candidates[c, y, x, 1])
            valid[y, x] = ok
            if not ok:
                for c in range(2):
                    candidates[c, y, x, 0] = 0.0
                    candidates[c, y, x, 1] = 0.0
                continue
            for c in range(2):
                if inside[c, y, x] > 0.0 and not occluded[y, x]:
                    data[y, x, c] = boxed[c, y, x]
                else:
                    away = abs(candidates[c, y, x, 0] - candidates[1, y, x, 0])
                    away += abs(candidates[c, y, x, 1] - candidates[1, y, x, 1])
                    data[y, x, c] = omega_1 * away
    return data, valid


@nb.njit(cache=True)
def _fusion_message(data, candidates, msg, y, x, d, qy, qx, omega_2, m):
    """Write the binary min-sum message from pixel (y, x) to its neighbour d, (qy, qx)."""
    h0, h1 = data[y, x, 0], data[y, x, 1]
    for e in range(4):
        if e != d:
            h0 += msg[e, y, x, 0]
            h1 += msg[e, y, x, 1]
    for b in range(2):
        best = np.float32(np.inf)
        for a in range(2):
            pair = abs(candidates[a, y, x, 0] - candidates[b, qy, qx, 0])
            pair += abs(candidates[a, y, x, 1] - candidates[b, qy, qx, 1])
            best = min(best, (h0 if a == 0 else h1) + omega_2 * pair)
        m[b] = best
    low = min(m[0], m[1])
    into = OPPOSITE[d]
    msg[into, qy, qx, 0] = m[0] - low
    msg[into, qy, qx, 1] = m[1] - low


@nb.njit(cache=True)
def _fusion_bp(data, candidates, seg, valid, omega_2, iterations):
    """(H, W) uint8 choice (0: ``candidates[0]``, 1: ``candidates[1]``) minimizing Eq. 4.8 by
    binary min-sum loopy BP, red-black schedule; ``msg[d, y, x]`` is the message into (y, x)
    from its neighbour ``NEIGHBOURS[d]``. Where the two candidates are equal the choice changes
    nothing: such a pixel sends the same messages whatever it receives, so it sends them once
    and only the other pixels iterate (exact)."""
    h, w = seg.shape
    active = np.zeros((h, w), np.bool_)
    for y in range(h):
        for x in range(w):
            active[y, x] = valid[y, x] and (
                candidates[0, y, x, 0] != candidates[1, y, x, 0]
                or candidates[0, y, x, 1] != candidates[1, y, x, 1]
            )
    msg = np.zeros((4, h, w, 2), np.float32)
    m = np.empty(2, np.float32)
    for rounds in range(iterations + 1):
        for parity in range(2):
            for y in range(h):
                for x in range((y + parity) % 2, w, 2):
                    if not valid[y, x] or active[y, x] == (rounds == 0):
                        continue  # round 0: the fixed pixels, then the active ones
                    for d in range(4):
                        qy, qx = y + NEIGHBOURS[d, 0], x + NEIGHBOURS[d, 1]
                        if qy < 0 or qy >= h or qx < 0 or qx >= w or not active[qy, qx]:
                            continue
                        if seg[qy, qx] == seg[y, x]:
                            _fusion_message(data, candidates, msg, y, x, d, qy, qx, omega_2, m)
    choice = np.zeros((h, w), np.uint8)
    for y in range(h):
        for x in range(w):
            if not active[y, x]:
                continue
            b0 = data[y, x, 0] + msg[0, y, x, 0] + msg[1, y, x, 0] + msg[2, y, x, 0]
            b1 = data[y, x, 1] + msg[0, y, x, 1] + msg[1, y, x, 1] + msg[2, y, x, 1]
            b0 += msg[3, y, x, 0]
            b1 += msg[3, y, x, 1]
            choice[y, x] = 1 if b1 < b0 else 0
    return choice
