"""Precision-recall curve pictures of 3D detection (one category over all frames).

Drawn with matplotlib's object API on an Agg canvas (no pyplot, no global figure state) and
returned as (H, W, 3) uint8 RGB arrays, like :mod:`cog_ros.core.render`.
"""

from __future__ import annotations

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from cog_ros.core.errors import InputError
from cog_ros.core.metrics.sunrgbd import APResult
from cog_ros.core.render_detection import box_color


def pr_curve_image(
    result: APResult,
    *,
    iou_threshold: float = 0.25,
    width_px: int = 480,
    height_px: int = 400,
) -> np.ndarray:
    """Precision vs recall of one category over all frames (detections by descending
    confidence), its right-max envelope (the AP integrand) and the AP in the title.

    Args:
        result: :func:`cog_ros.core.metrics.sunrgbd.average_precision` of the category.
        iou_threshold: the threshold ``result`` was computed at (for the title).
        width_px, height_px: picture size.

    Returns:
        (height_px, width_px, 3) uint8.
    """
    if width_px < 100 or height_px < 100:
        raise InputError(f'PR curve size: expected >= 100 x 100, got {width_px} x {height_px}')
    figure = Figure(figsize=(width_px / 100, height_px / 100), dpi=100)
    canvas = FigureCanvasAgg(figure)
    axes = figure.add_subplot()
    color = np.array(box_color(result.category)) / 255 * 0.8
    tp = int(np.sum(result.is_tp))
    if result.num_gt == 0:
        title = f'{result.category}: no ground truth'
        axes.text(0.5, 0.5, 'no ground-truth boxes', ha='center', va='center')
    else:
        title = f'{result.category}: AP {100 * result.ap:.1f} % (3D IoU ≥ {iou_threshold:g})'
        if len(result.recall):
            recall = np.concatenate([[0.0], result.recall])
            precision = np.concatenate([[result.precision[0]], result.precision])
            envelope = np.maximum.accumulate(precision[::-1])[::-1]
            axes.fill_between(recall, envelope, step='post', color=color, alpha=0.15, lw=0)
            axes.step(recall, envelope, where='post', color=color, lw=1, ls='--', label='envelope')
            axes.plot(
                result.recall, result.precision, '.-', color=color, lw=1.5, ms=4, label='P(R)'
            )
            axes.legend(loc='upper right', fontsize=8)
    axes.set_title(title, fontsize=10)
    axes.set_xlabel(f'recall ({tp} of {result.num_gt} GT boxes found)', fontsize=9)
    axes.set_ylabel(f'precision ({len(result.scores)} detections)', fontsize=9)
    axes.set_xlim(0.0, 1.0)
    axes.set_ylim(0.0, 1.02)
    axes.grid(True, alpha=0.3)
    figure.tight_layout()
    canvas.draw()
    rgba = np.asarray(canvas.buffer_rgba())
    return np.ascontiguousarray(rgba[..., :3])
