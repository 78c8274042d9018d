"""Object-layout features of the second-stage layout (thesis §3.5.2, "to model the second-stage
layout candidates").

For every layout hypothesis M_k with first-stage layout score z'_k and, per category c, the
most confident detected box B_c (confidence z_c): D = the distance of B_c's centre to the
nearest wall of M_k (metres, in the floor plane) and A = the angle between B_c's yaw and that
wall. Per category, 37 values:

    RBF(D) (centres 0..5 m step 0.5, σ 0.5), RBF(D) · z'_k, RBF(D) · z_c,
    |cos A|, |cos A| · z'_k, |cos A| · z_c, z'_k − z_c,

zeros for a category without a box. Appended to the Manhattan-voxel features, an S-SVM over
both learns where rooms put their furniture (beds and dressers against walls, sofas facing
them).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from cog_ros.core.errors import InputError
from cog_ros.core.layout.hypotheses import LayoutHypotheses
from cog_ros.core.scene3d import Cuboid

# cog_detector publishes confidences with 2 decimals (its marker labels): the context is built
# from them at that precision everywhere (training, evaluation, layout_node), so all see the same.
SCORE_DECIMALS = 2
RBF_CENTRES_M = np.arange(0.0, 5.0 + 1e-9, 0.5)
RBF_SIGMA_M = 0.5
PER_CATEGORY = 3 * len(RBF_CENTRES_M) + 4


@dataclass(frozen=True, slots=True, eq=False)
class ObjectContext:
    """The best box of each of ``categories`` in a frame: ``present`` (C,) bool, floor-plane
    centres ``xy_m`` (C, 2), ``yaw_rad`` (C,) and confidences ``score`` (C,)."""

    categories: tuple[str, ...]
    present: np.ndarray
    xy_m: np.ndarray
    yaw_rad: np.ndarray
    score: np.ndarray

    @classmethod
    def of(cls, boxes: Sequence[Cuboid], categories: Sequence[str]) -> ObjectContext:
        """The most confident box per category among ``boxes`` (upright frame, z up), its
        confidence at the published precision (``SCORE_DECIMALS``)."""
        names = tuple(categories)
        present = np.zeros(len(names), bool)
        xy, yaw, score = np.zeros((len(names), 2)), np.zeros(len(names)), np.zeros(len(names))
        for box in boxes:
            if box.category not in names:
                continue
            c = names.index(box.category)
            confidence = round(float(box.score), SCORE_DECIMALS)
            if not present[c] or confidence > score[c]:
                present[c], score[c] = True, confidence
                xy[c], yaw[c] = box.center_m[:2], box.yaw_rad
        return cls(names, present, xy, yaw, score)

    def arrays(self) -> dict[str, np.ndarray]:
        return {'present': self.present, 'xy_m': self.xy_m, 'yaw_rad': self.yaw_rad,
                'score': self.score}  # fmt: skip


def object_feature_dim(categories: Sequence[str]) -> int:
    return PER_CATEGORY * len(categories)


def object_layout_features(
    hyps: LayoutHypotheses,
    first_scores: np.ndarray,
    objects: ObjectContext,
    rows: np.ndarray | None = None,
) -> np.ndarray:
    """(K, 37·C) float64 features (module doc) of the hypotheses ``rows`` (default all), given
    their first-stage scores ``first_scores`` (K,)."""
    rows = np.arange(len(hyps)) if rows is None else np.asarray(rows)
    if first_scores.shape != (len(hyps),):
        raise InputError(
            f'first_scores: expected one per hypothesis ({len(hyps)}), got {first_scores.shape}'
        )
    theta = hyps.yaw_rad[rows]
    z_layout = first_scores[rows][:, None]
    side = np.stack([np.sin(theta), -np.cos(theta)], axis=-1)  # (R, 2)
    forward = np.stack([np.cos(theta), np.sin(theta)], axis=-1)
    out = np.zeros((len(rows), object_feature_dim(objects.categories)))
    for c in np.flatnonzero(objects.present):
        u = side @ objects.xy_m[c]
        v = forward @ objects.xy_m[c]
        gaps = np.abs(
            np.stack(
                [u - hyps.u0_m[rows], hyps.u1_m[rows] - u, v - hyps.v0_m[rows],
                 hyps.v1_m[rows] - v], axis=-1,
            )
        )  # fmt: skip
        nearest = np.argmin(gaps, axis=-1)
        distance = gaps[np.arange(len(rows)), nearest][:, None]
        relative = objects.yaw_rad[c] - theta
        # u-walls run along the forward axis, v-walls along the side axis.
        cosine = np.where(nearest < 2, np.abs(np.cos(relative)), np.abs(np.sin(relative)))[:, None]
        rbf = np.exp(-((distance - RBF_CENTRES_M[None, :]) ** 2) / (2 * RBF_SIGMA_M**2))
        z = objects.score[c]
        block = np.concatenate(
            [rbf, rbf * z_layout, rbf * z, cosine, cosine * z_layout, cosine * z, z_layout - z],
            axis=1,
        )
        out[:, c * PER_CATEGORY : (c + 1) * PER_CATEGORY] = block
    return out
