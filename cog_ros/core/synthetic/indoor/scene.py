"""The layout stage of a synthetic indoor frame: room, furniture, dressing, lights and camera.

:func:`plan_indoor_scene` is pure (all randomness from ``rng``) and does no rendering, so the
geometry can be generated and tested in bulk. The plan is in the room frame; the ``upright_*``
helpers express it in the SUN RGB-D upright frame of its camera (x right, y forward, z up,
camera centre at the origin), the frame of the annotations.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from cog_ros.core.scene3d import Cuboid, RoomLayout
from cog_ros.core.synthetic.indoor.camera import CameraPose, SensorSpec, sample_camera_pose
from cog_ros.core.synthetic.indoor.camera import sample_sensor as _sample_sensor
from cog_ros.core.synthetic.indoor.clutter import (
    Light,
    ceiling_lights,
    rug,
    surface_items,
    wall_items,
)
from cog_ros.core.synthetic.indoor.furniture import Part
from cog_ros.core.synthetic.indoor.placement import PlacedObject, place_objects
from cog_ros.core.synthetic.indoor.rooms import (
    Room,
    room_shell_parts,
    sample_room,
    sample_room_type,
)


@dataclass(frozen=True, slots=True, eq=False)
class IndoorScenePlan:
    """Everything needed to render one frame (room frame, see ``rooms.py``).

    Attributes:
        room: the room shell.
        objects: annotated objects (furniture and small objects), supporters before loads.
        shell: floor, ceiling, wall, trim and light-panel parts.
        clutter: unannotated dressing parts (windows, pictures, books, desk items, rugs).
        lights: point lights.
        sensor: the RGB-D sensor.
        pose: the camera pose.
    """

    room: Room
    objects: tuple[PlacedObject, ...]
    shell: tuple[Part, ...]
    clutter: tuple[Part, ...]
    lights: tuple[Light, ...]
    sensor: SensorSpec
    pose: CameraPose


def plan_indoor_scene(
    rng: np.random.Generator, *, sensor: str | None = None, room_type: str | None = None
) -> IndoorScenePlan:
    """Draw a room of a (given or random) type, furnish it, dress it and place the camera."""
    spec = _sample_sensor(rng, sensor)
    room = sample_room(rng, sample_room_type(rng, room_type))
    objects = place_objects(room, rng)
    shell = room_shell_parts(room, rng)
    panels, lights = ceiling_lights(room, rng)
    wall_parts, wall_lights = wall_items(room, objects, rng)
    clutter = wall_parts + surface_items(objects, rng) + rug(room, objects, rng)
    pose = sample_camera_pose(rng, room, objects, spec)
    return IndoorScenePlan(
        room,
        tuple(objects),
        tuple(shell + panels),
        tuple(clutter),
        tuple(lights + wall_lights),
        spec,
        pose,
    )


def upright_cuboid(plan: IndoorScenePlan, obj: PlacedObject) -> Cuboid:
    """One object's box in the upright frame."""
    box = obj.cuboid()
    centre = plan.pose.room_to_upright(box.center_m[None, :])[0]
    return Cuboid(box.category, centre, box.size_m, plan.pose.upright_yaw(box.yaw_rad))


def upright_layout(plan: IndoorScenePlan) -> RoomLayout:
    """The room polygon, floor and ceiling heights in the upright frame."""
    poly = np.column_stack([plan.room.polygon, np.zeros(len(plan.room.polygon))])
    xy = plan.pose.room_to_upright(poly)[:, :2]
    cam_h = plan.pose.position[2]
    return RoomLayout(xy, -cam_h, plan.room.height_m - cam_h)


def _surface_record(plan: IndoorScenePlan, obj: PlacedObject, surface) -> dict[str, Any]:
    x0, x1, y0, y1 = surface.rect
    corners = [obj.to_room(u, v) for u, v in ((x0, y0), (x1, y0), (x1, y1), (x0, y1))]
    pts = np.array([[x, y, 0.0] for x, y in corners])
    xy = plan.pose.room_to_upright(pts)[:, :2]
    z = obj.z + surface.z_m - plan.pose.position[2]
    return {
        'name': surface.name,
        'z_m': z,
        'polygon_xy_m': xy.tolist(),
        'clearance_m': None if math.isinf(surface.clearance_m) else surface.clearance_m,
    }


def object_record(plan: IndoorScenePlan, index: int, annotated: dict[int, int]) -> dict[str, Any]:
    """support.json entry of plan object ``index``; ``annotated`` maps plan index -> annotation
    index (objects that made it into annotation3Dfinal)."""
    obj = plan.objects[index]
    box = upright_cuboid(plan, obj)
    cam_h = plan.pose.position[2]
    sup = None if obj.supporter is None else plan.objects[obj.supporter]
    main = obj.model.support_m
    record: dict[str, Any] = {
        'category': obj.category,
        'variant': obj.model.variant,
        'style': obj.model.style,
        'center_m': box.center_m.tolist(),
        'size_m': box.size_m.tolist(),
        'yaw_rad': box.yaw_rad,
        'bottom_z_m': box.z_min_m,
        'top_z_m': box.z_max_m,
        'support_z_m': None if main is None else obj.z + main - cam_h,
        'support_height_m': main,
        'support_surfaces': [_surface_record(plan, obj, s) for s in obj.model.surfaces],
        'rests_on': 'floor' if sup is None else sup.category,
        'rests_on_surface': obj.surface,
        'rests_on_z_m': obj.z - cam_h,
        'supported_by': None if obj.supporter is None else annotated.get(obj.supporter),
    }
    if sup is not None:
        sbox = upright_cuboid(plan, sup)
        record['supporter_box'] = {
            'category': sup.category,
            'center_m': sbox.center_m.tolist(),
            'size_m': sbox.size_m.tolist(),
            'yaw_rad': sbox.yaw_rad,
        }
    return record


def object_parts_record(plan: IndoorScenePlan, index: int) -> list[dict[str, Any]]:
    """parts.json entry: the object's parts in the upright frame."""
    obj = plan.objects[index]
    out = []
    for part in obj.model.parts:
        x, y = obj.to_room(part.center[0], part.center[1])
        centre = plan.pose.room_to_upright(np.array([[x, y, obj.z + part.center[2]]]))[0]
        out.append(
            {
                'shape': part.shape,
                'center_m': centre.tolist(),
                'size_m': list(part.size),
                'yaw_rad': plan.pose.upright_yaw(obj.yaw + part.yaw),
                'taper': part.taper,
                'material': part.material.kind,
            }
        )
    return out
