"""Exact minimisation of a binary, submodular pixel-grid energy by one s-t minimum cut.

E(s) = Σ_i U_i(s_i) + Σ_(i,j) w_ij [s_i ≠ s_j] with w_ij >= 0 (Kolmogorov and Zabih 2004: such
an energy is graph-representable and a minimum cut is a global minimum). Label 1 is the
source side. The max-flow is SciPy's Dinic on integer capacities, so the energies are scaled
by ``resolution`` and rounded: two labelings closer in energy than about ``n / resolution``
may swap, which for the CRFs here (unaries of order 1) is far below what matters.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import sparse
from scipy.sparse.csgraph import breadth_first_order, maximum_flow

from cog_ros.core.errors import InputError, check_shape

# (row offset, column offset) of the 8-neighbourhood's four forward edges.
EIGHT_NEIGHBOURS = ((0, 1), (1, 0), (1, 1), (1, -1))


def edge_pairs(shape: tuple[int, int], offset: tuple[int, int]) -> tuple[slice, ...]:
    """(rows_i, cols_i, rows_j, cols_j) slices pairing each pixel i with j = i + ``offset``."""
    h, w = shape
    dy, dx = offset
    rows_i, rows_j = slice(0, h - dy), slice(dy, h)
    if dx >= 0:
        cols_i, cols_j = slice(0, w - dx), slice(dx, w)
    else:
        cols_i, cols_j = slice(-dx, w), slice(0, w + dx)
    return rows_i, cols_i, rows_j, cols_j


@dataclass(frozen=True, slots=True, eq=False)
class NodeGraph:
    """A binary energy over ``n`` nodes: Σ_p U_p(s_p) + Σ_e c_e [s_tail = 1, s_head = 0].

    ``unary_0`` / ``unary_1``: (n,) costs; ``tails``, ``heads``, ``caps``: the directed edges
    (a cost c >= 0 paid when the tail is labelled 1 and the head 0; a Potts edge w [s_i ≠ s_j]
    is the two edges i → j and j → i)."""

    unary_0: np.ndarray
    unary_1: np.ndarray
    tails: np.ndarray
    heads: np.ndarray
    caps: np.ndarray

    @property
    def n(self) -> int:
        return self.unary_0.size


def grid_graph(
    unary_0: np.ndarray,
    unary_1: np.ndarray,
    edge_weights: dict[tuple[int, int], np.ndarray],
    *,
    fixed: np.ndarray | None = None,
    fixed_labels: np.ndarray | None = None,
) -> tuple[NodeGraph, np.ndarray, np.ndarray]:
    """The pixel-grid energy of :func:`minimum_cut_labels` as a :class:`NodeGraph` over its free
    pixels, with the (H, W) node index of every pixel (−1: fixed) and the labels of the fixed
    pixels ((H, W) bool; the free pixels' entries are meaningless)."""
    check_shape('unary_1', unary_1, unary_0.shape)
    h, w = unary_0.shape
    unary_0, unary_1 = unary_0.astype(np.float64), unary_1.astype(np.float64)
    if fixed is None:
        fixed, fixed_labels = np.zeros((h, w), bool), np.zeros((h, w), bool)
    elif fixed_labels is None:
        raise InputError('fixed_labels: expected the labels of the fixed pixels, got None')
    check_shape('fixed', fixed, (h, w))
    check_shape('fixed_labels', fixed_labels, (h, w))
    free = ~fixed
    n = int(np.count_nonzero(free))
    index = np.full((h, w), -1, np.int64)
    index[free] = np.arange(n)
    tails, heads, caps = [], [], []
    for offset, weights in edge_weights.items():
        rows_i, cols_i, rows_j, cols_j = edge_pairs((h, w), offset)
        check_shape(f'edge_weights[{offset}]', weights, index[rows_i, cols_i].shape)
        weight = np.maximum(weights, 0.0)
        for a, b in (((rows_i, cols_i), (rows_j, cols_j)), ((rows_j, cols_j), (rows_i, cols_i))):
            # A free pixel beside a fixed one pays the edge for the other label.
            lone = free[a] & fixed[b]
            other = fixed_labels[b]
            unary_0[a] += np.where(lone & other, weight, 0.0)
            unary_1[a] += np.where(lone & ~other, weight, 0.0)
        both = free[rows_i, cols_i] & free[rows_j, cols_j]
        i, j, cut = index[rows_i, cols_i][both], index[rows_j, cols_j][both], weight[both]
        tails += [i, j]
        heads += [j, i]
        caps += [cut, cut]
    graph = NodeGraph(
        unary_0[free],
        unary_1[free],
        np.concatenate(tails) if tails else np.zeros(0, np.int64),
        np.concatenate(heads) if heads else np.zeros(0, np.int64),
        np.concatenate(caps) if caps else np.zeros(0),
    )
    return graph, index, fixed_labels.astype(bool)


def minimum_cut_nodes(graph: NodeGraph, *, resolution: float = 1000.0) -> np.ndarray:
    """The (n,) bool labeling (True = 1, the source side) of least energy; negative edge costs
    are not submodular and are clipped to 0."""
    n = graph.n
    if n == 0:
        return np.zeros(0, dtype=bool)
    source, sink = n, n + 1
    gain = graph.unary_0 - graph.unary_1  # > 0: label 1 is cheaper, paid when cut off the source
    to_sink = gain < 0
    nodes = np.arange(n)
    tails = [np.full(np.count_nonzero(~to_sink), source), nodes[to_sink], graph.tails]
    heads = [nodes[~to_sink], np.full(np.count_nonzero(to_sink), sink), graph.heads]
    caps = [gain[~to_sink], -gain[to_sink], np.maximum(graph.caps, 0.0)]
    cap = np.rint(np.concatenate(caps) * resolution).astype(np.int32)
    tail, head = np.concatenate(tails), np.concatenate(heads)
    matrix = sparse.csr_array((cap, (tail, head)), shape=(n + 2, n + 2))
    matrix.sum_duplicates()
    flow = maximum_flow(matrix, source, sink).flow
    residual = (matrix - flow).tocsr()  # >= 0 everywhere: c - f forward, c + f backward
    residual.eliminate_zeros()
    reached = breadth_first_order(residual, source, directed=True, return_predecessors=False)
    side = np.zeros(n + 2, dtype=bool)
    side[reached] = True
    return side[:n]


def minimum_cut_labels(
    unary_0: np.ndarray,
    unary_1: np.ndarray,
    edge_weights: dict[tuple[int, int], np.ndarray],
    *,
    fixed: np.ndarray | None = None,
    fixed_labels: np.ndarray | None = None,
    resolution: float = 1000.0,
) -> np.ndarray:
    """The (H, W) bool labeling (True = 1) of least energy.

    ``unary_0`` / ``unary_1``: (H, W) costs of labels 0 and 1; ``edge_weights[offset]``: the
    weights of the edges (i, i + offset) for each offset of :data:`EIGHT_NEIGHBOURS` used, shaped
    like the pixels that have such a neighbour; negative weights are not submodular and are
    clipped to 0 here. ``fixed`` (H, W) bool, with ``fixed_labels``: pixels whose label is given
    (the minimum over the others is exact; the graph only holds the free pixels, which is
    what makes a narrow band around a border cheap).
    """
    graph, index, labels = grid_graph(
        unary_0, unary_1, edge_weights, fixed=fixed, fixed_labels=fixed_labels
    )
    free = index >= 0
    labels[free] = minimum_cut_nodes(graph, resolution=resolution)
    return labels
