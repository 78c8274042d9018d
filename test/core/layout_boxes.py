"""Hand-made layout hypotheses for the layout tests."""

from __future__ import annotations

import math

import numpy as np

from cog_ros.core.layout.hypotheses import LayoutHypotheses


def boxes_facing_y(*boxes: tuple[float, float, float, float]) -> LayoutHypotheses:
    """Boxes (u0, u1, v0, v1) of orientation 90° (forward +y, side +x), floor 0, ceiling 3."""
    b = np.array(boxes, np.float64)
    k = len(b)
    return LayoutHypotheses(
        np.full(k, math.pi / 2), np.zeros(k, np.int64), b[:, 0], b[:, 1], b[:, 2], b[:, 3],
        np.ones(k), 0.0, 3.0, 0.1,
    )  # fmt: skip
