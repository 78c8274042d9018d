"""``cog-ros train sceneflow``: a coordinate search over the cascade's tunables on KITTI-layout
frames that never gets worse than the packaged values, logs every candidate and resumes."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import pytest
import yaml

from cog_ros.core.config import read_ros_params_yaml
from cog_ros.core.errors import InputError
from cog_ros.core.metrics.kitti import evaluate_scene_flow
from cog_ros.core.scene_flow.cascade import SceneFlowParams
from cog_ros.core.synthetic.stereo_scenes import StereoSceneParams
from cog_ros.tools.evaluate import in_process_frames, node_algorithm_params
from cog_ros.tools.executor import ExecutorSpec
from cog_ros.tools.synth_road import write_road_dataset
from cog_ros.tools.train_sceneflow import train_sceneflow_command

SEARCH = (('fusion.moving_residual_px', (1.0, 4.0)), ('objects.min_object_px', (200, 1600)))


def _sf_all(data: Path, params: SceneFlowParams) -> float:
    frames = [f for f, _ in in_process_frames(data, None, params=params)]
    return evaluate_scene_flow([(f.name, f.ground_truth, f.estimate) for f in frames]).mean[
        'SF-all'
    ]


def test_the_search_keeps_the_best_scored_values_and_resumes(tmp_path: Path) -> None:
    data, out = tmp_path / 'road', tmp_path / 'tuned.yaml'
    write_road_dataset(data, n_frames=2, seed=4, params=StereoSceneParams(), progress=False)

    def run(**extra) -> dict:
        return train_sceneflow_command(
            data, out, max_passes=2, executor=ExecutorSpec(workers=1), progress=False,
            search=SEARCH, **extra,
        )  # fmt: skip

    found = run()
    packaged = node_algorithm_params('cascade')
    assert found['start_score'] == pytest.approx(_sf_all(data, packaged))
    assert found['score'] <= found['start_score']
    log = json.loads(Path(found['log']).read_text())
    rows = log['candidates']
    assert len({json.dumps(r['values'], sort_keys=True) for r in rows}) == len(rows)
    assert found['score'] == min(r['score'] for r in rows)
    # The YAML is a parameter override: applied to the packaged values it scores as logged.
    tuned = yaml.safe_load(out.read_text())['/**/scene_flow_node']['ros__parameters']
    assert set(tuned['algorithm']) == {'fusion', 'objects'}
    section = read_ros_params_yaml(out, 'scene_flow_node')['algorithm']
    applied = replace(
        packaged,
        fusion=replace(packaged.fusion, **section['fusion']),
        objects=replace(packaged.objects, **section['objects']),
    )
    assert {**section['fusion'], **section['objects']} == {
        name.split('.')[1]: value for name, value in found['values'].items()
    }
    assert _sf_all(data, applied) == pytest.approx(found['score'])
    # A second run resumes: nothing is scored again, the answer is the same.
    with pytest.raises(InputError, match='--resume'):
        run()
    again = run(resume=True)
    assert again == found
    assert len(json.loads(Path(found['log']).read_text())['candidates']) == len(rows)
    with pytest.raises(InputError, match='other data'):
        train_sceneflow_command(
            data, out, resume=True, objective='Fl-all', executor=ExecutorSpec(workers=1),
            progress=False, search=SEARCH,
        )  # fmt: skip
    with pytest.raises(InputError, match='unknown scene-flow parameters'):
        train_sceneflow_command(
            data, tmp_path / 'x.yaml', search=(('fusion.nope', (1,)),), progress=False
        )


def test_the_command_line_writes_the_parameters_and_refuses_to_overwrite(
    tmp_path: Path, capsys
) -> None:
    from cog_ros.tools.cli import main

    data, out = tmp_path / 'road', tmp_path / 'tuned.yaml'
    write_road_dataset(data, n_frames=1, seed=6, params=StereoSceneParams(), progress=False)
    command = ['train', 'sceneflow', '--data', str(data), '-o', str(out), '--workers', '1']
    assert main([*command, '--passes', '1']) == 0
    assert '(packaged) ->' in capsys.readouterr().out
    assert set(read_ros_params_yaml(out, 'scene_flow_node')['algorithm']) == {
        'fusion', 'objects', 'temporal', 'ground', 'recovery', 'segment_stereo'
    }  # fmt: skip
    assert main([*command, '--passes', '1']) == 2  # the log exists: --resume or remove it
    assert '--resume' in capsys.readouterr().err
    assert main([*command, '--passes', '1', '--resume']) == 0
    # eval --params applies the trained file over the packaged one: it scores as logged.
    best = min(r['score'] for r in json.loads(Path(f'{out}.log.json').read_text())['candidates'])
    report = tmp_path / 'eval.json'
    evaluate = ['eval', 'sceneflow', '--data', str(data), '--method', 'cascade']
    assert main([*evaluate, '--params', str(out), '--json', str(report)]) == 0
    assert json.loads(report.read_text())['mean']['SF-all'] == pytest.approx(best)
    (tmp_path / 'bad.yaml').write_text('/**/scene_flow_node:\n  ros__parameters:\n    nope: 1\n')
    assert main([*evaluate, '--params', str(tmp_path / 'bad.yaml')]) == 2
    assert 'nope' in capsys.readouterr().err
