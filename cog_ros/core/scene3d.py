"""Indoor scene value types: gravity-aligned oriented cuboids and Manhattan-ish room layouts.

Frame: the *upright* (gravity-aligned) camera frame of the SUN RGB-D toolbox — x right,
y forward, z up, metres, origin at the camera centre. It is obtained from optical-frame points
``(x, y, z)`` as ``Rtilt @ (x, z, -y)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cog_ros.core.errors import InputError


def _frozen_vector(name: str, value: object, size: int) -> np.ndarray:
    out = np.asarray(value, dtype=np.float64).reshape(-1).copy()
    if out.size != size or not np.all(np.isfinite(out)):
        raise InputError(f'{name}: expected {size} finite values, got {value!r}')
    out.setflags(write=False)
    return out


@dataclass(frozen=True, slots=True, eq=False)
class Cuboid:
    """A gravity-aligned oriented 3D box.

    Attributes:
        category: object class name (SUN RGB-D naming, e.g. ``night_stand``).
        center_m: (3,) box centre in the upright frame.
        size_m: (3,) full extents along the box's heading axis, its side axis, and z.
        yaw_rad: heading angle about +z, measured from +x towards +y.
        score: detection confidence (1.0 for ground truth).
    """

    category: str
    center_m: np.ndarray
    size_m: np.ndarray
    yaw_rad: float
    score: float = 1.0

    def __post_init__(self) -> None:
        object.__setattr__(self, 'center_m', _frozen_vector('center_m', self.center_m, 3))
        object.__setattr__(self, 'size_m', _frozen_vector('size_m', self.size_m, 3))
        if np.any(self.size_m <= 0):
            raise InputError(f'size_m must be positive, got {self.size_m}')
        if not math.isfinite(self.yaw_rad):
            raise InputError(f'yaw_rad must be finite, got {self.yaw_rad}')

    @property
    def z_min_m(self) -> float:
        return float(self.center_m[2] - self.size_m[2] / 2)

    @property
    def z_max_m(self) -> float:
        return float(self.center_m[2] + self.size_m[2] / 2)

    def axes_xy(self) -> np.ndarray:
        """(2, 2) unit heading axis and side axis in the floor plane (rows)."""
        c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        return np.array([[c, s], [-s, c]])

    def corners_bev(self) -> np.ndarray:
        """(4, 2) floor-plane corners, counter-clockwise seen from above, the first edge running
        along +heading (so :meth:`from_floor_polygon` gives back the same yaw and size)."""
        axes = self.axes_xy()
        half = self.size_m[:2] / 2
        signs = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], dtype=np.float64)
        return self.center_m[:2] + (signs * half) @ axes

    def corners(self) -> np.ndarray:
        """(8, 3) corners: the four bottom corners then the four top corners."""
        bev = self.corners_bev()
        bottom = np.column_stack([bev, np.full(4, self.z_min_m)])
        top = np.column_stack([bev, np.full(4, self.z_max_m)])
        return np.vstack([bottom, top])

    def contains(self, points: np.ndarray) -> np.ndarray:
        """(N,) bool: which (N, 3) upright-frame points lie inside the box."""
        local = (points[:, :2] - self.center_m[:2]) @ self.axes_xy().T
        inside_xy = np.all(np.abs(local) <= self.size_m[:2] / 2, axis=1)
        return inside_xy & (points[:, 2] >= self.z_min_m) & (points[:, 2] <= self.z_max_m)

    @classmethod
    def from_floor_polygon(
        cls,
        category: str,
        corners_xy: np.ndarray,
        z_min_m: float,
        z_max_m: float,
        score: float = 1.0,
    ) -> Cuboid:
        """Build from four floor-plane corners in order (SUN RGB-D annotation polygons)."""
        corners = np.asarray(corners_xy, dtype=np.float64)
        if corners.shape != (4, 2):
            raise InputError(f'corners_xy: expected shape (4, 2), got {corners.shape}')
        if not z_max_m > z_min_m:
            raise InputError(f'expected z_max_m > z_min_m, got {z_min_m} .. {z_max_m}')
        edge_a = corners[1] - corners[0]
        edge_b = corners[2] - corners[1]
        length_a, length_b = float(np.hypot(*edge_a)), float(np.hypot(*edge_b))
        if length_a <= 0 or length_b <= 0:
            raise InputError(f'degenerate box polygon {corners.tolist()}')
        center_xy = corners.mean(axis=0)
        return cls(
            category=category,
            center_m=np.array([center_xy[0], center_xy[1], (z_min_m + z_max_m) / 2]),
            size_m=np.array([length_a, length_b, z_max_m - z_min_m]),
            yaw_rad=math.atan2(edge_a[1], edge_a[0]),
            score=score,
        )


@dataclass(frozen=True, slots=True, eq=False)
class RoomLayout:
    """A room as a floor polygon extruded between floor and ceiling heights (upright frame).

    Attributes:
        floor_polygon_xy_m: (N, 2) polygon corners in the floor plane, N >= 3.
        floor_z_m: floor height (below the camera: usually negative).
        ceiling_z_m: ceiling height.
    """

    floor_polygon_xy_m: np.ndarray
    floor_z_m: float
    ceiling_z_m: float

    def __post_init__(self) -> None:
        poly = np.asarray(self.floor_polygon_xy_m, dtype=np.float64).copy()
        if poly.ndim != 2 or poly.shape[1] != 2 or poly.shape[0] < 3:
            raise InputError(f'floor_polygon_xy_m: expected shape (N>=3, 2), got {poly.shape}')
        if not self.ceiling_z_m > self.floor_z_m:
            raise InputError(
                f'expected ceiling_z_m > floor_z_m, got {self.floor_z_m} .. {self.ceiling_z_m}'
            )
        poly.setflags(write=False)
        object.__setattr__(self, 'floor_polygon_xy_m', poly)
