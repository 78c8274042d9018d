"""Images too small for DIS optical flow are a clear InputError, not an OpenCV exception."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from cog_ros.core.errors import InputError
from cog_ros.core.scene_flow.baseline import (
    DIS_MIN_SIDE_PX,
    compute_optical_flow,
    flow_size_problem,
)
from cog_ros.core.scene_flow.params import FlowParams


@pytest.mark.parametrize(('height', 'width'), [(1, 1), (11, 40), (40, 11), (5, 5)])
def test_small_images_are_refused_by_dis(height: int, width: int) -> None:
    image = np.random.default_rng(0).integers(0, 255, (height, width, 3), dtype=np.uint8)
    with pytest.raises(InputError, match=f'too small for DIS .* >= {DIS_MIN_SIDE_PX} px'):
        compute_optical_flow(image, image, params=FlowParams())


def test_the_smallest_accepted_size_works_and_other_methods_have_no_limit() -> None:
    rng = np.random.default_rng(1)
    image = rng.integers(0, 255, (DIS_MIN_SIDE_PX, DIS_MIN_SIDE_PX, 3), dtype=np.uint8)
    assert compute_optical_flow(image, image, params=FlowParams()).shape == (12, 12, 2)
    farneback = replace(FlowParams(), method='farneback')
    assert flow_size_problem((3, 3), farneback) is None
    tiny = image[:3, :3].copy()
    assert compute_optical_flow(tiny, tiny, params=farneback).shape == (3, 3, 2)
