"""The ``cog-ros`` argument parser: every command, its options and their help."""

from __future__ import annotations

import argparse
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
DESCRIPTION = (
    'The cog-ros command line: convert, replay, eval, render, synth, train, calibrate, demo.'
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog='cog-ros', description=DESCRIPTION)
    sub = parser.add_subparsers(dest='command', required=True)

    convert = sub.add_parser('convert', help='dataset files -> MCAP bag')
    convert.add_argument('dataset', choices=['sunrgbd', 'kitti'])
    convert.add_argument('root', type=Path)
    convert.add_argument('-o', '--out', type=Path, required=True, help='output .mcap')
    convert.add_argument('--frames', help='comma-separated frame ids (default: all)')
    convert.add_argument(
        '--calib', type=Path, help='KITTI: calib_cam_to_cam file for frames without one'
    )
    convert.add_argument(
        '--segmentation',
        help='KITTI: also write /stereo/left/segmentation for scene_flow_node use_segmentation: '
        'gt (obj_map) or a folder of <frame>_10.png (and optional _11.png) instance maps',
    )

    replay = sub.add_parser('replay', help='bag -> real rclpy nodes -> results bag')
    replay.add_argument('bag', type=Path)
    replay.add_argument('-o', '--out', type=Path, required=True, help='results .mcap')
    replay.add_argument('--nodes', required=True, help='comma-separated node names')
    replay.add_argument('--params', type=Path, help='extra ROS parameter YAML for the nodes')
    replay.add_argument('--timeout', type=float, default=120.0, help='seconds per message')

    evaluate = sub.add_parser(
        'eval', help='metrics: KITTI scene flow, SUN RGB-D 3D detection, room layout, whole scenes'
    )
    tasks = evaluate.add_subparsers(dest='task', required=True)
    sceneflow = tasks.add_parser('sceneflow', help='KITTI 2015 scene-flow metrics')
    _add_eval_inputs(sceneflow)
    sceneflow.add_argument('--json', type=Path, help='write the metrics here')
    _add_executor(sceneflow, workers_default=1, strict=True)
    detection = tasks.add_parser('detection', help='3D detection AP (SUN RGB-D toolbox rules)')
    detection.add_argument('--data', type=Path, required=True, help='SUN RGB-D frames (any form)')
    detection.add_argument(
        '--model', type=Path, help='a model .npz or a folder (default: the packaged models/)'
    )
    detection.add_argument('--max-frames', type=int, help='only the first N frames (by name)')
    detection.add_argument('--json', type=Path, required=True, help='write the report here')
    detection.add_argument(
        '--min-confidence', type=float, help="override the node's detection.min_confidence"
    )
    detection.add_argument(
        '--max-detections', type=int, help="override the node's detection.max_detections"
    )
    detection.add_argument(
        '--refine-iterations', type=int, help="override the node's detection.refine_iterations"
    )
    detection.add_argument(
        '--support-min-confidence',
        type=float,
        help="override the node's detection.support_min_confidence (small objects)",
    )
    detection.add_argument(
        '--small-object-search',
        help="override the node's detection.small_object_search: supports, room (every "
        'horizontal surface, without support reasoning; the Table 3.3 ablation) or per '
        "category, e.g. 'lamp:room,monitor:room'",
    )
    detection.add_argument(
        '--stage',
        choices=['full', 'first'],
        help="override the node's detection.stage (first: without the context cascade)",
    )
    detection.add_argument(
        '--time-budget-s',
        type=float,
        help="override the node's detection.time_budget_s (0: none, so that a loaded machine "
        'does not change the result)',
    )
    _add_executor(detection, workers_default=1, strict=True)
    layout = tasks.add_parser('layout', help="room-layout IoUs of layout_node's pipeline")
    layout_source = layout.add_mutually_exclusive_group(required=True)
    layout_source.add_argument('--data', type=Path, help='SUN RGB-D frames (any form)')
    layout_source.add_argument(
        '--results', type=Path, help='a replay results bag: score the rooms layout_node published'
    )
    _add_layout_method(layout, '--method', '--model')
    layout.add_argument('--max-frames', type=int, help='only the first N frames (by name)')
    layout.add_argument('--json', type=Path, help='write the report here')
    _add_executor(layout, workers_default=1, strict=True)

    scene = tasks.add_parser(
        'scene',
        help='total scene understanding: Pg, Rg, Rr of the boxes + the room free-space IoU',
    )
    scene.add_argument('--data', type=Path, required=True, help='SUN RGB-D frames (any form)')
    scene.add_argument('--model', type=Path, help='detector models (default: the packaged ones)')
    _add_layout_method(scene, '--layout-method', '--layout-model')
    scene.add_argument(
        '--threshold',
        type=float,
        help="the shared confidence threshold (default: the node's detection.min_confidence)",
    )
    scene.add_argument(
        '--thresholds', help='more shared thresholds to report, comma-separated (a run each)'
    )
    scene.add_argument('--max-frames', type=int, help='only the first N frames (by name)')
    scene.add_argument('--json', type=Path, help='write the report here')
    _add_executor(scene, workers_default=1, strict=True)

    render = sub.add_parser('render', help='PNG pictures of results next to ground truth')
    pictures = render.add_subparsers(dest='task', required=True)
    render_flow = pictures.add_parser('sceneflow', help='disparity/flow colours and error maps')
    _add_eval_inputs(render_flow)
    render_flow.add_argument('-o', '--out', type=Path, required=True, help='output folder')
    render_room = pictures.add_parser(
        'layout', help='rooms: estimate vs annotation, in the image and from above'
    )
    render_room.add_argument('--data', type=Path, required=True, help='SUN RGB-D frames')
    _add_layout_method(render_room, '--method', '--model')
    render_room.add_argument('--max-frames', type=int, help='only the first N frames (by name)')
    render_room.add_argument('-o', '--out', type=Path, required=True, help='output folder')
    render_boxes = pictures.add_parser(
        'detection', help='3D boxes in the image and from above, PR curves per category'
    )
    boxes_source = render_boxes.add_mutually_exclusive_group(required=True)
    boxes_source.add_argument(
        '--data', type=Path, help='SUN RGB-D frames (any form): run the detector in process'
    )
    boxes_source.add_argument(
        '--results', type=Path, help='results bag of `cog-ros replay --nodes cog_detector`'
    )
    render_boxes.add_argument(
        '--model', type=Path, help='with --data: a model .npz or a folder (packaged models/)'
    )
    render_boxes.add_argument('--max-frames', type=int, help='with --data: the first N frames')
    render_boxes.add_argument('-o', '--out', type=Path, required=True, help='output folder')

    synth = sub.add_parser('synth', help='procedural data with exact ground truth')
    kinds = synth.add_subparsers(dest='kind', required=True)
    stereo = kinds.add_parser('stereo-demo', help='the procedural stereo bag of bags/')
    stereo.add_argument('-o', '--out', type=Path, required=True, help='output .mcap')
    stereo.add_argument('--frames', type=int, default=3)
    stereo.add_argument('--seed', type=int, default=20181205)
    indoor_demo = kinds.add_parser('indoor-demo', help='the synthetic indoor RGB-D bag of bags/')
    indoor_demo.add_argument('-o', '--out', type=Path, required=True, help='output .mcap')
    indoor_demo.add_argument('--frames', type=int, help='default: as shipped (6)')
    indoor_demo.add_argument('--seed', type=int, help='default: as shipped')
    indoor_demo.add_argument('--image-scale', type=float, help='default: as shipped (0.5)')
    indoor = kinds.add_parser('indoor', help='indoor RGB-D scenes in the SUN RGB-D layout')
    indoor.add_argument('-o', '--out', type=Path, required=True, help='output folder')
    indoor.add_argument('--scenes', type=int, required=True)
    indoor.add_argument('--seed', type=int, default=0)
    indoor.add_argument('--split', help='sub-folder name, e.g. train or val')
    indoor.add_argument(
        '--room-type',
        help='only rooms of this type, e.g. bedroom or bathroom (frames named '
        'synth_<seed>_<type>_<index>; default: types drawn by their SUN RGB-D-like frequency)',
    )
    _add_executor(indoor, workers_default=2, strict=False)
    road = kinds.add_parser('road', help='road scenes in the KITTI 2015 scene-flow layout')
    road.add_argument('-o', '--out', type=Path, required=True, help='new output folder')
    road.add_argument('--frames', type=int, required=True)
    road.add_argument('--seed', type=int, default=0)
    road.add_argument(
        '--shadow-gain',
        type=float,
        default=1.0,
        help="brightness of the road in the boxes' cast shadows, which move with them (e.g. "
        '0.5); 1 = no shadows (the default: earlier seeds render unchanged)',
    )
    _add_executor(road, workers_default=1, strict=False)
    stats = kinds.add_parser('stats', help='statistics of SUN RGB-D-layout frames vs real ones')
    stats.add_argument('root', type=Path)
    stats.add_argument('--reference', type=Path, help='real frames (default: ../shared/data)')
    stats.add_argument('--json', type=Path, help='write the statistics here')
    sheet = kinds.add_parser('sheet', help='contact sheet PNG: RGB + boxes | depth')
    sheet.add_argument('root', type=Path)
    sheet.add_argument('-o', '--out', type=Path, required=True, help='output .png')
    sheet.add_argument('--count', type=int, default=16)
    sheet.add_argument('--seed', type=int, default=0)

    train = sub.add_parser(
        'train', help='train detectors and room layouts (resumable); tune the scene-flow cascade'
    )
    train.add_argument(
        'model_kind',
        choices=['cog', 'context', 'support', 'layout', 'sceneflow', 'segmentation'],
        help='support: latent support surfaces of the large-object models (thesis 3.3.2)',
    )
    train.add_argument(
        '--data',
        type=Path,
        required=True,
        help='SUN RGB-D-layout frames; sceneflow: KITTI-layout frames (e.g. synth road); '
        'segmentation: KITTI-layout folders with obj_map, comma-separated',
    )
    train.add_argument('--categories', help='cog: comma-separated, e.g. bed,chair')
    train.add_argument(
        '-o',
        '--out',
        type=Path,
        required=True,
        help='cog: folder for cog_<cat>.npz; context: the cascade (e.g. models/cog_context); '
        'support: a model folder (the --model folder with latent surfaces); '
        'layout: OUT; sceneflow, segmentation: the parameter YAML',
    )
    train.add_argument(
        '--model',
        type=Path,
        help='context, support, layout --context: the first-stage detector folder (packaged '
        'models/)',
    )
    train.add_argument(
        '--loss',
        choices=['logistic', 'hinge'],
        default='logistic',
        help="context: logistic (sigmoid(z + z') is a probability) or the thesis' hinge",
    )
    train.add_argument(
        '--validation',
        help='context: SUN RGB-D-layout frames (comma-separated) on which each category '
        'chooses its RBF kernel width among --gammas',
    )
    train.add_argument(
        '--gammas',
        help='context: RBF kernel widths to choose among on --validation (e.g. '
        '0.001,0.003,0.01; the linear classifier is always a choice)',
    )
    train.add_argument(
        '--no-small-objects',
        action='store_true',
        help="context: leave the folder's small-object models out of the cascade (they pass "
        'through it with their own confidence)',
    )
    train.add_argument(
        '--fourier-features',
        type=int,
        default=512,
        help='context: random Fourier features of the RBF kernel',
    )
    train.add_argument(
        '--heading-cells',
        type=int,
        default=0,
        help='cog, small objects: cells along the heading (1: the thesis 1x3x3 of monitors '
        'and TVs; 0: 3, the packaged 3x3x3)',
    )
    train.add_argument('--cubical', action='store_true', help='layout: cubical-voxel ablation')
    train.add_argument(
        '--context',
        action='store_true',
        help="layout: the second stage (thesis 3.5.2): + the detector's boxes as context",
    )
    train.add_argument(
        '--layout-model',
        type=Path,
        help='layout --context: the first-stage layout model (default: the packaged one)',
    )
    train.add_argument(
        '--joint',
        action='store_true',
        help="segmentation: learn the joint two-frame CRF (both frames' masks, thesis 4.3)",
    )
    train.add_argument(
        '--no-visibility',
        action='store_true',
        help='layout: Manhattan voxels only, without the visibility features (the thesis)',
    )
    train.add_argument('--work', type=Path, help='feature cache + checkpoints (OUT/.work)')
    train.add_argument(
        '--resume', action='store_true', help='continue from --work (sceneflow: from OUT.log.json)'
    )
    train.add_argument('--max-frames', type=int)
    train.add_argument(
        '--rounds', type=int, help='mining passes (default 4); support: CCCP rounds (5)'
    )
    train.add_argument(
        '--epochs-per-round',
        type=int,
        help='BCFW epochs per round (default 8; segmentation: epochs, 15)',
    )
    train.add_argument(
        '--lam',
        type=float,
        help='regulariser 1/C (cog and context 0.01, layout and segmentation 0.001)',
    )
    train.add_argument('--negatives-per-positive', type=float, default=1.0)
    train.add_argument('--templates', type=int, default=4, help='window sizes per category')
    train.add_argument(
        '--solver',
        choices=['ssvm', 'binary'],
        default='ssvm',
        help='ssvm: the structural SVM; binary: the binary SVM + hard negatives baseline',
    )
    train.add_argument(
        '--features',
        choices=['geom+cog', 'geom', 'geom+hog', 'cog'],
        default='geom+cog',
        help='cog: the features learned from (geom: without COG; geom+hog: COG channels in '
        'fixed 2D image-angle bins; the Table 3.1 ablation; cog: without the view-to-camera '
        'RBFs, the Table 3.3 ablation)',
    )
    train.add_argument(
        '--layout-features',
        action='store_true',
        help='cog: add the scene-layout RBFs (distance and angle to the nearest wall of the '
        'room box estimated from the points; thesis 3.3.1, the "+view" row of Table 3.3)',
    )
    train.add_argument('--seed', type=int, default=0)
    train.add_argument('--frames', help='sceneflow: comma-separated frame ids (default: all)')
    train.add_argument(
        '--objective', default='SF-all', help='sceneflow: devkit mean to minimise (SF-all)'
    )
    train.add_argument('--passes', type=int, default=3, help='sceneflow: coordinate passes')
    _add_executor(train, workers_default=2, strict=True)

    calibrate = sub.add_parser('calibrate', help='fit score -> confidence maps on held-out frames')
    calibrate.add_argument('model_kind', choices=['cog'])
    calibrate.add_argument('--data', type=Path, required=True, help='held-out SUN RGB-D frames')
    calibrate.add_argument('--model', type=Path, help='model file or folder (packaged models/)')
    calibrate.add_argument('-o', '--out', type=Path, help='write here (default: in place)')
    calibrate.add_argument('--max-frames', type=int)
    calibrate.add_argument(
        '--stage',
        choices=['full', 'first'],
        help="full: the cascade's z + z' (in <model>/cog_context); first: each first-stage "
        "model's z (default: the node's detection.stage)",
    )
    _add_executor(calibrate, workers_default=1, strict=False)

    demo = sub.add_parser('demo', help='the end-to-end demo run by `make demo`')
    demo.add_argument('--out', type=Path, default=Path('out/demo'))
    demo.add_argument(
        '--data',
        type=Path,
        default=REPO.parent / 'shared' / 'data',
        help='folder with kitti_scene_flow_2015/ and sunrgbd/ (each used when present)',
    )
    return parser


def _add_layout_method(parser: argparse.ArgumentParser, method: str, model: str) -> None:
    parser.add_argument(
        method,
        choices=['heuristic', 'planefit', 'manhattan'],
        help="the room estimator (default: layout_node's, config/layout_node.yaml: manhattan)",
    )
    parser.add_argument(
        model, type=Path, help=f'{method} manhattan: the model (.npz; default: the packaged one)'
    )


def _add_executor(parser: argparse.ArgumentParser, *, workers_default: int, strict: bool) -> None:
    group = parser.add_argument_group('where the per-frame work runs')
    group.add_argument(
        '--executor',
        choices=['local', 'dask'],
        help='local processes (default) or a Dask cluster (default when '
        '$COG_ROS_DASK_SCHEDULER is set)',
    )
    group.add_argument(
        '--workers',
        type=int,
        default=workers_default,
        help=f'local processes, or local Dask workers without --scheduler ({workers_default})',
    )
    group.add_argument(
        '--scheduler',
        help='Dask scheduler address, e.g. tcp://10.0.0.5:8786 (or $COG_ROS_DASK_SCHEDULER); '
        'without it --executor dask starts a local cluster on 127.0.0.1',
    )
    if strict:
        group.add_argument(
            '--strict', action='store_true', help='stop at a frame that cannot be read'
        )


def _add_eval_inputs(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('--data', type=Path, help='KITTI 2015 root (ground truth files)')
    parser.add_argument('--frames', help='comma-separated frame ids (default: all)')
    parser.add_argument('--calib', type=Path, help='calib_cam_to_cam for frames without one')
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument('--results', type=Path, help='results bag from `cog-ros replay`')
    source.add_argument(
        '--method',
        choices=['baseline', 'ego_motion', 'cascade'],
        help="compute in process with scene_flow_node's core and packaged parameters",
    )
    parser.add_argument(
        '--segmentation',
        default='motion',
        help='--method cascade: the objects whose motions are fitted: motion (the cascade finds '
        'moving segments itself, as the node without a segmentation input), gt (each obj_map '
        'instance: the upper bound), or a folder of <frame>_10.png instance maps (any '
        'segmenter; 8/16-bit, 0 = no object)',
    )
    parser.add_argument(
        '--iterations',
        type=int,
        help='--method cascade: passes 1-3 instead of the packaged algorithm.iterations',
    )
    parser.add_argument(
        '--params',
        type=Path,
        help='--method: a scene_flow_node parameter file applied over the packaged one (e.g. '
        "train sceneflow's output)",
    )
