"""Inference of the flow CRF (thesis §4.2.4, Eqs. 4.6-4.7): min-sum loopy belief propagation on
a grid whose labels are integer offsets from a per-node base flow, with L1 smoothness on the
absolute flows (base + offset) of 4-neighbours of one segment.

The message from node i to node j is min over i's labels l of h_i(l) + η₂·|l − (l_j + b_j −
b_i)|₁: the L1 distance transform of h_i (separable over the (2R+1)² label box: two sweeps per
axis), sampled at j's labels shifted by b_j − b_i (fractional: linear between labels, per axis);
outside the box the transform grows as DT(clamped) + η₂·excess, exact for L1. Red-black
schedule (a node's new messages only reach nodes of the other colour), numba-compiled.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from cog_ros.core.scene_flow.flow_matching import NEIGHBOURS, OPPOSITE


@nb.njit(cache=True, fastmath=True)
def _distance_transform(h, side, eta):
    """In place: the L1 distance transform (cost eta per label step) of the (side x side)
    label costs ``h`` (flattened), separable: rows, then columns."""
    for r in range(side):
        for c in range(1, side):
            h[r * side + c] = min(h[r * side + c], h[r * side + c - 1] + eta)
        for c in range(side - 2, -1, -1):
            h[r * side + c] = min(h[r * side + c], h[r * side + c + 1] + eta)
    for c in range(side):
        for r in range(1, side):
            h[r * side + c] = min(h[r * side + c], h[(r - 1) * side + c] + eta)
        for r in range(side - 2, -1, -1):
            h[r * side + c] = min(h[r * side + c], h[(r + 1) * side + c] + eta)


@nb.njit(cache=True, fastmath=True)
def _lerp_weights(shift, side, radius, eta, index, frac, extra):
    """Per target label position p (0..side-1) the linear interpolation of a 1D function of
    the labels at p - radius + ``shift``: from ``index``[p] and ``index``[p] + 1 with weight
    ``frac``[p]; outside the label range the clamped value + eta x ``extra``[p]."""
    for p in range(side):
        s = p - radius + shift
        c = min(max(s, -radius), radius)
        extra[p] = eta * abs(s - c)
        f = c + radius
        index[p] = min(int(f), side - 2)
        frac[p] = f - index[p]


@nb.njit(cache=True, fastmath=True)
def _shift(dt, out, tmp, side, ix, fx, ex, iy, fy, ey):
    """``out`` = the distance transform ``dt`` (side x side, flattened) sampled at the label
    grid shifted by the weights of :func:`_lerp_weights`, separably: columns, then rows."""
    for r in range(side):
        row = r * side
        for c in range(side):
            a = fx[c]
            tmp[row + c] = (1 - a) * dt[row + ix[c]] + a * dt[row + ix[c] + 1] + ex[c]
    for r in range(side):
        a = fy[r]
        top, bottom = iy[r] * side, (iy[r] + 1) * side
        for c in range(side):
            out[r * side + c] = (1 - a) * tmp[top + c] + a * tmp[bottom + c] + ey[r]


@nb.njit(cache=True, fastmath=True)
def grid_offsets(costs, base, seg, valid, radius, eta_2, iterations):
    """(h, w, 2) float32 offsets (x, y) minimizing Eqs. 4.6-4.7 on the grid, by min-sum loopy
    BP, red-black schedule; ``msg[d, i, j]`` is the message into node (i, j) from its
    neighbour ``NEIGHBOURS[d]``."""
    gh, gw, n_labels = costs.shape
    side = 2 * radius + 1
    msg = np.zeros((4, gh, gw, n_labels), np.float32)
    total = np.empty(n_labels, np.float32)
    h = np.empty(n_labels, np.float32)
    tmp = np.empty(n_labels, np.float32)
    m = np.empty(n_labels, np.float32)
    ix, iy = np.empty(side, np.int64), np.empty(side, np.int64)
    fx, fy = np.empty(side, np.float32), np.empty(side, np.float32)
    ex, ey = np.empty(side, np.float32), np.empty(side, np.float32)
    for _ in range(iterations):
        for parity in range(2):
            for i in range(gh):
                for j in range((i + parity) % 2, gw, 2):
                    if not valid[i, j]:
                        continue
                    for k in range(n_labels):
                        total[k] = (costs[i, j, k] + msg[0, i, j, k] + msg[1, i, j, k]
                                    + msg[2, i, j, k] + msg[3, i, j, k])  # fmt: skip
                    for d in range(4):
                        qi, qj = i + NEIGHBOURS[d, 0], j + NEIGHBOURS[d, 1]
                        if qi < 0 or qi >= gh or qj < 0 or qj >= gw:
                            continue
                        if not valid[qi, qj] or seg[qi, qj] != seg[i, j]:
                            continue
                        for k in range(n_labels):
                            h[k] = total[k] - msg[d, i, j, k]
                        _distance_transform(h, side, eta_2)
                        _lerp_weights(base[qi, qj, 0] - base[i, j, 0], side, radius, eta_2,
                                      ix, fx, ex)  # fmt: skip
                        _lerp_weights(base[qi, qj, 1] - base[i, j, 1], side, radius, eta_2,
                                      iy, fy, ey)  # fmt: skip
                        _shift(h, m, tmp, side, ix, fx, ex, iy, fy, ey)
                        lowest = m.min()
                        into = OPPOSITE[d]
                        for k in range(n_labels):
                            msg[into, qi, qj, k] = m[k] - lowest
    out = np.zeros((gh, gw, 2), np.float32)
    for i in range(gh):
        for j in range(gw):
            if not valid[i, j]:
                continue
            best, best_k = np.inf, 0
            for k in range(n_labels):
                b = costs[i, j, k] + msg[0, i, j, k] + msg[1, i, j, k] + msg[2, i, j, k]
                b += msg[3, i, j, k]
                if b < best:
                    best, best_k = b, k
            out[i, j, 0] = best_k % side - radius
            out[i, j, 1] = best_k // side - radius
    return out
