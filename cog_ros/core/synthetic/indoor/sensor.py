"""Sensor models: rendered geometry -> SUN-RGB-D-like depth (mm) and RGB (uint8).

Depth (parameters per sensor in ``camera.py``):

* no return where the surface is not seen from every sensor viewpoint (projector / IR-camera
  shadow bands next to object edges), outside [min, max] range (fading out in blobs over the
  last 15 % of the range), at grazing incidence (|cos| < ``grazing_cos``, and partly just
  above it), on glass, and, with a probability growing as the near-infrared reflectance
  drops, on dark or glossy surfaces; random dropouts at depth discontinuities;
* structured light (kv1, xtion): axial noise sigma_z(z) = a + b (z - z0)² (half white, half
  spatially correlated over ~3 px, like the 9x9 correlation window), growing at grazing
  angles, then disparity quantised to 1/8 px at the sensor's focal length and baseline;
* time of flight (kv2): sigma_z = a + b z², millimetre steps, *flying pixels* at depth edges
  (a mix of foreground and background depth);
* active stereo (realsense): sigma_z = z² sigma_d / (f b), disparity quantised to 1/32 px.

RGB: exposure normalised on the 97th percentile of lit pixels, vignetting, mild optical blur,
shot + read noise, white-balance jitter, sRGB encoding (the writer then stores JPEG).
"""

from __future__ import annotations

import cv2
import numpy as np
from scipy.special import ndtr

from cog_ros.core.synthetic.indoor.camera import SensorSpec
from cog_ros.core.synthetic.indoor.render import RenderedView

_EDGE_REL_JUMP = 0.04
_SPECKLE_DROPOUT = 0.004


def _depth_edges(depth_m: np.ndarray) -> np.ndarray:
    """Pixels whose 3x3 neighbourhood spans a relative depth jump (or touches no-hit)."""
    filled = np.where(np.isfinite(depth_m), depth_m, 1e3).astype(np.float32)
    kernel = np.ones((3, 3), np.uint8)
    hi, lo = cv2.dilate(filled, kernel), cv2.erode(filled, kernel)
    return (hi - lo) > _EDGE_REL_JUMP * lo


def _blobs(shape: tuple[int, int], rng: np.random.Generator, sigma_px: float) -> np.ndarray:
    """Spatially correlated uniform(0, 1) field (holes come in blobs, not salt noise)."""
    field = cv2.GaussianBlur(rng.standard_normal(shape).astype(np.float32), (0, 0), sigma_px)
    field /= max(float(field.std()), 1e-6)
    return ndtr(field)


def _correlated_noise(shape: tuple[int, int], rng: np.random.Generator) -> np.ndarray:
    white = rng.standard_normal(shape).astype(np.float32)
    smooth = cv2.GaussianBlur(rng.standard_normal(shape).astype(np.float32), (0, 0), 1.5)
    smooth /= max(float(smooth.std()), 1e-6)
    return (white + smooth) / np.sqrt(2.0)


def simulate_depth(view: RenderedView, sensor: SensorSpec, rng: np.random.Generator) -> np.ndarray:
    """(H, W) uint16 depth in millimetres, 0 = missing (see module docstring).

    Quantisation uses the native sensor's IR focal length and baseline, also when the image
    was rendered at a reduced size.
    """
    z = view.depth_m.astype(np.float64)
    hit = np.isfinite(z)
    z = np.where(hit, z, 0.0)
    valid = hit & view.sensor_visible & (z >= sensor.min_range_m) & (z <= sensor.max_range_m)
    valid &= view.cos_incidence >= sensor.grazing_cos
    # weak returns lose depth in blobs: dark/glossy surfaces, the last 15 % of the range and
    # incidence within 0.15 (in cos) of the grazing limit
    p_dark = np.clip((0.3 - view.ir) / 0.3, 0.0, 1.0) * 0.95
    p_far = np.clip((z - 0.85 * sensor.max_range_m) / (0.15 * sensor.max_range_m), 0.0, 1.0)
    p_graze = np.clip((sensor.grazing_cos + 0.15 - view.cos_incidence) / 0.15, 0.0, 1.0) * 0.7
    valid &= _blobs(z.shape, rng, 2.0) >= np.maximum(np.maximum(p_dark, p_far), p_graze)
    valid &= rng.random(z.shape) >= _SPECKLE_DROPOUT
    edges = _depth_edges(view.depth_m)
    grazing = 1.0 / np.sqrt(np.maximum(view.cos_incidence, 0.3))
    noise = _correlated_noise(z.shape, rng)
    if sensor.technology == 'tof':
        sigma = (sensor.noise_a_m + sensor.noise_b_per_m * z**2) * grazing
        out = z + sigma * noise
        # flying pixels: mix with the farthest/nearest neighbour at edges
        far = cv2.dilate(np.where(hit, z, 0).astype(np.float32), np.ones((3, 3), np.uint8))
        fly = edges & (rng.random(z.shape) < 0.5)
        alpha = rng.random(z.shape)
        out = np.where(fly, alpha * out + (1 - alpha) * far, out)
        valid &= ~(edges & ~fly & (rng.random(z.shape) < sensor.edge_dropout))
        out = np.round(out * 1000.0) / 1000.0
    else:
        fb = sensor.ir_focal_px * sensor.baseline_m
        if sensor.technology == 'structured_light':
            sigma = sensor.noise_a_m + sensor.noise_b_per_m * (z - sensor.noise_z0_m) ** 2
        else:
            sigma = z**2 * sensor.disparity_sigma_px / fb
        out = z + sigma * grazing * noise
        valid &= ~(edges & (rng.random(z.shape) < sensor.edge_dropout))
        with np.errstate(divide='ignore', invalid='ignore'):
            disparity = fb / out
            step = sensor.disparity_step_px
            out = fb / (np.round(disparity / step) * step)
    valid &= np.isfinite(out) & (out > 0)
    mm = np.where(valid, np.round(out * 1000.0), 0.0)
    return np.clip(mm, 0, 65535).astype(np.uint16)


def true_depth_mm(view: RenderedView) -> np.ndarray:
    """(H, W) uint16 noise-free depth in mm of every hit (0 = no surface or > 65.5 m)."""
    z = np.where(np.isfinite(view.depth_m), view.depth_m * 1000.0, 0.0)
    mm = np.round(z)
    return np.where(mm > 65535, 0, mm).astype(np.uint16)


def simulate_rgb(view: RenderedView, rng: np.random.Generator) -> np.ndarray:
    """(H, W, 3) uint8 sRGB image of the rendered radiance (see module docstring)."""
    rad = view.radiance.astype(np.float64)
    lum = rad.mean(axis=2)
    lit = lum[~view.emissive & (lum > 0)]
    ref = float(np.percentile(lit, 97)) if lit.size else 1.0
    img = rad * (rng.uniform(0.75, 0.95) / max(ref, 1e-6))
    img *= 1.0 + rng.normal(0, 0.04, 3)  # white balance
    h, w = lum.shape
    v, u = np.mgrid[0:h, 0:w]
    r2 = ((u - w / 2) ** 2 + (v - h / 2) ** 2) / ((w / 2) ** 2 + (h / 2) ** 2)
    img *= (1.0 - rng.uniform(0.1, 0.3) * r2)[..., None]
    img = cv2.GaussianBlur(img.astype(np.float32), (0, 0), rng.uniform(0.4, 0.8))
    img = np.clip(img, 0.0, None)
    img = img + np.sqrt(0.00005 + 0.0015 * img) * rng.standard_normal(img.shape)
    img = np.clip(img, 0.0, 1.0)
    srgb = np.where(img <= 0.0031308, 12.92 * img, 1.055 * np.power(img, 1 / 2.4) - 0.055)
    return np.clip(np.round(srgb * 255.0), 0, 255).astype(np.uint8)
