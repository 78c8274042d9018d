"""The thesis' segmentation refinement CRF (§4.2.1, Eqs. 4.1-4.2, with §4.3's temporal terms),
solved exactly by graph cut and learned by structural SVM.

For one instance with initial mask ŝ, the CRF labels every pixel of the instance's box (plus a
margin) object (1) or not (0):

    E(s) = Σ_i [λ1 + λ2 φ_i] δ(s_i = 0, ŝ_i = 1) + [λ3 + λ4 φ_i] δ(s_i = 1, ŝ_i = 0)
         + Σ_(i,j) [λ5 + λ6 ρ_img(I_i, I_j) + λ7 ρ_disp(d_i, d_j)] δ(s_i ≠ s_j)
         + Σ_i λ8 δ(s_i = 0, s⁽²⁾_q = 1) + λ9 δ(s_i = 1, s⁽²⁾_q = 0)
               + [λ10 + λ11 c_i] δ(s_i = s⁽²⁾_q)

over 8-neighbour edges, with φ_i the sigmoid of pixel i's signed distance to ŝ's border
(positive inside, in units of ``distance_scale_px``), ρ_img = exp(−‖I_i − I_j‖ / σ_img) on RGB
and ρ_disp = exp(−|d_i − d_j| / σ_disp) on the current disparity. Near ŝ's border φ is about ½ and
the learned λ make flipping cheap, so the colour and disparity edges place the boundary; far
from it ŝ holds. The last line is the thesis' temporal segmentation consistency (§4.3,
E_seg^time): q = P_f(i) is pixel i's optical-flow match in the second frame, s⁽²⁾ the second
frame's own segmentation (:class:`SecondFrameCue`; pixels without a match have no such term)
and c_i the cost of the match. Here s⁽²⁾ is a fixed estimate and only s⁽¹⁾ is relabelled,
which makes the terms unaries; the thesis infers s⁽¹⁾ and s⁽²⁾ jointly, which
:mod:`joint_segmentation` does with the same energy (the cascade's default, ``crf_joint``).

The thesis infers with tree-reweighted BP; with non-negative edge weights the energy is
submodular and one minimum cut gives the exact minimum (:mod:`graph_cut`), so that is used
here (a negative learned edge weight is clipped to 0). λ is learned as in the thesis with a
margin-rescaled S-SVM whose loss is the fraction of the box's pixels labelled wrongly; the
loss is a sum over pixels, so loss-augmented inference is the same cut with shifted unaries.
The features are normalised by the box's pixel count so that large and small objects weigh the
same.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from cog_ros.core.cog.ssvm import SsvmExample, SsvmResult, train_ssvm
from cog_ros.core.errors import InputError, check_shape
from cog_ros.core.scene_flow.graph_cut import EIGHT_NEIGHBOURS, edge_pairs, minimum_cut_labels
from cog_ros.core.scene_flow.masks import mask_box

CRF_WEIGHTS = 11  # λ1..λ11


@dataclass(frozen=True, slots=True, eq=False)
class CrfProblem:
    """The inputs of one instance's CRF, cropped to its box (``rows``, ``cols`` of the image).

    Attributes:
        initial: (h, w) bool ŝ.
        distance_feature: (h, w) φ, the sigmoid of the signed distance to ŝ's border.
        rho_img, rho_disp: per 8-neighbour offset, the colour and disparity similarities of
            the edges (i, i + offset).
        fixed: (h, w) bool, pixels farther than the band from ŝ's border: they keep ŝ.
        second_frame: (h, w) int8, the second-frame segmentation s⁽²⁾ at each pixel's flow
            match P_f(i): 1 object, 0 not, −1 no match (outside the image, no estimate).
        match_cost: (h, w) the matching cost of i and P_f(i), in [0, 1).
    """

    rows: slice
    cols: slice
    initial: np.ndarray
    distance_feature: np.ndarray
    rho_img: dict[tuple[int, int], np.ndarray]
    rho_disp: dict[tuple[int, int], np.ndarray]
    fixed: np.ndarray
    second_frame: np.ndarray
    match_cost: np.ndarray

    @property
    def pixels(self) -> int:
        return self.initial.size


@dataclass(frozen=True, slots=True)
class CrfSettings:
    """The CRF's fixed settings (:func:`crf_problem`): box margin, the signed distance's sigmoid
    scale, the colour and disparity bandwidths, the band of labelled pixels."""

    margin_px: int
    distance_scale_px: float
    sigma_img: float
    sigma_disp_px: float
    band_px: float


@dataclass(frozen=True, slots=True, eq=False)
class SecondFrameCue:
    """The temporal link of thesis §4.3 for every reference pixel i: the second frame's
    segmentation s⁽²⁾ at i's flow match P_f(i) (``segmentation``, (H, W) int8: 1 moving object,
    0 not, −1 no match) and the match's cost (``match_cost``, (H, W) in [0, 1): 1 − exp(−RGB
    difference / σ))."""

    segmentation: np.ndarray
    match_cost: np.ndarray


def signed_distance_px(mask: np.ndarray) -> np.ndarray:
    """Distance of each pixel to the border of ``mask``: positive inside, negative outside."""
    m = mask.astype(np.uint8)
    inside = cv2.distanceTransform(m, cv2.DIST_L2, 5)
    outside = cv2.distanceTransform(1 - m, cv2.DIST_L2, 5)
    return np.where(mask, inside, -outside).astype(np.float32)


def crf_problem(
    image_rgb: np.ndarray,
    mask: np.ndarray,
    disparity: np.ndarray,
    settings: CrfSettings,
    *,
    second_frame: SecondFrameCue | None = None,
    box: tuple[slice, slice] | None = None,
) -> CrfProblem:
    """The CRF of ``mask`` (a non-empty (H, W) bool ŝ) on ``image_rgb`` (H, W, 3) or grey and the
    (H, W) ``disparity`` (NaN = unknown: such edges count as similar), in the box of ŝ grown by
    ``settings.margin_px``. Only pixels within ``settings.band_px`` of ŝ's border are labelled,
    the rest keep ŝ: the CRF is defined on that band (the thesis: on the whole box). Far from
    the border the unaries are nearly constant and a flipped region would pay more for its area
    than it saves on its border. The band is part of the model: training and inference use the
    same one (loss-augmented labelings differ most, the loss rewards flipping whole regions).
    With the packaged weights, labelling the whole box instead changes 0.8 % of the pixels on
    41 of 142 training segments and gives a lower mask IoU (training 0.959 -> 0.957, held out
    0.942 -> 0.932) at twice the time. Without ``second_frame`` the temporal terms are absent
    (as for pixels without a match). ``box``: (rows, cols) of the image to label instead of
    ŝ's box grown by the margin.
    """
    check_shape('disparity', disparity, mask.shape)
    if not mask.any():
        raise InputError('mask: expected at least one object pixel, got none')
    rows, cols = mask_box(mask, settings.margin_px) if box is None else box
    crop = mask[rows, cols]
    distance = signed_distance_px(crop)
    feature = 1.0 / (1.0 + np.exp(-distance / settings.distance_scale_px))
    colour = image_rgb[rows, cols].astype(np.float32)
    if colour.ndim == 2:
        colour = colour[..., None]
    disp = disparity[rows, cols].astype(np.float32)
    rho_img, rho_disp = {}, {}
    for offset in EIGHT_NEIGHBOURS:
        ri, ci, rj, cj = edge_pairs(crop.shape, offset)
        difference = np.linalg.norm(colour[ri, ci] - colour[rj, cj], axis=-1)
        rho_img[offset] = np.exp(-difference / settings.sigma_img)
        gap = np.abs(disp[ri, ci] - disp[rj, cj])
        rho_disp[offset] = np.where(
            np.isfinite(gap), np.exp(-np.nan_to_num(gap) / settings.sigma_disp_px), 1.0
        )
    fixed = np.abs(distance) > settings.band_px
    if second_frame is None:
        linked = np.full(crop.shape, -1, np.int8)
        cost = np.zeros(crop.shape, np.float32)
    else:
        check_shape('second_frame.segmentation', second_frame.segmentation, mask.shape)
        check_shape('second_frame.match_cost', second_frame.match_cost, mask.shape)
        linked = second_frame.segmentation[rows, cols].astype(np.int8)
        cost = second_frame.match_cost[rows, cols].astype(np.float32)
    return CrfProblem(
        rows, cols, crop, feature.astype(np.float32), rho_img, rho_disp, fixed, linked, cost
    )


def energy_features(problem: CrfProblem, labels: np.ndarray) -> np.ndarray:
    """(11,) Ψ(s) with E(s) = λ · Ψ(s) (module doc), not normalised."""
    initial, phi = problem.initial, problem.distance_feature
    dropped = initial & ~labels
    added = ~initial & labels
    features = np.zeros(CRF_WEIGHTS)
    features[0], features[1] = np.count_nonzero(dropped), float(phi[dropped].sum())
    features[2], features[3] = np.count_nonzero(added), float(phi[added].sum())
    linked, cost = problem.second_frame, problem.match_cost
    features[7] = np.count_nonzero(~labels & (linked == 1))
    features[8] = np.count_nonzero(labels & (linked == 0))
    agree = (linked >= 0) & (labels == (linked == 1))
    features[9], features[10] = np.count_nonzero(agree), float(cost[agree].sum())
    for offset in problem.rho_img:
        ri, ci, rj, cj = edge_pairs(labels.shape, offset)
        cut = labels[ri, ci] != labels[rj, cj]
        features[4] += np.count_nonzero(cut)
        features[5] += float(problem.rho_img[offset][cut].sum())
        features[6] += float(problem.rho_disp[offset][cut].sum())
    return features


def crf_terms(
    problem: CrfProblem, weights: np.ndarray, *, loss_target: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, dict[tuple[int, int], np.ndarray]]:
    """The (h, w) unaries of labels 0 and 1 and the 8-neighbour edge weights of ``problem``'s
    energy under ``weights`` (λ1..λ11); with ``loss_target`` (the true labels) shifted by the
    Hamming loss, for loss-augmented inference."""
    lam = np.asarray(weights, np.float64)
    if lam.shape != (CRF_WEIGHTS,):
        raise InputError(f'weights: expected {CRF_WEIGHTS} values, got shape {lam.shape}')
    initial, phi = problem.initial, problem.distance_feature.astype(np.float64)
    unary_0 = np.where(initial, lam[0] + lam[1] * phi, 0.0)
    unary_1 = np.where(initial, 0.0, lam[2] + lam[3] * phi)
    linked, agree = problem.second_frame, lam[9] + lam[10] * problem.match_cost
    unary_0 = unary_0 + np.where(linked == 1, lam[7], np.where(linked == 0, agree, 0.0))
    unary_1 = unary_1 + np.where(linked == 0, lam[8], np.where(linked == 1, agree, 0.0))
    if loss_target is not None:
        unary_0 = unary_0 - loss_target
        unary_1 = unary_1 - ~loss_target
    edges = {
        offset: lam[4] + lam[5] * problem.rho_img[offset] + lam[6] * problem.rho_disp[offset]
        for offset in problem.rho_img
    }
    return unary_0, unary_1, edges


def solve_crf(
    problem: CrfProblem, weights: np.ndarray, *, loss_target: np.ndarray | None = None
) -> np.ndarray:
    """The (h, w) bool labeling of least energy under ``weights`` (λ1..λ11); with
    ``loss_target`` (the true labels) the loss-augmented one, argmin E(s) − Σ_i [s_i ≠ y_i]."""
    unary_0, unary_1, edges = crf_terms(problem, weights, loss_target=loss_target)
    return minimum_cut_labels(
        unary_0, unary_1, edges, fixed=problem.fixed, fixed_labels=problem.initial
    )


def _oracle(problem: CrfProblem, truth: np.ndarray):
    def oracle(w: np.ndarray) -> tuple[np.ndarray, float]:
        labels = solve_crf(
            problem, w, loss_target=truth
        )  # score w·φ = −E / |B|: φ = −Ψ / |B|, λ = w
        loss = np.count_nonzero(labels != truth) / problem.pixels
        return -energy_features(problem, labels) / problem.pixels, loss

    return oracle


def train_crf_weights(
    examples: Sequence[tuple[CrfProblem, np.ndarray]],
    *,
    lam: float,
    max_epochs: int,
    rng: np.random.Generator,
    on_epoch: Callable[[int, float], None] | None = None,
) -> tuple[np.ndarray, SsvmResult]:
    """λ1..λ11 learned from (problem, true (h, w) bool labels) pairs by the S-SVM (module doc);
    ``on_epoch(epoch, duality gap)`` after each epoch."""
    ssvm = []
    for k, (problem, truth) in enumerate(examples):
        check_shape(f'examples[{k}] truth', truth, problem.initial.shape)
        phi_true = -energy_features(problem, truth) / problem.pixels
        ssvm.append(SsvmExample(phi_true, _oracle(problem, truth.astype(bool))))
    result = train_ssvm(
        ssvm, lam=lam, max_epochs=max_epochs, rng=rng, exact_gap=False, on_epoch=on_epoch
    )
    return result.w, result


def refine_with_crf(
    image_rgb: np.ndarray,
    mask: np.ndarray,
    disparity: np.ndarray,
    weights: Sequence[float],
    settings: CrfSettings,
    *,
    second_frame: SecondFrameCue | None = None,
) -> np.ndarray:
    """The refined (H, W) bool mask (``mask`` itself when empty)."""
    if not mask.any():
        return mask
    problem = crf_problem(image_rgb, mask, disparity, settings, second_frame=second_frame)
    refined = np.zeros_like(mask)
    refined[problem.rows, problem.cols] = solve_crf(problem, np.asarray(weights))
    return refined
