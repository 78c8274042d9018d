"""Joint two-frame segmentation (thesis §4.3, temporal segmentation consistency): one segment's
masks s⁽¹⁾ in the reference image and s⁽²⁾ in the second image, inferred together.

The refinement CRF of :mod:`segment_crf` labels each frame's pixels with its own unaries (from
that frame's initial mask: ŝ⁽¹⁾ the segment, ŝ⁽²⁾ the second frame's motion segmentation inside
the segment's box moved by the optical flow) and colour / disparity edges (the second frame's
on the second left image and the second pair's disparity), with the same λ1..λ7 in both frames;
the second frame's crop holds both the moved box and ŝ⁽²⁾'s, each grown by the margin.
The temporal terms λ8..λ11 become pairwise terms between each reference pixel i and its flow
match q = P_f(i):

    θ(s⁽¹⁾_i, s⁽²⁾_q) = λ8 [0, 1] + λ9 [1, 0] + (λ10 + λ11 c_i) [s⁽¹⁾_i = s⁽²⁾_q].

A pairwise term on two binary labels is A + (C − A) a + (D − C) b + (B + C − A − D)(1 − a) b
(A = θ(0,0), B = θ(0,1), C = θ(1,0), D = θ(1,1)); it is submodular when B + C >= A + D, i.e.
λ8 + λ9 >= 2 (λ10 + λ11 c) (the packaged weights: 1.41 >= 2 (−1.41 + 1.45 c), c < 1), and
then one minimum cut over both frames' pixels is the exact joint minimum (a violating link's
cut cost would be clipped to 0, the minimum then approximate). Matches that land outside the
modelled part of the second frame keep the unary form (s⁽²⁾ there is its initial estimate).
Without any second-frame segmentation in the moved box there is nothing to infer jointly and
the caller falls back to :func:`segment_crf.solve_crf` with the unary link.

The same S-SVM as the one-frame CRF learns λ (``cog-ros train segmentation --joint``): the loss
counts wrong pixels of both frames, over both crops' pixel count.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np

from cog_ros.core.cog.ssvm import SsvmExample, SsvmResult, train_ssvm
from cog_ros.core.errors import InputError, check_shape
from cog_ros.core.scene_flow.graph_cut import NodeGraph, grid_graph, minimum_cut_nodes
from cog_ros.core.scene_flow.masks import mask_box
from cog_ros.core.scene_flow.segment_crf import (
    CRF_WEIGHTS,
    CrfProblem,
    CrfSettings,
    SecondFrameCue,
    crf_problem,
    crf_terms,
    energy_features,
)


@dataclass(frozen=True, slots=True, eq=False)
class SecondFrame:
    """The second frame as the joint inference sees it: the second left ``image``, the second
    pair's (H, W) ``disparity`` (NaN unknown), its own segmentation ``segmentation`` ((H, W)
    bool ŝ⁽²⁾), every reference pixel's flow match ``match_rows`` / ``match_cols`` ((H, W)
    int, −1 where the match leaves the image) and the unary link :class:`SecondFrameCue`."""

    image: np.ndarray
    disparity: np.ndarray
    segmentation: np.ndarray
    match_rows: np.ndarray
    match_cols: np.ndarray
    cue: SecondFrameCue


def second_frame(
    image_1: np.ndarray,
    disparity_1: np.ndarray,
    segmentation_1: np.ndarray,
    flow: np.ndarray,
    cue: SecondFrameCue,
) -> SecondFrame:
    """:class:`SecondFrame` with the matches of ``flow`` (reference → second image, (H, W, 2))
    rounded to the nearest pixel."""
    h, w = segmentation_1.shape
    check_shape('flow', flow, (h, w, 2))
    check_shape('disparity_1', disparity_1, (h, w))
    rows, cols = np.mgrid[0:h, 0:w]
    with np.errstate(invalid='ignore'):
        qx = np.rint(cols + flow[..., 0])
        qy = np.rint(rows + flow[..., 1])
        inside = (qx >= 0) & (qx < w) & (qy >= 0) & (qy < h)
    match_cols = np.where(inside, qx, -1).astype(np.int64)
    match_rows = np.where(inside, qy, -1).astype(np.int64)
    return SecondFrame(
        image_1, disparity_1, segmentation_1.astype(bool), match_rows, match_cols, cue
    )


@dataclass(frozen=True, slots=True, eq=False)
class JointProblem:
    """Both frames' CRFs (``first`` carries the unary link for its pixels whose match lies
    outside ``second``'s crop, −1 elsewhere; ``second`` has no link of its own) and the links
    between them: flat indices into the two crops and each link's match cost."""

    first: CrfProblem
    second: CrfProblem
    link_first: np.ndarray
    link_second: np.ndarray
    link_cost: np.ndarray

    @property
    def pixels(self) -> int:
        return self.first.pixels + self.second.pixels


def joint_problem(
    image_rgb: np.ndarray,
    mask: np.ndarray,
    disparity: np.ndarray,
    frame: SecondFrame,
    settings: CrfSettings,
) -> JointProblem | None:
    """The joint CRF of the (H, W) bool segment ``mask`` (module doc), or None when the second
    frame has no segmentation inside the segment's moved box (grown by the margin)."""
    first = crf_problem(image_rgb, mask, disparity, settings, second_frame=frame.cue)
    rows, cols = first.rows, first.cols
    match_rows, match_cols = frame.match_rows[rows, cols], frame.match_cols[rows, cols]
    seen = first.initial & (match_rows >= 0)
    if not seen.any():
        return None
    moved = np.zeros(mask.shape, dtype=bool)
    moved[match_rows[seen], match_cols[seen]] = True
    box_rows, box_cols = mask_box(moved, settings.margin_px)
    initial_2 = np.zeros(mask.shape, dtype=bool)
    initial_2[box_rows, box_cols] = frame.segmentation[box_rows, box_cols]
    if not initial_2.any():
        return None
    box = mask_box(moved | initial_2, settings.margin_px)
    second = crf_problem(frame.image, initial_2, frame.disparity, settings, box=box)
    r2, c2 = match_rows - second.rows.start, match_cols - second.cols.start
    h2, w2 = second.initial.shape
    linked = (match_rows >= 0) & (r2 >= 0) & (r2 < h2) & (c2 >= 0) & (c2 < w2)
    unary_link = np.where(linked, -1, first.second_frame).astype(np.int8)
    link_first = np.flatnonzero(linked)
    link_second = (r2 * w2 + c2)[linked]
    return JointProblem(
        replace(first, second_frame=unary_link),
        second,
        link_first,
        link_second,
        first.match_cost.ravel()[link_first].astype(np.float64),
    )


def joint_features(problem: JointProblem, first: np.ndarray, second: np.ndarray) -> np.ndarray:
    """(11,) Ψ(s⁽¹⁾, s⁽²⁾) with E = λ · Ψ (module doc), not normalised."""
    features = energy_features(problem.first, first) + energy_features(problem.second, second)
    a = first.ravel()[problem.link_first]
    b = second.ravel()[problem.link_second]
    agree = a == b
    features[7] += np.count_nonzero(~a & b)
    features[8] += np.count_nonzero(a & ~b)
    features[9] += np.count_nonzero(agree)
    features[10] += float(problem.link_cost[agree].sum())
    return features


def solve_joint(
    problem: JointProblem,
    weights: np.ndarray,
    *,
    loss_targets: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """(s⁽¹⁾, s⁽²⁾), the crops' bool labelings of least joint energy under ``weights``; with
    ``loss_targets`` (both crops' true labels) the loss-augmented pair."""
    lam = np.asarray(weights, np.float64)
    truth_1, truth_2 = (None, None) if loss_targets is None else loss_targets
    graphs = []
    for crf, truth in ((problem.first, truth_1), (problem.second, truth_2)):
        unary_0, unary_1, edges = crf_terms(crf, lam, loss_target=truth)
        graphs.append(
            grid_graph(unary_0, unary_1, edges, fixed=crf.fixed, fixed_labels=crf.initial)
        )
    (g1, index_1, labels_1), (g2, index_2, labels_2) = graphs
    offset = g1.n
    unary_0 = np.concatenate([g1.unary_0, g2.unary_0])
    unary_1 = np.concatenate([g1.unary_1, g2.unary_1])
    a = index_1.ravel()[problem.link_first]
    b = index_2.ravel()[problem.link_second]
    fixed_a = labels_1.ravel()[problem.link_first]
    fixed_b = labels_2.ravel()[problem.link_second]
    agree = lam[9] + lam[10] * problem.link_cost

    def theta(x: np.ndarray, y: np.ndarray) -> np.ndarray:
        return np.where(x == y, agree, np.where(y, lam[7], lam[8]))

    zeros, ones = np.zeros(a.size, bool), np.ones(a.size, bool)
    lone_a = (a >= 0) & (b < 0)  # s⁽²⁾_q is fixed: a unary on s⁽¹⁾_i
    np.add.at(unary_0, a[lone_a], theta(zeros, fixed_b)[lone_a])
    np.add.at(unary_1, a[lone_a], theta(ones, fixed_b)[lone_a])
    lone_b = (a < 0) & (b >= 0)
    np.add.at(unary_0, offset + b[lone_b], theta(fixed_a, zeros)[lone_b])
    np.add.at(unary_1, offset + b[lone_b], theta(fixed_a, ones)[lone_b])
    both = (a >= 0) & (b >= 0)
    i, q, same = a[both], offset + b[both], agree[both]
    # θ = A + (C − A) s_i + (D − C) s_q + (B + C − A − D) [s_i = 0, s_q = 1]
    np.add.at(unary_1, i, lam[8] - same)
    np.add.at(unary_1, q, same - lam[8])
    graph = NodeGraph(
        unary_0,
        unary_1,
        np.concatenate([g1.tails, offset + g2.tails, q]),
        np.concatenate([g1.heads, offset + g2.heads, i]),
        np.concatenate([g1.caps, g2.caps, lam[7] + lam[8] - 2.0 * same]),
    )
    labels = minimum_cut_nodes(graph)
    labels_1[index_1 >= 0] = labels[:offset]
    labels_2[index_2 >= 0] = labels[offset:]
    return labels_1, labels_2


def refine_jointly(
    image_rgb: np.ndarray,
    mask: np.ndarray,
    disparity: np.ndarray,
    frame: SecondFrame,
    weights: Sequence[float],
    settings: CrfSettings,
) -> tuple[np.ndarray, np.ndarray] | None:
    """The refined (H, W) bool masks (s⁽¹⁾, s⁽²⁾) of one segment, or None when there is nothing
    to infer jointly (an empty mask, no second-frame segmentation in its moved box)."""
    if not mask.any():
        return None
    problem = joint_problem(image_rgb, mask, disparity, frame, settings)
    if problem is None:
        return None
    crop_1, crop_2 = solve_joint(problem, np.asarray(weights))
    first = np.zeros_like(mask)
    first[problem.first.rows, problem.first.cols] = crop_1
    second = np.zeros_like(mask)
    second[problem.second.rows, problem.second.cols] = crop_2
    return first, second


def _oracle(problem: JointProblem, truth_1: np.ndarray, truth_2: np.ndarray):
    def oracle(w: np.ndarray) -> tuple[np.ndarray, float]:
        s1, s2 = solve_joint(problem, w, loss_targets=(truth_1, truth_2))
        wrong = np.count_nonzero(s1 != truth_1) + np.count_nonzero(s2 != truth_2)
        return -joint_features(problem, s1, s2) / problem.pixels, wrong / problem.pixels

    return oracle


def train_joint_weights(
    examples: Sequence[tuple[JointProblem, np.ndarray, np.ndarray]],
    *,
    lam: float,
    max_epochs: int,
    rng: np.random.Generator,
    on_epoch: Callable[[int, float], None] | None = None,
) -> tuple[np.ndarray, SsvmResult]:
    """λ1..λ11 learned from (problem, true s⁽¹⁾ crop, true s⁽²⁾ crop) triples by the S-SVM."""
    ssvm = []
    for k, (problem, truth_1, truth_2) in enumerate(examples):
        check_shape(f'examples[{k}] first truth', truth_1, problem.first.initial.shape)
        check_shape(f'examples[{k}] second truth', truth_2, problem.second.initial.shape)
        truth_1, truth_2 = truth_1.astype(bool), truth_2.astype(bool)
        phi_true = -joint_features(problem, truth_1, truth_2) / problem.pixels
        ssvm.append(SsvmExample(phi_true, _oracle(problem, truth_1, truth_2)))
    if not ssvm:
        raise InputError('examples: expected at least one joint problem, got none')
    result = train_ssvm(
        ssvm, lam=lam, max_epochs=max_epochs, rng=rng, exact_gap=False, on_epoch=on_epoch
    )
    assert result.w.shape == (CRF_WEIGHTS,)
    return result.w, result
