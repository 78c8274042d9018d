"""The second-stage cascade of context classifiers (thesis §3.2.3): ``z_i + z'_i``.

Every first-stage box gets a contextual score ``z'_i = w_c · ψ̂_i`` from a linear classifier of
its category ``c`` (the thesis' scalable option: "the performance of a linear SVM is only
slightly worse" than its RBF kernel) — or, with ``gammas`` in training and validation frames,
``w_c · [ψ̂_i, f_c(ψ̂_i)]`` with the RBF kernel's random Fourier features ``f_c`` of the
validation-chosen width γ_c (:mod:`cog_ros.core.cog.cascade_kernel`); ``ψ̂`` is ψ
(:mod:`cog_ros.core.cog.context`) standardised with the training set's mean and spread, so one
regulariser suits every feature. The
published score is ``z_i + z'_i``, mapped to a confidence by the cascade's own per-category
calibration (:mod:`cog_ros.core.cog.calibration`).

Training (:func:`train_cascade`) is the thesis' binary problem: a first-stage box is true when
its IoU with a ground-truth box of its category is at least 0.25 and it is that box's best
detection (:func:`cascade_labels`), false otherwise. Per category, ``loss`` 'logistic'
(default) fits ``w`` by L2-regularised logistic regression with ``z`` as a fixed offset
(:func:`fit_offset_logistic`), so σ(z + z') is itself a probability fitted on the training
frames — measured better than the hinge on held-out synthetic frames (``models/README.md``);
'hinge' is the thesis' binary SVM, solved by dual coordinate descent
(:func:`cog_ros.core.cog.binary_training.solve_binary_svm`), whose ``z + z'`` needs
``cog-ros calibrate cog --stage full``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from scipy.optimize import minimize

from cog_ros.core.cog.binary_training import solve_binary_svm
from cog_ros.core.cog.calibration import ScoreCalibration
from cog_ros.core.cog.cascade_kernel import (
    FourierFeatures,
    draw_fourier_features,
    rbf_features,
    validation_average_precision,
)
from cog_ros.core.cog.context import ContextFeatureParams, context_feature_dim, context_features
from cog_ros.core.config import param, to_flat
from cog_ros.core.errors import InputError
from cog_ros.core.geometry.cuboid_overlap import (
    cuboid_overlap_volume_matrix,
    cuboid_volumes,
    nms_3d,
)
from cog_ros.core.metrics.sunrgbd import cuboid_iou_matrix, normalize_category
from cog_ros.core.scene3d import Cuboid, RoomLayout


@dataclass(frozen=True, slots=True, eq=False)
class CascadeModel:
    """Per category ``c`` (row ``k`` of ``weights``): ``z' = weights[k] · ψ̂``, ``ψ̂ = (ψ − mean)
    / scale``; with ``fourier`` (R features), ``z' = weights[k] · [ψ̂, f(ψ̂; gammas[k])]``
    (:func:`~cog_ros.core.cog.cascade_kernel.rbf_features`; γ 0: linear).

    ``calibration`` maps ``z + z'`` of each category to a confidence; ``metadata`` records the
    training (free-form JSON)."""

    categories: tuple[str, ...]
    weights: np.ndarray
    mean: np.ndarray
    scale: np.ndarray
    feature_params: ContextFeatureParams = ContextFeatureParams()
    calibration: Mapping[str, ScoreCalibration] = field(default_factory=dict)
    metadata: Mapping[str, Any] = field(default_factory=dict)
    fourier: FourierFeatures | None = None
    gammas: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        categories = tuple(self.categories)
        dim = context_feature_dim(len(categories), self.feature_params)
        weights = np.asarray(self.weights, np.float64)
        mean, scale = np.asarray(self.mean, np.float64), np.asarray(self.scale, np.float64)
        gammas = tuple(float(g) for g in self.gammas) or (0.0,) * len(categories)
        if len(set(categories)) != len(categories) or not categories:
            raise InputError(f'cascade categories: expected distinct names, got {categories}')
        extra = 0 if self.fourier is None else self.fourier.count
        if (
            weights.shape != (len(categories), dim + extra)
            or mean.shape != (dim,)
            or scale.shape != (dim,)
        ):
            raise InputError(
                f'cascade: expected weights ({len(categories)}, {dim + extra}), mean and scale '
                f'({dim},), got {weights.shape}, {mean.shape}, {scale.shape}'
            )
        if self.fourier is not None and self.fourier.dim != dim:
            raise InputError(
                f'cascade: expected {dim}-dim fourier directions, got {self.fourier.dim}'
            )
        if len(gammas) != len(categories) or not all(g >= 0 for g in gammas):
            raise InputError(
                f'cascade gammas: expected {len(categories)} values >= 0, got {gammas}'
            )
        if self.fourier is None and any(gammas):
            raise InputError('cascade: an RBF width gamma > 0 needs fourier features')
        if not (np.all(np.isfinite(weights)) and np.all(np.isfinite(mean))):
            raise InputError('cascade: weights and mean must be finite')
        if not np.all(scale > 0):
            raise InputError('cascade: every feature scale must be > 0')
        unknown = sorted(set(self.calibration) - set(categories))
        if unknown:
            raise InputError(f'cascade calibration of {unknown}: not among {categories}')
        object.__setattr__(self, 'categories', categories)
        object.__setattr__(self, 'weights', weights)
        object.__setattr__(self, 'mean', mean)
        object.__setattr__(self, 'scale', scale)
        object.__setattr__(self, 'calibration', dict(self.calibration))
        object.__setattr__(self, 'gammas', gammas)

    def calibration_of(self, category: str) -> ScoreCalibration:
        return self.calibration.get(category, ScoreCalibration())


def cascade_scores(
    boxes: Sequence[Cuboid],
    model: CascadeModel,
    room: RoomLayout | None,
    context: Sequence[Cuboid] = (),
) -> np.ndarray:
    """(N,) second-stage scores ``z + z'`` of one frame's first-stage boxes (``score`` = raw
    S-SVM ``z``); ``context``: more of the frame's boxes, context only (not scored). Boxes of
    categories the cascade was not trained for keep ``z`` and are not context for the others
    (a model folder may hold more detectors than its cascade knows)."""
    z = np.array([b.score for b in boxes], np.float64)
    known = [i for i, b in enumerate(boxes) if b.category in model.categories]
    if not known:
        return z
    mine = [boxes[i] for i in known]
    around = [b for b in context if b.category in model.categories]
    psi = context_features(
        mine + around, model.categories, room, params=model.feature_params,
        rows=range(len(mine)),
    )  # fmt: skip
    rows = np.array([model.categories.index(b.category) for b in mine])
    out = z.copy()
    out[known] += contextual_scores((psi - model.mean) / model.scale, rows, model)
    return out


def contextual_scores(xs: np.ndarray, rows: np.ndarray, model: CascadeModel) -> np.ndarray:
    """(N,) ``z'`` of standardised ψ rows ``xs`` whose categories are ``model`` rows ``rows``."""
    out = np.zeros(len(xs))
    for k in np.unique(rows):
        sel = rows == k
        out[sel] = _category_scores(xs[sel], model.weights[k], model.gammas[k], model.fourier)
    return out


def _category_scores(
    xs: np.ndarray, w: np.ndarray, gamma: float, fourier: FourierFeatures | None
) -> np.ndarray:
    dim = xs.shape[1]
    out = xs @ w[:dim]
    if fourier is not None and gamma > 0:
        out = out + rbf_features(xs, gamma, fourier) @ w[dim:]
    return out


def rescored(
    boxes: Sequence[Cuboid], model: CascadeModel, room: RoomLayout | None
) -> list[Cuboid]:
    """The boxes with ``score`` = :func:`cascade_scores` (same order)."""
    scores = cascade_scores(boxes, model, room)
    return [replace(b, score=float(s)) for b, s in zip(boxes, scores)]


def cascade_labels(
    boxes: Sequence[Cuboid], truth: Sequence[Cuboid], *, iou_threshold: float = 0.25
) -> np.ndarray:
    """(N,) bool: box i is some ground-truth box's best detection of its category, with IoU
    >= ``iou_threshold`` (thesis §3.2.3)."""
    out = np.zeros(len(boxes), bool)
    categories = {normalize_category(b.category) for b in boxes}
    for category in categories:
        mine = [i for i, b in enumerate(boxes) if normalize_category(b.category) == category]
        gts = [g for g in truth if normalize_category(g.category) == category]
        if not gts:
            continue
        iou = cuboid_iou_matrix([boxes[i] for i in mine], gts)
        best = iou.argmax(axis=0)
        hit = iou[best, np.arange(len(gts))] >= iou_threshold
        out[np.asarray(mine)[best[hit]]] = True
    return out


CASCADE_LOSSES = ('logistic', 'hinge')


@dataclass(frozen=True, slots=True)
class CascadeTrainingParams:
    loss: str = param(
        'logistic',
        "'logistic': z' fitted so that sigmoid(z + z') is the probability of a true box; "
        "'hinge': the thesis' binary SVM on ψ",
    )
    lam: float = param(1e-3, 'L2 regulariser of each category classifier', (1e-9, 1e3))
    epochs: int = param(200, 'hinge: dual coordinate descent epochs (at most)', (1, 100000))
    tolerance: float = param(1e-3, 'hinge: stop at this projected-gradient spread', (0, 1))
    gammas: tuple[float, ...] = param(
        (),
        'RBF kernel widths (1 / standardised unit²) each category chooses among on validation '
        'frames, the linear classifier (0) included; empty: linear only',
    )
    fourier_features: int = param(512, 'random Fourier features of the RBF kernel', (1, 100000))
    validation_detections: int = param(
        5, "boxes per category and validation frame the choice's AP counts", (1, 1000)
    )

    def __post_init__(self) -> None:
        if self.loss not in CASCADE_LOSSES:
            raise InputError(f'loss: expected one of {CASCADE_LOSSES}, got {self.loss!r}')
        if not all(np.isfinite(g) and g >= 0 for g in self.gammas):
            raise InputError(f'gammas: expected values >= 0, got {self.gammas}')


def fit_offset_logistic(
    x: np.ndarray, y: np.ndarray, offset: np.ndarray, *, lam: float
) -> np.ndarray:
    """``w`` minimising mean log-loss of ``sigmoid(offset + x w)`` against ``y`` (bool) +
    ``lam``/2 ‖w[1:]‖² (column 0, the constant, is not regularised)."""
    target = np.asarray(y, np.float64)

    def objective(w: np.ndarray) -> tuple[float, np.ndarray]:
        logit = offset + x @ w
        loss = np.logaddexp(0.0, logit) - target * logit
        p = 0.5 * (1.0 + np.tanh(0.5 * logit))
        penalty = np.r_[0.0, w[1:]]
        value = float(loss.mean() + 0.5 * lam * penalty @ penalty)
        return value, x.T @ (p - target) / len(x) + lam * penalty

    result = minimize(objective, np.zeros(x.shape[1]), jac=True, method='L-BFGS-B')
    return np.asarray(result.x, np.float64)


@dataclass(frozen=True, slots=True)
class CascadeExamples:
    """ψ of first-stage boxes with their categories and true / false labels (any frames)."""

    features: np.ndarray
    categories: np.ndarray
    is_true: np.ndarray


def cascade_examples(
    frames: Sequence[tuple[Sequence[Cuboid], Sequence[Cuboid], RoomLayout | None]],
    categories: Sequence[str],
    *,
    feature_params: ContextFeatureParams = ContextFeatureParams(),
    iou_threshold: float = 0.25,
) -> CascadeExamples:
    """Examples from ``(first-stage boxes, ground truth, room)`` per frame."""
    dim = context_feature_dim(len(categories), feature_params)
    psi, cats, labels = [np.zeros((0, dim))], [], [np.zeros(0, bool)]
    for boxes, truth, room in frames:
        if not boxes:
            continue
        psi.append(context_features(boxes, categories, room, params=feature_params))
        cats += [b.category for b in boxes]
        labels.append(cascade_labels(boxes, truth, iou_threshold=iou_threshold))
    return CascadeExamples(np.vstack(psi), np.array(cats, dtype=object), np.concatenate(labels))


Frame = tuple[Sequence[Cuboid], Sequence[Cuboid], RoomLayout | None]


def train_cascade(
    examples: CascadeExamples,
    categories: Sequence[str],
    *,
    feature_params: ContextFeatureParams = ContextFeatureParams(),
    params: CascadeTrainingParams = CascadeTrainingParams(),
    validation: Sequence[Frame] = (),
    rng: np.random.Generator,
) -> CascadeModel:
    """One classifier per category on the standardised examples (module docstring). A
    category without both true and false examples gets zero weights (``z' = 0``). With
    ``params.gammas`` each category's kernel width is the one (or linear, 0) whose classifier
    gives the highest AP on the ``validation`` frames ``(first-stage boxes, truth, room)``
    (:func:`~cog_ros.core.cog.cascade_kernel.validation_average_precision`; ties: linear,
    then the smaller γ); ``metadata['validation_ap']`` holds every AP measured.

    Raises:
        InputError: no example at all, or several widths to choose among and no validation
            frame.
    """
    x = np.asarray(examples.features, np.float64)
    if not len(x):
        raise InputError('cascade training: no first-stage box in the training frames')
    widths = (0.0, *sorted(set(params.gammas) - {0.0}))
    choosing = len(widths) > 1
    if choosing and not validation:
        raise InputError('cascade training: choosing a kernel width needs validation frames')
    mean, scale = x.mean(axis=0), x.std(axis=0)
    constant = scale < 1e-9
    mean[constant], scale[constant] = 0.0, 1.0
    mean[0], scale[0] = 0.0, 1.0  # the bias feature stays 1
    xs = (x - mean) / scale
    fourier = None
    if choosing:
        fourier = draw_fourier_features(x.shape[1], params.fourier_features, rng=rng)
    held_out = [(boxes, truth) for boxes, truth, _ in validation] if choosing else []
    held_out_xs = [
        (context_features(boxes, categories, room, params=feature_params) - mean) / scale
        for boxes, _, room in (validation if choosing else ())
    ]
    weights = np.zeros((len(categories), x.shape[1] + (0 if fourier is None else fourier.count)))
    gammas = [0.0] * len(categories)
    counts, table = {}, {}
    for k, category in enumerate(categories):
        rows = examples.categories == category
        y = np.where(examples.is_true[rows], 1.0, -1.0)
        positives, negatives = int((y > 0).sum()), int((y < 0).sum())
        counts[category] = {'true': positives, 'false': negatives}
        if not positives or not negatives:
            continue
        mine, z = xs[rows], x[rows, 1]
        if not choosing:
            weights[k] = _fit_category(mine, y, z, params, rng)
            continue
        best = -np.inf
        for gamma in widths:
            if gamma > 0:
                w = _fit_category(np.hstack([mine, rbf_features(mine, gamma, fourier)]), y, z,
                                  params, rng)  # fmt: skip
            else:  # the kernel columns would be zeros: their weights stay 0
                w = np.r_[_fit_category(mine, y, z, params, rng), np.zeros(fourier.count)]
            ap = _held_out_ap(
                held_out, held_out_xs, category, w, gamma, fourier, params.validation_detections
            )
            table.setdefault(category, {})[f'{gamma:g}'] = (
                None if np.isnan(ap) else round(100 * ap, 2)
            )
            merit = -1.0 if np.isnan(ap) else ap  # no validation truth: the linear one stays
            if merit > best:
                best, weights[k], gammas[k] = merit, w, gamma
    metadata: dict[str, Any] = {'examples': counts, 'training': to_flat(params)}
    if table:
        metadata['validation_ap'] = table
    return CascadeModel(
        tuple(categories), weights, mean, scale, feature_params, metadata=metadata,
        fourier=fourier, gammas=tuple(gammas),
    )  # fmt: skip


def _fit_category(
    features: np.ndarray,
    y: np.ndarray,
    z: np.ndarray,
    params: CascadeTrainingParams,
    rng: np.random.Generator,
) -> np.ndarray:
    if params.loss == 'logistic':  # ψ's first-stage score z: the fixed offset of z + z'
        return fit_offset_logistic(features, y > 0, z, lam=params.lam)
    # C per example: the hinge sum averaged over examples, as λ/2‖w‖² + mean(loss).
    w, _ = solve_binary_svm(
        features,
        y,
        c=1.0 / (params.lam * len(y)),
        epochs=params.epochs,
        tolerance=params.tolerance,
        rng=rng,
    )
    return w


def _held_out_ap(
    frames: Sequence[tuple[Sequence[Cuboid], Sequence[Cuboid]]],
    frame_xs: Sequence[np.ndarray],
    category: str,
    w: np.ndarray,
    gamma: float,
    fourier: FourierFeatures | None,
    max_detections: int,
) -> float:
    """Validation AP of ``category`` rescored by ``w`` (module docstring of
    :mod:`cog_ros.core.cog.cascade_kernel`)."""
    scores = []
    for (boxes, _), xs in zip(frames, frame_xs):
        z = np.array([b.score for b in boxes], np.float64)
        mine = np.array([b.category == category for b in boxes], bool)
        if mine.any():
            z[mine] += _category_scores(xs[mine], w, gamma, fourier)
        scores.append(z)
    return validation_average_precision(frames, scores, category, max_detections=max_detections)


def second_stage(
    boxes: Sequence[Cuboid],
    model: CascadeModel,
    room: RoomLayout | None,
    *,
    max_detections: int,
    min_confidence: float,
    confidence: bool = True,
    first_confidence: np.ndarray | None = None,
    keep_first_stage: bool = False,
    context: Sequence[Cuboid] = (),
    nms_iou: float = 1.0,
    floor_inside: float = 1.0,
) -> list[Cuboid]:
    """The cascade's output for one frame's first-stage boxes (raw scores; ``context``: more of
    the frame's boxes, context only): rescored (:func:`cascade_scores`) and mapped to
    confidences by the cascade's calibration, per category (in first-appearance order) most
    confident first, a box overlapping a more confident one of its category by a 3D IoU above
    ``nms_iou`` dropped (the re-ranking can lift a box the first stage's NMS kept beside its
    best one), at most ``max_detections``, those below ``min_confidence`` dropped;
    ``score`` = that confidence (``confidence`` False: ``z + z'``). ``first_confidence`` (N,):
    the boxes' first-stage confidences — what a box of a category the cascade does not know
    keeps, and with ``keep_first_stage`` what every box keeps at least (so that the second
    stage re-ranks and adds but never drops a box the first stage alone would publish) —
    except a box lying with at least ``floor_inside`` of its volume inside a box of another
    category more confident than its first-stage confidence: there the cascade's doubt
    stands (a desk inside a confident bed).

    Raises:
        InputError: ``first_confidence`` missing while needed.
    """
    scores = cascade_scores(boxes, model, room, context)
    known = np.array([b.category in model.categories for b in boxes], bool)
    if first_confidence is None and (keep_first_stage or not np.all(known)):
        unknown = sorted({b.category for b, k in zip(boxes, known) if not k})
        raise InputError(
            'second stage: expected the first-stage confidences '
            + (f'(boxes of {unknown} pass through)' if unknown else '(keep_first_stage)')
        )
    conf = np.array(
        [model.calibration_of(b.category).confidence(s) for b, s in zip(boxes, scores)]
    )
    if first_confidence is not None:
        first = np.asarray(first_confidence, np.float64)
        conf = np.where(known, conf, first)
        if keep_first_stage:
            floored = np.maximum(conf, first)
            lifted = np.flatnonzero(first > conf)  # only there can the floor be withheld
            if floor_inside < 1.0 and len(lifted):
                inside = _inside_a_surer_box(boxes, lifted, floored, first, floor_inside)
                floored[lifted[inside]] = conf[lifted[inside]]
            conf = floored
    out: list[Cuboid] = []
    for category in dict.fromkeys(b.category for b in boxes):
        rows = [i for i, b in enumerate(boxes) if b.category == category]
        rows.sort(key=lambda i: (-conf[i], -scores[i]))
        rows = [i for i in rows if conf[i] >= min_confidence]
        if nms_iou < 1.0 and len(rows) > 1:
            order = -np.arange(len(rows), dtype=np.float64)  # keep the ranking above
            kept_rows = nms_3d([boxes[i] for i in rows], order, iou_threshold=nms_iou)
            rows = [rows[k] for k in kept_rows]
        kept = rows[:max_detections]
        out += [replace(boxes[i], score=float(conf[i] if confidence else scores[i])) for i in kept]
    return out


def _inside_a_surer_box(
    boxes: Sequence[Cuboid],
    rows: np.ndarray,
    confidence: np.ndarray,
    first: np.ndarray,
    share: float,
) -> np.ndarray:
    """(len(rows),) whether each box ``boxes[rows]`` lies with at least ``share`` of its volume
    inside a box of another category whose ``confidence`` exceeds the box's first-stage
    confidence ``first``."""
    mine = [boxes[i] for i in rows]
    inside = cuboid_overlap_volume_matrix(mine, boxes) / cuboid_volumes(mine)[:, None]
    cats = np.array([b.category for b in boxes])
    other = cats[rows][:, None] != cats[None, :]
    surer = confidence[None, :] > first[rows][:, None]
    return np.any((inside >= share) & other & surer, axis=1)
