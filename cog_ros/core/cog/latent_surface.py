"""Latent support surfaces of large objects (thesis §3.3.2): features, scoring, CCCP training.

A box B of a large category gets a latent support-surface height h: one of ``slices`` (7)
equal vertical slices of B. Its features are::

    φ(I, B, h) = [z(B), φ_surface(I, B, h), one-hot(h), 1]

``z(B) = w_cuboid · φ_cuboid(I, B)`` is the pre-trained first-stage score (COG, point density,
normals and view-to-camera in n×n×n cells, :mod:`cog_ros.core.cog.descriptor`); φ_surface is
the h-th horizontal slice from the bottom of B divided into n×n×``slices`` cells (the same
35 channels per cell); the empty output has φ = 0. Score ``max_h w · φ(I, B, h)``, and the
argmax h is the box's inferred support surface.

Deviation from the thesis, which learns every weight jointly over all sliding windows: the
latent stage rescores the first stage's best boxes (the sliding search's NMS survivors), and
φ_cuboid enters through ``z`` with one learned scale (its 7572 weights stay the pre-trained
ones) — so training and inference cost a few dozen boxes per frame instead of millions of
windows.

Training (:func:`train_latent_surface`) is the latent structural SVM of Yu and Joachims solved
by CCCP: impute every ground-truth box's h under the current weights (the concave part), then
solve the convex n-slack S-SVM with those imputations by BCFW (:mod:`cog_ros.core.cog.ssvm`);
repeat until no imputation changes. Label space of an example: its candidates × every h, the
empty output, and the ground truth at its imputed h. Loss (Eq. 3.2, independent of h): a
candidate of a positive example ``1 − IoU · (1 + cos Δθ) / 2``, the empty output 1; every
candidate of a negative example (a frame without the category) 1, the empty output 0.
Initialisation as the thesis: ``z`` scale 1, the surface weights the centre slice of the
pre-trained cell weights, the height indicator weights uniform in [0, 1] from ``rng``.
With ``centre`` (default: the first stage as it is, :func:`neutral_surface`) the regulariser is
``λ/2 ‖w − centre‖²`` instead of ``λ/2 ‖w‖²``: a few hundred frames then move the pre-trained
detector only where they support it (solved as the S-SVM in ``v = w − centre`` with the losses
offset by ``centre · ψ``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from cog_ros.core.cog.descriptor import cuboid_cells
from cog_ros.core.cog.params import CELL_CHANNELS, CogParams
from cog_ros.core.cog.scene_features import SceneFeatures
from cog_ros.core.cog.ssvm import SsvmExample, train_ssvm
from cog_ros.core.errors import InputError
from cog_ros.core.scene3d import Cuboid

SURFACE_SLICES = 7


def surface_dim(cells_per_axis: int, slices: int = SURFACE_SLICES) -> int:
    """Length of φ(I, B, h): z, one slice's cells, the height one-hot, the bias."""
    return 1 + cells_per_axis**2 * CELL_CHANNELS + slices + 1


@dataclass(frozen=True, slots=True, eq=False)
class LatentSurface:
    """The latent support-surface weights of one category (module docstring).

    Attributes:
        w: (surface_dim,) float64 ``[z scale, slice cell weights, height weights, bias]``.
        slices: number of candidate surface heights.
    """

    w: np.ndarray
    slices: int = SURFACE_SLICES

    def __post_init__(self) -> None:
        w = np.array(self.w, np.float64).reshape(-1)
        if self.slices < 1:
            raise InputError(f'slices: expected >= 1, got {self.slices}')
        cells = (len(w) - 2 - self.slices) / CELL_CHANNELS
        n = math.isqrt(max(int(cells), 0))
        if n < 1 or n * n * CELL_CHANNELS != len(w) - 2 - self.slices:
            raise InputError(
                f'latent surface w: expected 2 + {self.slices} + n² · {CELL_CHANNELS} weights, '
                f'got {len(w)}'
            )
        if not np.all(np.isfinite(w)):
            raise InputError('latent surface w: expected finite weights')
        w.setflags(write=False)
        object.__setattr__(self, 'w', w)

    @property
    def cells_per_axis(self) -> int:
        return math.isqrt((len(self.w) - 2 - self.slices) // CELL_CHANNELS)


def surface_slices(
    scene: SceneFeatures,
    boxes: Sequence[Cuboid],
    *,
    params: CogParams = CogParams(),
    slices: int = SURFACE_SLICES,
) -> np.ndarray:
    """(M, slices, n² · 35) float32: φ_surface of every box at every height, bottom first."""
    n = params.cells_per_axis
    cells = cuboid_cells(scene, boxes, (n, n, slices), params=params)
    m = len(cells)
    out = cells.reshape(m, n, n, slices, CELL_CHANNELS).transpose(0, 3, 1, 2, 4)
    return np.ascontiguousarray(out.reshape(m, slices, n * n * CELL_CHANNELS))


def surface_phi(z: float, slices: np.ndarray) -> np.ndarray:
    """(slices, surface_dim) φ(I, B, h) of one box for every h (module docstring)."""
    count = len(slices)
    return np.hstack(
        [np.full((count, 1), z), slices.astype(np.float64), np.eye(count), np.ones((count, 1))]
    )


def surface_scores(
    z: np.ndarray, slices: np.ndarray, model: LatentSurface
) -> tuple[np.ndarray, np.ndarray]:
    """((M,) ``max_h w · φ``, (M,) argmax h) of M boxes with first-stage scores ``z`` and
    :func:`surface_slices` ``slices``."""
    z = np.asarray(z, np.float64).reshape(-1)
    if (
        slices.shape[:2] != (len(z), model.slices)
        or slices.shape[2] != len(model.w) - 2 - model.slices
    ):
        raise InputError(
            f'surface slices: expected ({len(z)}, {model.slices}, '
            f'{len(model.w) - 2 - model.slices}), got {slices.shape}'
        )
    w = model.w
    d = slices.shape[2]
    per_h = slices.astype(np.float64) @ w[1 : 1 + d] + w[1 + d : 1 + d + model.slices]
    best = per_h.argmax(axis=1) if len(z) else np.zeros(0, np.int64)
    scores = w[0] * z + w[-1] + (per_h[np.arange(len(z)), best] if len(z) else 0.0)
    return np.asarray(scores, np.float64), best


def support_height_m(box: Cuboid, h: int, slices: int = SURFACE_SLICES) -> float:
    """Height of surface slice ``h`` of ``box`` (its middle), upright frame."""
    bottom = float(box.center_m[2] - box.size_m[2] / 2)
    return bottom + (h + 0.5) * float(box.size_m[2]) / slices


def neutral_surface(cells_per_axis: int, slices: int = SURFACE_SLICES) -> LatentSurface:
    """The weights that score every box with its first-stage ``z`` (scale 1, the rest 0)."""
    w = np.zeros(surface_dim(cells_per_axis, slices))
    w[0] = 1.0
    return LatentSurface(w, slices)


def initial_surface(
    cuboid_w: np.ndarray,
    params: CogParams,
    *,
    rng: np.random.Generator,
    slices: int = SURFACE_SLICES,
) -> LatentSurface:
    """The thesis' initialisation from the pre-trained first-stage weights (module docstring);
    for an even n the centre slice is the mean of the two middle cell layers."""
    n = params.cells_per_axis
    cells = np.asarray(cuboid_w, np.float64)[: n**3 * CELL_CHANNELS]
    cells = cells.reshape(n, n, n, CELL_CHANNELS)
    middle = cells[:, :, n // 2] if n % 2 else cells[:, :, n // 2 - 1 : n // 2 + 1].mean(axis=2)
    w = np.concatenate([[1.0], middle.reshape(-1), rng.uniform(0.0, 1.0, slices), [0.0]])
    return LatentSurface(w, slices)


@dataclass(frozen=True, slots=True, eq=False)
class LatentExample:
    """One example of one category (module docstring).

    Attributes:
        candidate_z: (K,) first-stage scores of the frame's candidates of the category.
        candidate_slices: (K, slices, d) their :func:`surface_slices`.
        candidate_loss: (K,) Δ of each candidate (1 for a negative example).
        truth_z: the ground truth's first-stage score (None: negative example, truth empty).
        truth_slices: (slices, d) the ground truth's slices (None for a negative example).
    """

    candidate_z: np.ndarray
    candidate_slices: np.ndarray
    candidate_loss: np.ndarray
    truth_z: float | None = None
    truth_slices: np.ndarray | None = None

    @property
    def positive(self) -> bool:
        return self.truth_z is not None


def impute_heights(examples: Sequence[LatentExample], model: LatentSurface) -> np.ndarray:
    """(n,) the ground truth's best h under ``model`` per example (-1 for a negative one)."""
    out = np.full(len(examples), -1, np.int64)
    for i, ex in enumerate(examples):
        if ex.positive:
            assert ex.truth_slices is not None
            _, h = surface_scores(np.array([ex.truth_z]), ex.truth_slices[None], model)
            out[i] = int(h[0])
    return out


def _oracle(
    example: LatentExample, phi_true: np.ndarray
) -> Callable[[np.ndarray], tuple[np.ndarray, float]]:
    """Loss-augmented inference over the truth, the empty output and candidates × heights."""
    slices = example.candidate_slices.astype(np.float64)
    k, count, d = slices.shape
    empty = np.zeros(len(phi_true))

    def oracle(w: np.ndarray) -> tuple[np.ndarray, float]:
        best_phi, best_loss, best_value = empty, 0.0, 0.0  # a negative's truth: empty
        if example.positive:
            truth_value = float(phi_true @ w)
            best_phi, best_value = phi_true, truth_value
            if truth_value < 1.0:
                best_phi, best_loss, best_value = empty, 1.0, 1.0
        if k:
            per_h = slices @ w[1 : 1 + d] + w[1 + d : 1 + d + count]
            value = per_h + (w[0] * example.candidate_z + w[-1] + example.candidate_loss)[:, None]
            i, h = np.unravel_index(int(np.argmax(value)), value.shape)
            if value[i, h] > best_value:
                best_phi = surface_phi(float(example.candidate_z[i]), slices[i])[h]
                best_loss, best_value = float(example.candidate_loss[i]), float(value[i, h])
        return best_phi, best_loss

    return oracle


def _centred(
    oracle: Callable[[np.ndarray], tuple[np.ndarray, float]],
    centre: np.ndarray,
    phi_true: np.ndarray,
) -> Callable[[np.ndarray], tuple[np.ndarray, float]]:
    """The oracle of the S-SVM in ``v = w − centre``: the same argmax under ``centre + v``,
    its loss offset by ``− centre · (φ_true − φ̂)``."""

    def shifted(v: np.ndarray) -> tuple[np.ndarray, float]:
        phi_hat, loss = oracle(centre + v)
        return phi_hat, loss - float(centre @ (phi_true - phi_hat))

    return shifted


@dataclass(frozen=True, slots=True, eq=False)
class LatentTrainingResult:
    """Result of :func:`train_latent_surface`: the model, per CCCP round the imputed heights'
    histogram, how many changed, the final duality gap and BCFW epochs of the convex step."""

    model: LatentSurface
    rounds: list[dict]
    converged: bool


def train_latent_surface(
    examples: Sequence[LatentExample],
    initial: LatentSurface,
    *,
    lam: float,
    rounds: int,
    epochs: int,
    rng: np.random.Generator,
    gap_tolerance: float = 1e-3,
    centre: LatentSurface | None = None,
    on_round: Callable[[dict], None] | None = None,
) -> LatentTrainingResult:
    """CCCP on the latent S-SVM (module docstring), starting from ``initial``; at most
    ``rounds`` rounds of at most ``epochs`` BCFW epochs each; the regulariser pulls towards
    ``centre`` (None: :func:`neutral_surface`; pass zeros for the plain ``λ/2 ‖w‖²``).

    Raises:
        InputError: no example, or no positive one.
    """
    if not examples:
        raise InputError('latent surface training: expected examples, got none')
    if not any(ex.positive for ex in examples):
        raise InputError('latent surface training: expected at least one ground-truth box')
    model, dim = initial, len(initial.w)
    if centre is None:
        centre = neutral_surface(initial.cells_per_axis, initial.slices)
    if centre.w.shape != initial.w.shape or centre.slices != initial.slices:
        raise InputError('latent surface training: centre and initial weights differ in shape')
    heights = impute_heights(examples, model)
    log: list[dict] = []
    converged = False
    for r in range(1, rounds + 1):
        ssvm_examples = []
        for ex, h in zip(examples, heights):
            phi_true = (
                surface_phi(ex.truth_z, ex.truth_slices)[h] if ex.positive else np.zeros(dim)
            )
            ssvm_examples.append(
                SsvmExample(phi_true, _centred(_oracle(ex, phi_true), centre.w, phi_true))
            )
        result = train_ssvm(
            ssvm_examples, lam=lam, max_epochs=epochs, rng=rng, gap_tolerance=gap_tolerance
        )
        model = LatentSurface(centre.w + result.w, initial.slices)
        new_heights = impute_heights(examples, model)
        changed = int(np.sum(new_heights != heights))
        heights = new_heights
        entry = {
            'round': r,
            'epochs': int(result.epochs),
            'duality_gap': float(result.duality_gaps[-1]),
            'primal': float(result.primal[-1]),
            'heights_changed': changed,
            'height_histogram': np.bincount(heights[heights >= 0], minlength=initial.slices)
            .astype(int)
            .tolist(),
        }
        log.append(entry)
        if on_round is not None:
            on_round(entry)
        if changed == 0:
            converged = True
            break
    return LatentTrainingResult(model, log, converged)
