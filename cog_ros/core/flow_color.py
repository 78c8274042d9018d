"""Optical-flow colour coding in the style of the Middlebury benchmark (Baker et al., 2011).

Hue encodes the flow direction and saturation its magnitude: zero flow is white, flow of the
normalising magnitude is the fully saturated wheel colour, larger flow is the wheel colour
darkened to 75 %, and unknown flow (NaN) is black. Directions follow the Middlebury convention
in image coordinates (v down): right is red, down is yellow-orange, left is cyan, up is violet.
"""

from __future__ import annotations

import numpy as np

from cog_ros.core.errors import InputError, check_shape

# (number of wheel entries, start colour) of the six hue ramps of the Middlebury wheel; each
# ramp goes linearly from its start colour to the next ramp's start colour.
_RAMPS = (
    (15, (1.0, 0.0, 0.0)),  # red -> yellow
    (6, (1.0, 1.0, 0.0)),  # yellow -> green
    (4, (0.0, 1.0, 0.0)),  # green -> cyan
    (11, (0.0, 1.0, 1.0)),  # cyan -> blue
    (13, (0.0, 0.0, 1.0)),  # blue -> magenta
    (6, (1.0, 0.0, 1.0)),  # magenta -> red
)
_ROBUST_PERCENTILE = 99.0
_OVERFLOW_DIM = 0.75


def color_wheel() -> np.ndarray:
    """(55, 3) float64 RGB in [0, 1]: the periodic hue wheel, entry 0 is pure red."""
    parts = []
    for i, (count, start) in enumerate(_RAMPS):
        end = np.array(_RAMPS[(i + 1) % len(_RAMPS)][1])
        t = (np.arange(count) / count)[:, None]
        parts.append((1 - t) * np.array(start) + t * end)
    return np.vstack(parts)


def robust_max_flow_px(flow: np.ndarray) -> float:
    """The 99th percentile of the finite flow magnitudes (1.0 when there are none or all are 0)."""
    magnitude = np.hypot(flow[..., 0], flow[..., 1])
    finite = magnitude[np.isfinite(magnitude)]
    if finite.size == 0:
        return 1.0
    value = float(np.percentile(finite, _ROBUST_PERCENTILE))
    return value if value > 0 else 1.0


def flow_to_color(flow: np.ndarray, *, max_flow_px: float | None = None) -> np.ndarray:
    """Colour-code (H, W, 2) flow (u, v in pixels) as (H, W, 3) uint8 RGB.

    Args:
        flow: (H, W, 2) float flow; a pixel with a non-finite component is unknown (black).
        max_flow_px: magnitude mapped to full saturation; default the robust maximum
            (``robust_max_flow_px``) of this field.
    """
    flow = np.asarray(flow)
    check_shape('flow', flow, (None, None, 2))
    if flow.dtype.kind != 'f':
        raise InputError(f'flow: expected a float dtype, got {flow.dtype.name}')
    if max_flow_px is None:
        max_flow_px = robust_max_flow_px(flow)
    elif not max_flow_px > 0:
        raise InputError(f'max_flow_px must be positive, got {max_flow_px}')
    u = flow[..., 0].astype(np.float32)
    v = flow[..., 1].astype(np.float32)
    known = np.isfinite(u) & np.isfinite(v)
    u[~known] = 0
    v[~known] = 0
    radius = (np.hypot(u, v) / np.float32(max_flow_px))[..., None]

    wheel = color_wheel().astype(np.float32)
    n = len(wheel)
    # Position on the wheel in [0, n]: 0 (red) for flow pointing right, increasing clockwise on
    # screen (v points down).
    position = np.arctan2(-v, -u) * np.float32(n / (2 * np.pi)) + np.float32(n / 2)
    lower = position.astype(np.intp)
    frac = (position - lower)[..., None]
    lower %= n
    low_colour = wheel[lower]
    hue = low_colour + frac * (wheel[(lower + 1) % n] - low_colour)

    colour = np.where(radius <= 1, 1 - radius * (1 - hue), hue * np.float32(_OVERFLOW_DIM))
    colour *= known[..., None]
    np.clip(colour, 0, 1, out=colour)
    return (colour * 255 + 0.5).astype(np.uint8)


def flow_color_legend(size_px: int = 151) -> np.ndarray:
    """(size, size, 3) uint8 RGB disc showing the coding of flow up to 1 (black outside)."""
    if size_px < 3:
        raise InputError(f'size_px must be >= 3, got {size_px}')
    centre = (size_px - 1) / 2
    v, u = np.mgrid[0:size_px, 0:size_px].astype(np.float64)
    flow = np.stack([(u - centre) / centre, (v - centre) / centre], axis=-1)
    flow[np.hypot(flow[..., 0], flow[..., 1]) > 1] = np.nan
    return flow_to_color(flow, max_flow_px=1.0)
