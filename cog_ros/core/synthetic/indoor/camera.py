"""SUN RGB-D sensors (intrinsics + depth-noise parameters) and hand-held camera poses.

Intrinsics are those of SUN RGB-D's ``intrinsics.txt`` per sensor (MATLAB 1-based pixel
centres): kv1 (B3DO) and kv2 are the values of the real frames in ``shared/data/sunrgbd``;
realsense and xtion are the values public SUN RGB-D tooling lists for those folders (not checked
against a real frame here). Depth models:

* kv1 / xtion (PrimeSense structured light): projector–IR-camera baseline 7.5 cm, IR focal
  ~580 px, disparity in 1/8 px steps (Khoshelham & Elberink, Sensors 2012; Konolige & Mihelich,
  ROS "kinect_calibration/technical"); axial noise sigma_z = 1.2 mm + 1.9 mm (z - 0.4 m)²
  (Nguyen, Izadi & Lovell, 3DIMPVT 2012).
* kv2 (time of flight): mm resolution, sigma_z ~ 1-4 mm over 0.5-4.5 m, flying pixels at depth
  edges, weak return on dark surfaces (Sarbolandi, Lefloch & Kolb, CVIU 2015).
* realsense (R200-class active stereo, 7 cm IR baseline): sigma_z = z² sigma_d / (f b) with an
  assumed sigma_d = 0.08 px, range up to ~4 m (Intel R200 datasheet; noisier than Kinect, as the
  SUN RGB-D paper notes).

Shadow/occlusion bands: each sensor lists the optical-frame offsets of the cameras/projector
that must also see a point for it to get depth (registered to the RGB camera).

Camera pose: position and heading ``yaw`` (room frame), height 0.8-1.7 m, pitched down by 5-30°
and rolled by up to ±5° (hand-held or tripod captures, as in SUN RGB-D's Rtilt). A fraction of
the views look along a room axis (±5°), as real captures do: the long axes of annotated SUN RGB-D
objects cluster at 0° and 90° to the view (``cog-ros synth stats``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cog_ros.core.camera import PinholeCamera
from cog_ros.core.errors import InputError
from cog_ros.core.gravity import LEVEL_FROM_OPTICAL
from cog_ros.core.synthetic.indoor.placement import PlacedObject
from cog_ros.core.synthetic.indoor.rooms import Room, point_in_polygon

# optical (x, y, z) -> the toolbox's pre-tilt frame (x, z, -y)
_T = LEVEL_FROM_OPTICAL
AXIS_ALIGNED_VIEW_FRACTION = 0.6


@dataclass(frozen=True, slots=True)
class SensorSpec:
    """An RGB-D sensor as SUN RGB-D stores it (see the module docstring for sources).

    ``width_px`` .. ``cy``: SUN RGB-D intrinsics (1-based pixel centres). Depth model: range
    limits; axial noise ``a + b (z - z0)²`` (structured light, ToF) or ``z² sigma_d / (f b)``
    (active stereo); disparity quantisation ``disparity_step_px`` at ``ir_focal_px`` and
    ``baseline_m`` (0 = millimetre steps); no depth where ``|cos incidence| < grazing_cos``;
    ``edge_dropout`` = chance of losing a depth-edge pixel; ``viewpoints_m`` = optical-frame
    offsets of the projector / IR cameras that must see a point. ``weight`` = share of frames.
    """

    name: str
    width_px: int
    height_px: int
    fx: float
    fy: float
    cx: float
    cy: float
    technology: str  # 'structured_light', 'tof' or 'active_stereo'
    min_range_m: float
    max_range_m: float
    noise_a_m: float = 0.0  # sigma_z = a + b (z - z0)^2 (structured light / tof)
    noise_b_per_m: float = 0.0
    noise_z0_m: float = 0.0
    baseline_m: float = 0.075
    ir_focal_px: float = 580.0
    disparity_step_px: float = 0.125
    disparity_sigma_px: float = 0.0
    grazing_cos: float = 0.2
    edge_dropout: float = 0.5
    viewpoints_m: tuple[tuple[float, float, float], ...] = ()
    weight: float = 1.0

    def camera(self, scale: float = 1.0) -> PinholeCamera:
        """Intrinsics (1-based pixel centres) of the image scaled by ``scale``."""
        w, h = max(1, round(self.width_px * scale)), max(1, round(self.height_px * scale))
        sx, sy = w / self.width_px, h / self.height_px
        k = np.array(
            [
                [self.fx * sx, 0.0, (self.cx - 0.5) * sx + 0.5],
                [0.0, self.fy * sy, (self.cy - 0.5) * sy + 0.5],
                [0.0, 0.0, 1.0],
            ]
        )
        return PinholeCamera.from_intrinsics(k, w, h)


# Weights: SUN RGB-D's frames per sensor (kv1 NYU 1449 + B3DO 554, kv2 3784, realsense 1159,
# xtion 3389).
_PRIMESENSE = dict(
    technology='structured_light',
    min_range_m=0.5,
    max_range_m=6.0,
    noise_a_m=0.0012,
    noise_b_per_m=0.0019,
    noise_z0_m=0.4,
    baseline_m=0.075,
    disparity_step_px=0.125,
    grazing_cos=0.1,
    edge_dropout=0.5,
    viewpoints_m=((0.025, 0.0, 0.0), (-0.05, 0.0, 0.0)),
)
SENSORS: dict[str, SensorSpec] = {
    s.name: s
    for s in (
        SensorSpec(
            'kv1',
            561,
            427,
            520.532,
            520.7444,
            277.9258,
            215.115,
            ir_focal_px=580.0,
            weight=2003,
            **_PRIMESENSE,
        ),
        SensorSpec(
            'kv2',
            730,
            530,
            529.5,
            529.5,
            365.0,
            265.0,
            technology='tof',
            min_range_m=0.5,
            max_range_m=8.0,
            noise_a_m=0.0012,
            noise_b_per_m=0.0004,
            baseline_m=0.0,
            ir_focal_px=365.0,
            disparity_step_px=0.0,
            grazing_cos=0.08,
            edge_dropout=0.6,
            viewpoints_m=((0.052, 0.0, 0.0),),
            weight=3784,
        ),
        SensorSpec(
            'realsense',
            681,
            531,
            691.584229,
            691.584229,
            362.777557,
            264.75,
            technology='active_stereo',
            min_range_m=0.5,
            max_range_m=4.0,
            baseline_m=0.07,
            ir_focal_px=590.0,
            disparity_step_px=1 / 32,
            disparity_sigma_px=0.08,
            grazing_cos=0.15,
            edge_dropout=0.6,
            viewpoints_m=((-0.035, 0.0, 0.0), (0.035, 0.0, 0.0)),
            weight=1159,
        ),
        SensorSpec(
            'xtion',
            591,
            441,
            570.342205,
            570.342205,
            310.0,
            225.0,
            ir_focal_px=570.0,
            weight=3389,
            **_PRIMESENSE,
        ),
    )
}


def sample_sensor(rng: np.random.Generator, name: str | None = None) -> SensorSpec:
    """A sensor by SUN RGB-D frequency, or the named one."""
    if name is not None:
        if name not in SENSORS:
            raise InputError(f'sensor: expected one of {sorted(SENSORS)}, got {name!r}')
        return SENSORS[name]
    specs = list(SENSORS.values())
    weights = np.array([s.weight for s in specs])
    return specs[int(rng.choice(len(specs), p=weights / weights.sum()))]


def _rot_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _rot_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(a: float) -> np.ndarray:
    """(3, 3) rotation by ``a`` radians about +z."""
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@dataclass(frozen=True, slots=True)
class CameraPose:
    """Camera centre (room frame), heading ``yaw_rad`` (room frame, from +x), pitch (> 0 looks
    down) and roll. The upright frame has its origin at the centre and +y along the heading."""

    position: tuple[float, float, float]
    yaw_rad: float
    pitch_rad: float
    roll_rad: float

    @property
    def r_tilt(self) -> np.ndarray:
        """Toolbox Rtilt: upright = r_tilt @ (x, z, -y) of optical (x, y, z)."""
        return _rot_x(-self.pitch_rad) @ _rot_y(self.roll_rad)

    @property
    def room_to_upright_rotation(self) -> np.ndarray:
        return rot_z(math.pi / 2 - self.yaw_rad)

    def room_to_upright(self, points: np.ndarray) -> np.ndarray:
        """(N, 3) room-frame points -> upright frame."""
        return (
            np.asarray(points, dtype=np.float64) - self.position
        ) @ self.room_to_upright_rotation.T

    def optical_to_room_rotation(self) -> np.ndarray:
        """(3, 3) R with room direction = R @ optical direction."""
        return self.room_to_upright_rotation.T @ self.r_tilt @ _T

    def upright_yaw(self, yaw_room: float) -> float:
        """A heading in the room frame -> the same heading in the upright frame."""
        return float(math.remainder(yaw_room + math.pi / 2 - self.yaw_rad, 2 * math.pi))


def project(pose: CameraPose, camera: PinholeCamera, points_room: np.ndarray) -> np.ndarray:
    """(N, 3) room points -> (N, 3) (u, v, z) with 1-based pixel coordinates and optical z."""
    optical = (np.asarray(points_room) - pose.position) @ pose.optical_to_room_rotation()
    z = optical[:, 2]
    with np.errstate(divide='ignore', invalid='ignore'):
        u = camera.fx * optical[:, 0] / z + camera.cx
        v = camera.fy * optical[:, 1] / z + camera.cy
    return np.column_stack([u, v, z])


def _clear_of_furniture(x: float, y: float, objects: list[PlacedObject], margin: float) -> bool:
    for o in objects:
        if o.supporter is not None:
            continue
        d, w, _ = o.model.size_m
        c, s = math.cos(o.yaw), math.sin(o.yaw)
        dx, dy = x - o.x, y - o.y
        if abs(c * dx + s * dy) < d / 2 + margin and abs(-s * dx + c * dy) < w / 2 + margin:
            return False
    return True


def sample_camera_pose(
    rng: np.random.Generator,
    room: Room,
    objects: list[PlacedObject],
    sensor: SensorSpec,
    *,
    tries: int = 60,
) -> CameraPose:
    """A standing/hand-held viewpoint inside the room, aimed at a piece of furniture.

    Accepts the first pose from which at least two object centres (or one, after half of the
    tries) project into the image in front of the camera.
    """
    lo, hi = room.polygon.min(axis=0), room.polygon.max(axis=0)
    camera = sensor.camera()
    floor_objects = [o for o in objects if o.supporter is None and o.category != 'door']
    half_fov = 0.8 * math.atan2(camera.width_px / 2, camera.fx)
    best = None
    for attempt in range(tries):
        x, y = (float(v) for v in rng.uniform(lo + 0.3, hi - 0.3))
        near_wall = any(
            not point_in_polygon(x + dx, y + dy, room.polygon)
            for dx, dy in ((0.3, 0), (-0.3, 0), (0, 0.3), (0, -0.3))
        )
        if near_wall or not _clear_of_furniture(x, y, objects, 0.25):
            continue
        height = float(np.clip(rng.normal(1.25, 0.22), 0.8, 1.7))
        if floor_objects and rng.random() < 0.85:
            areas = np.array(
                [math.sqrt(o.model.size_m[0] * o.model.size_m[1]) for o in floor_objects]
            )
            target = floor_objects[int(rng.choice(len(areas), p=areas / areas.sum()))]
            tx, ty, tz = target.x, target.y, target.model.size_m[2] / 2
        else:
            (tx, ty), tz = (lo + hi) / 2, 0.8
        yaw = math.atan2(ty - y, tx - x) + rng.normal(0, 0.25)
        if rng.random() < AXIS_ALIGNED_VIEW_FRACTION:
            # Real captures look along the walls: snap to the nearest room axis when the
            # target stays inside the horizontal field of view.
            snapped = round(yaw / (math.pi / 2)) * (math.pi / 2) + rng.normal(0, math.radians(5))
            if abs(math.remainder(snapped - math.atan2(ty - y, tx - x), 2 * math.pi)) < half_fov:
                yaw = snapped
        ideal = math.atan2(height - tz, max(math.hypot(tx - x, ty - y), 0.3))
        pitch = float(
            np.clip(rng.normal(ideal, math.radians(6)), math.radians(5), math.radians(30))
        )
        roll = float(np.clip(rng.normal(0, math.radians(2)), -math.radians(5), math.radians(5)))
        pose = CameraPose((x, y, height), yaw, pitch, roll)
        if not objects:
            return pose
        centres = np.array([o.cuboid().center_m for o in objects])
        uvz = project(pose, camera, centres)
        seen = int(
            np.sum(
                (uvz[:, 2] > 0.5)
                & (uvz[:, 0] > 0.5)
                & (uvz[:, 0] < camera.width_px)
                & (uvz[:, 1] > 0.5)
                & (uvz[:, 1] < camera.height_px)
            )
        )
        if seen >= 2 or (seen >= 1 and attempt >= tries // 2):
            return pose
        if best is None:
            best = pose
    if best is not None:
        return best
    centre = (lo + hi) / 2
    return CameraPose((float(centre[0]), float(centre[1]), 1.2), 0.0, math.radians(15), 0.0)
