"""Stage 3 of the cascade: which pixels move independently of the camera, and whose optical flow
can be trusted (forward-backward consistency)."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from cog_ros.core.config import param
from cog_ros.core.scene_flow.baseline import warp_to_reference


@dataclass(frozen=True, slots=True)
class FusionParams:
    """Which pixels keep their optical flow instead of the ego-motion's rigid flow."""

    moving_residual_px: float = param(
        2.0, 'flow further than this from the rigid flow marks a moving pixel', (0.0, 1000.0)
    )
    forward_backward_px: float = param(
        1.0, 'a flow is trusted when forward + backward flow returns within this', (0.0, 1000.0)
    )
    moving_open_px: int = param(
        9, 'morphological opening of the moving mask (removes specks); 0 off', (0, 101)
    )


def forward_backward_error(forward: np.ndarray, backward: np.ndarray) -> np.ndarray:
    """(H, W) |f(p) + b(p + f(p))| in pixels (NaN where p + f(p) leaves the image)."""
    back_u = warp_to_reference(backward[..., 0], forward)
    back_v = warp_to_reference(backward[..., 1], forward)
    return np.hypot(forward[..., 0] + back_u, forward[..., 1] + back_v)


def motion_evidence(
    flow: np.ndarray, rigid: np.ndarray, fb_error: np.ndarray, params: FusionParams
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(trusted, explained, moving) pixels: flow that passes the forward-backward check; trusted
    flow within ``moving_residual_px`` of the rigid flow; trusted flow further from it, with
    specks opened away (see the module doc)."""
    with np.errstate(invalid='ignore'):
        residual = np.hypot(flow[..., 0] - rigid[..., 0], flow[..., 1] - rigid[..., 1])
        trusted = fb_error < params.forward_backward_px
        explained = trusted & (residual <= params.moving_residual_px)
        moving = trusted & (residual > params.moving_residual_px)
    if params.moving_open_px > 1:
        kernel = np.ones((params.moving_open_px, params.moving_open_px), np.uint8)
        moving = cv2.morphologyEx(moving.astype(np.uint8), cv2.MORPH_OPEN, kernel).astype(bool)
    return trusted, explained, moving


def moving_mask(
    flow: np.ndarray, rigid: np.ndarray, fb_error: np.ndarray, params: FusionParams
) -> np.ndarray:
    """Trusted flow that the ego-motion does not explain (see the module doc)."""
    return motion_evidence(flow, rigid, fb_error, params)[2]
