"""What ``layout_node``'s ``method`` runs, for the node and ``cog-ros eval layout`` alike.

No ROS imports here, so the evaluation can use it without rclpy.
"""

from __future__ import annotations

from pathlib import Path

from cog_ros.core.errors import InputError
from cog_ros.core.layout.estimate import LayoutEstimator
from cog_ros.core.layout.model_io import load_layout_model
from cog_ros.core.layout.node_params import LayoutNodeParams
from cog_ros.nodes.package_files import find_package_dir

PACKAGED_MODEL = 'layout_manhattan'
PACKAGED_CONTEXT_MODEL = 'layout_context'


def layout_estimator(params: LayoutNodeParams) -> LayoutEstimator:
    """What ``params.method`` runs: its parameters, or the learned model read from disk."""
    if params.method == 'heuristic':
        return params.room
    if params.method == 'planefit':
        return params.planefit
    return load_layout_model(layout_model_path(params))


def layout_model_path(params: LayoutNodeParams) -> Path:
    """The learned model ``params`` name: ``model_file``, or '' = the packaged one."""
    if params.model_file:
        return Path(params.model_file)
    return packaged_layout_model(context=params.detections.use)


def packaged_layout_model(*, context: bool = False) -> Path:
    """The packaged learned layout model's path stem: the first stage, or with ``context`` the
    second stage that takes the detector's boxes."""
    models = find_package_dir('models')
    if models is None:
        raise InputError("model_file '': no packaged models/ folder (pass model_file)")
    return models / (PACKAGED_CONTEXT_MODEL if context else PACKAGED_MODEL)
