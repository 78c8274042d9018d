"""Boxes around (H, W) bool masks, shared by the stages that work on an object's crop."""

from __future__ import annotations

import numpy as np


def mask_box(
    mask: np.ndarray, margin_px: int, columns_margin_px: int | None = None
) -> tuple[slice, slice]:
    """Rows and columns of ``mask``'s bounding box grown by ``margin_px`` (the columns by
    ``columns_margin_px`` when given), clipped to the image. ``mask`` must not be empty."""
    ys, xs = np.nonzero(mask)
    h, w = mask.shape
    across = margin_px if columns_margin_px is None else columns_margin_px
    rows = slice(max(int(ys.min()) - margin_px, 0), min(int(ys.max()) + margin_px + 1, h))
    cols = slice(max(int(xs.min()) - across, 0), min(int(xs.max()) + across + 1, w))
    return rows, cols
