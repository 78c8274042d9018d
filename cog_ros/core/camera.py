"""Pinhole and rectified-stereo camera value types (replacing image_geometry).

Conventions follow sensor_msgs/CameraInfo: ``k`` is the 3x3 intrinsic matrix of the raw image,
``p`` the 3x4 projection of the rectified image, ``r`` the rectification rotation, ``d`` the
distortion coefficients. Frames are optical: x right, y down, z forward, metres. For a horizontal
stereo pair the right camera has ``p[0, 3] = -fx * baseline_m``, the left one ``p[0, 3] = 0``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from cog_ros.core.errors import InputError, check_shape

# A focal length of a thousandth of a pixel (even a 1-px crop of a wide camera has more), or a
# matrix entry of 10^7 px, is no real camera; such values would only overflow the back-projection.
MIN_FOCAL_PX = 1e-3
MAX_MATRIX_ENTRY = 1e7


def _as_matrix(name: str, value: object, shape: tuple[int, int]) -> np.ndarray:
    array = np.asarray(value, dtype=np.float64).reshape(-1)
    if array.size != shape[0] * shape[1]:
        raise InputError(f'{name}: expected {shape[0] * shape[1]} values, got {array.size}')
    out = array.reshape(shape).copy()
    out.setflags(write=False)
    return out


@dataclass(frozen=True, slots=True, eq=False)
class PinholeCamera:
    """A calibrated pinhole camera.

    Attributes:
        width_px, height_px: image size in pixels.
        k: (3, 3) intrinsics of the (raw) image, pixels.
        p: (3, 4) projection matrix of the rectified image, pixels.
        r: (3, 3) rectification rotation.
        d: (N,) distortion coefficients (``plumb_bob``: k1 k2 t1 t2 k3).
        distortion_model: CameraInfo distortion model name.
    """

    width_px: int
    height_px: int
    k: np.ndarray
    p: np.ndarray
    r: np.ndarray = field(default_factory=lambda: np.eye(3))
    d: np.ndarray = field(default_factory=lambda: np.zeros(5))
    distortion_model: str = 'plumb_bob'

    def __post_init__(self) -> None:
        if self.width_px <= 0 or self.height_px <= 0:
            raise InputError(f'camera size must be positive, got {self.width_px}x{self.height_px}')
        object.__setattr__(self, 'k', _as_matrix('k', self.k, (3, 3)))
        object.__setattr__(self, 'p', _as_matrix('p', self.p, (3, 4)))
        object.__setattr__(self, 'r', _as_matrix('r', self.r, (3, 3)))
        d = np.asarray(self.d, dtype=np.float64).reshape(-1).copy()
        d.setflags(write=False)
        object.__setattr__(self, 'd', d)
        for name, matrix in (('k', self.k), ('p', self.p)):
            focal = (matrix[0, 0], matrix[1, 1])
            if matrix[2, 2] == 0 or min(focal) < MIN_FOCAL_PX:
                raise InputError(
                    f'{name} must have focal lengths >= {MIN_FOCAL_PX:g} px and {name}[2,2] != 0, '
                    f'got {matrix.tolist()}'
                )
            if np.abs(matrix).max() > MAX_MATRIX_ENTRY:
                raise InputError(
                    f'{name} has an entry beyond +-{MAX_MATRIX_ENTRY:g} (not a camera), '
                    f'got {matrix.tolist()}'
                )

    @classmethod
    def from_intrinsics(cls, k: np.ndarray, width_px: int, height_px: int) -> PinholeCamera:
        """An undistorted, unrectified camera: ``p = [k | 0]``."""
        k = _as_matrix('k', k, (3, 3))
        return cls(width_px=width_px, height_px=height_px, k=k, p=np.hstack([k, np.zeros((3, 1))]))

    @property
    def fx(self) -> float:
        return float(self.p[0, 0])

    @property
    def fy(self) -> float:
        return float(self.p[1, 1])

    @property
    def cx(self) -> float:
        return float(self.p[0, 2])

    @property
    def cy(self) -> float:
        return float(self.p[1, 2])

    @property
    def tx(self) -> float:
        """``p[0, 3]``: ``-fx * baseline`` for a right stereo camera, 0 for the left one."""
        return float(self.p[0, 3])

    def backproject(self, depth_m: np.ndarray) -> np.ndarray:
        """Back-project a (H, W) depth map along z (metres) to (H, W, 3) optical-frame points.

        Uses the rectified projection ``p`` (pixel centres at integer coordinates).
        Invalid depths (NaN, 0) give NaN points.
        """
        check_shape('depth_m', depth_m, (self.height_px, self.width_px))
        z = np.where(depth_m > 0, depth_m, np.nan).astype(np.float64)
        u, v = np.meshgrid(np.arange(self.width_px), np.arange(self.height_px))
        x = (u - self.cx) * z / self.fx
        y = (v - self.cy) * z / self.fy
        return np.stack([x, y, z], axis=-1)

    def project(self, points: np.ndarray) -> np.ndarray:
        """Project (..., 3) optical-frame points to (..., 2) pixel coordinates with ``p``."""
        if points.shape[-1] != 3:
            raise InputError(f'points: expected last dimension 3, got shape {points.shape}')
        z = points[..., 2]
        u = (self.fx * points[..., 0] + self.p[0, 3]) / z + self.cx
        v = (self.fy * points[..., 1] + self.p[1, 3]) / z + self.cy
        return np.stack([u, v], axis=-1)


@dataclass(frozen=True, slots=True, eq=False)
class StereoCamera:
    """A rectified horizontal stereo pair (left is the reference camera)."""

    left: PinholeCamera
    right: PinholeCamera

    def __post_init__(self) -> None:
        if (self.left.width_px, self.left.height_px) != (
            self.right.width_px,
            self.right.height_px,
        ):
            raise InputError(
                'stereo cameras must have the same size, got '
                f'{self.left.width_px}x{self.left.height_px} and '
                f'{self.right.width_px}x{self.right.height_px}'
            )
        if self.baseline_m <= 0:
            raise InputError(
                'right camera p[0,3] must be -fx*baseline < 0 (sensor_msgs/CameraInfo), got '
                f'p[0,3]={self.right.tx} with left p[0,3]={self.left.tx}'
            )

    @property
    def focal_px(self) -> float:
        return self.right.fx

    @property
    def baseline_m(self) -> float:
        """Baseline in metres from the right projection: ``-(tx_r - tx_l) / fx``."""
        return -(self.right.tx - self.left.tx) / self.right.fx

    def disparity_to_depth(self, disparity_px: np.ndarray) -> np.ndarray:
        """Depth along z in metres, ``f * B / d``; NaN where the disparity is not positive."""
        d = np.asarray(disparity_px, dtype=np.float64)
        with np.errstate(divide='ignore', invalid='ignore'):
            return np.where(d > 0, self.focal_px * self.baseline_m / d, np.nan)

    @classmethod
    def from_focal_baseline(
        cls,
        focal_px: float,
        baseline_m: float,
        cx: float,
        cy: float,
        width_px: int,
        height_px: int,
    ) -> StereoCamera:
        """An ideal rectified pair with square pixels."""
        k = np.array([[focal_px, 0, cx], [0, focal_px, cy], [0, 0, 1.0]])
        p_left = np.hstack([k, np.zeros((3, 1))])
        p_right = p_left.copy()
        p_right[0, 3] = -focal_px * baseline_m
        return cls(
            left=PinholeCamera(width_px=width_px, height_px=height_px, k=k, p=p_left),
            right=PinholeCamera(width_px=width_px, height_px=height_px, k=k, p=p_right),
        )
