"""``cog_detector``: oriented 3D cuboids from an RGB-D camera (COG detectors + context cascade).

Subscribes (relative, remappable; sensor-data QoS): ``color/image_raw`` (rgb8 / bgr8),
``depth/image_raw`` (REP 118: 16UC1 mm or 32FC1 m, registered to the colour image: same size),
``color/camera_info`` — synchronized — and ``imu`` (sensor_msgs/Imu orientation gives gravity;
or fixed angles with ``gravity.use_imu: false``).

Publishes ``cuboids`` (visualization_msgs/MarkerArray: DELETEALL, a CUBE and a TEXT label
"category score" per box, ns per category) in the colour image's frame, so RViz needs no extra
transform. Boxes are gravity-aligned: each CUBE's z axis is "up". With small-object models
(pillow, lamp, monitor, tv: searched on the support surfaces of the published large boxes) the
surfaces searched follow as faded flat CUBEs in ns ``supports/<category>``.

One model per category (``<model_dir>/cog_<category>.npz`` + ``.json``, see
``cog_ros.core.cog.model_io``), trained with ``cog-ros train cog``; the packaged models were
trained on synthetic scenes only (``models/README.md``). ``detection.stage`` 'full' (default)
rescores the first stage's candidates with the context cascade ``<model_dir>/cog_context``
(``cog-ros train context``; :mod:`cog_ros.core.cog.pipeline`).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from sensor_msgs.msg import CameraInfo, Image, Imu
from visualization_msgs.msg import MarkerArray

from cog_ros.core.cog.cascade import CascadeModel
from cog_ros.core.cog.cascade_io import load_folder_cascade
from cog_ros.core.cog.detector import CogModel
from cog_ros.core.cog.model_io import load_cog_model
from cog_ros.core.cog.node_params import CogDetectorNodeParams
from cog_ros.core.cog.pipeline import detect_rgbd
from cog_ros.core.cog.support import SupportSurface
from cog_ros.core.errors import InputError
from cog_ros.nodes.console import run_node
from cog_ros.nodes.framework import CogNode
from cog_ros.nodes.gravity import GravityTracker
from cog_ros.nodes.package_files import find_package_dir
from msg_adapters.camera_info import camera_info_to_pinhole
from msg_adapters.errors import MessageContentError
from msg_adapters.header import header_stamp_ns
from msg_adapters.image import depth_image_to_metres
from msg_adapters.markers import cuboids_to_marker_array
from msg_adapters.rgb import image_to_rgb

NODE_NAME = 'cog_detector'
REPLAY_NAMESPACE = '/camera'


def load_models(model_dir: str, categories: tuple[str, ...]) -> list[CogModel]:
    folder = Path(model_dir) if model_dir else find_package_dir('models')
    if folder is None or not folder.is_dir():
        raise InputError(f'model_dir {model_dir!r}: no such folder (and no packaged models/)')
    return [load_cog_model(folder / f'cog_{category}.npz') for category in categories]


def load_cascade(
    model_dir: str, params: CogDetectorNodeParams, categories: Sequence[str]
) -> CascadeModel | None:
    """The context cascade ``<model_dir>/cog_context`` when ``detection.stage`` is 'full',
    checked to know at least one of ``categories`` (the large-object models'; the others and
    the small ones pass through with their first-stage confidence)."""
    if params.detection.stage != 'full':
        return None
    folder = Path(model_dir) if model_dir else find_package_dir('models')
    if folder is None:
        raise InputError("model_dir '': no packaged models/ folder")
    return load_folder_cascade(folder, categories, remedy='set detection.stage: first')


class CogDetectorNode(CogNode):
    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, CogDetectorNodeParams, **kwargs)
        params: CogDetectorNodeParams = self.params
        self._models = load_models(params.model_dir, params.categories)
        large = [m.category for m in self._models if not m.on_supports]
        self._cascade = load_cascade(params.model_dir, params, large)
        self._gravity = GravityTracker(params.gravity)
        self._pub_cuboids = self.advertise(MarkerArray, 'cuboids')
        self.subscribe_synchronized(
            params.sync,
            [
                (Image, 'color/image_raw'),
                (Image, 'depth/image_raw'),
                (CameraInfo, 'color/camera_info'),
            ],
            self._on_rgbd,
            name='rgbd',
        )
        if params.gravity.use_imu:
            self.subscribe(
                Imu, 'imu', self._gravity.on_imu, self.input_qos(params.sync), processed='imu'
            )
        self.get_logger().info(
            f'detecting {", ".join(m.category for m in self._models)} '
            f'({self._models[0].params.descriptor_dim}-dim COG descriptors, '
            + ('context cascade)' if self._cascade is not None else 'first stage only)')
        )

    def _on_rgbd(self, color_msg: Image, depth_msg: Image, info: CameraInfo) -> None:
        params: CogDetectorNodeParams = self.params
        camera = camera_info_to_pinhole(info)
        rgb = image_to_rgb(color_msg)
        depth_m = depth_image_to_metres(depth_msg)
        size = (camera.height_px, camera.width_px)
        if rgb.ndim != 3:
            raise MessageContentError(
                f'colour image must be rgb8 / bgr8 / rgba8 / bgra8, got {color_msg.encoding}',
                reason='unsupported_encoding',
            )
        if rgb.shape[:2] != size or depth_m.shape != size:
            raise MessageContentError(
                f'colour {rgb.shape[:2]} and depth {depth_m.shape} images must both be '
                f'{size} (camera_info): depth registered to the colour image',
                reason='image_size_mismatch',
            )
        r_world_camera = self._gravity.r_world_camera(header_stamp_ns(color_msg))
        skipped: list[float] = []
        surfaces: list[SupportSurface] = []
        detections = detect_rgbd(
            rgb,
            depth_m,
            camera,
            r_world_camera,
            self._models,
            params=params.detection,
            cascade=self._cascade,
            skipped_yaws=skipped,
            surfaces=surfaces,
        )
        if skipped:
            self.note_partial('time_budget')
            self.get_logger().warning(
                f'frame over detection.time_budget_s={params.detection.time_budget_s}: '
                f'{len(skipped)} yaw(s) not searched',
                throttle_duration_sec=5.0,
            )
        self._pub_cuboids.publish(
            cuboids_to_marker_array(
                detections,
                header=color_msg.header,
                r_frame_box=r_world_camera.T,
                supports=[s.slab() for s in surfaces],
            )
        )


def main(args: list[str] | None = None) -> None:
    run_node(CogDetectorNode, NODE_NAME, args)
