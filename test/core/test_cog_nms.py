"""Greedy 3D NMS: the array path the detector uses against the reference implementation."""

from __future__ import annotations

import numpy as np

from cog_ros.core.cog.detection import BestWindows, greedy_nms_arrays
from cog_ros.core.metrics.sunrgbd import nms_3d
from cog_ros.core.scene3d import Cuboid


def test_greedy_nms_matches_nms_3d() -> None:
    rng = np.random.default_rng(2)
    boxes = [
        Cuboid(
            'x',
            [*rng.uniform(0, 3, 2), 0.0],
            rng.uniform(0.5, 1.5, 3),
            rng.uniform(0, 6),
            float(s),
        )
        for s in np.sort(rng.uniform(size=60))[::-1]
    ]
    reference = nms_3d(boxes, iou_threshold=0.25).tolist()
    arrays = (
        np.array([b.center_m for b in boxes]),
        np.array([b.size_m for b in boxes]),
        np.array([b.yaw_rad for b in boxes]),
    )
    assert greedy_nms_arrays(*arrays, iou_threshold=0.25, limit=1000) == reference
    assert greedy_nms_arrays(*arrays, iou_threshold=0.25, limit=3) == reference[:3]
    best = BestWindows(1000)  # the array path detection uses
    for b in boxes:
        best.offer(np.array([b.score]), b.center_m[None], b.size_m, b.yaw_rad)
    kept = best.kept('x', iou_threshold=0.25, limit=1000)
    assert [b.score for b in kept] == [boxes[i].score for i in reference]


def test_best_windows_keeps_the_best_of_all_offers() -> None:
    """Offered in many small grids (the pool fills, its floor then drops worse windows early)
    or all at once: the same best windows, in score order."""
    rng = np.random.default_rng(5)
    scores = rng.normal(size=3000)
    centers = rng.uniform(0, 5, (3000, 3))
    chunked, whole = BestWindows(100), BestWindows(100)
    for lo in range(0, 3000, 70):
        chunked.offer(scores[lo : lo + 70], centers[lo : lo + 70], np.ones(3), 0.0)
    whole.offer(scores, centers, np.ones(3), 0.0)
    for pool in (chunked, whole):
        pool._trim()
        np.testing.assert_array_equal(pool.scores, np.sort(scores)[::-1][:100])
    assert chunked.floor == whole.floor == np.sort(scores)[::-1][99]
    np.testing.assert_array_equal(chunked.centers, whole.centers)
