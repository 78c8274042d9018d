"""The executor abstraction (tools layer): local pool and a real Dask cluster on 127.0.0.1 give
the same outputs as one process, unreadable frames are named and counted, lost workers' frames
are recomputed."""

from __future__ import annotations

import json
import os
import shutil
import signal
import time
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path

import distributed
import numpy as np
import pytest

from cog_ros.core.cog.hypotheses import HypothesisParams
from cog_ros.core.cog.training import TrainingParams
from cog_ros.core.errors import DatasetError, InputError
from cog_ros.core.synthetic.indoor.generate import (
    synthesize_indoor_frame,
    write_synthetic_indoor_frame,
)
from cog_ros.tools.calibrate_cog import calibrate_cog_command
from cog_ros.tools.cli import main
from cog_ros.tools.eval_detection import eval_cog_command, node_detection_params
from cog_ros.tools.executor import (
    SCHEDULER_ENV,
    ExecutorSpec,
    Failed,
    local_cluster,
    open_executor,
)
from cog_ros.tools.synth_indoor import make_indoor_frame, synth_indoor_command
from cog_ros.tools.train_cog import train_cog_command

REPO = Path(__file__).resolve().parents[2]
KITTI = REPO.parent / 'shared' / 'data' / 'kitti_scene_flow_2015'
SEED = 7


def _files(root: Path) -> dict[str, bytes]:
    return {
        str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob('*')) if p.is_file()
    }


def _square_or_fail(x: int) -> int:
    if x == 3:
        raise DatasetError('frame 3: depth image unreadable')
    if x == 4:
        raise FileNotFoundError('no such file: rgb/4.jpg')
    return x * x


def _bug(x: int) -> int:
    raise ZeroDivisionError('a bug, not bad input')


def _die_once(job: tuple[Path, int]) -> int:
    marker, x = job
    if x == 2 and not marker.exists():
        marker.write_text('died')
        os._exit(1)  # the worker process dies mid-run
    time.sleep(0.05)
    return x + 100


@pytest.fixture(scope='module')
def cluster() -> Iterator[distributed.LocalCluster]:
    """Two single-threaded worker processes, loopback only, no dashboard."""
    with local_cluster(2) as local:
        yield local


def _dask(cluster) -> ExecutorSpec:
    return ExecutorSpec('dask', 2, cluster.scheduler_address)


def test_spec_from_the_command_line(monkeypatch) -> None:
    monkeypatch.delenv(SCHEDULER_ENV, raising=False)
    assert ExecutorSpec.from_cli(None, None, None) == ExecutorSpec('local', 2, None)
    assert ExecutorSpec.from_cli('dask', 3, None) == ExecutorSpec('dask', 3, None)
    monkeypatch.setenv(SCHEDULER_ENV, 'tcp://127.0.0.1:8786')
    assert ExecutorSpec.from_cli(None, 1, None) == ExecutorSpec('dask', 1, 'tcp://127.0.0.1:8786')
    assert ExecutorSpec.from_cli('local', 1, None) == ExecutorSpec('local', 1, None)
    with pytest.raises(InputError, match='--scheduler: only with --executor dask'):
        ExecutorSpec.from_cli('local', 1, 'tcp://127.0.0.1:1')
    with pytest.raises(InputError, match='--workers: expected >= 1, got 0'):
        ExecutorSpec('local', 0)
    with pytest.raises(InputError, match="expected one of local, dask, got 'ray'"):
        ExecutorSpec('ray')


@pytest.mark.parametrize('workers', [1, 2])
def test_local_executor_keeps_order_and_names_unreadable_input(workers: int) -> None:
    with open_executor(ExecutorSpec('local', workers)) as pool:
        results = list(pool.imap(_square_or_fail, range(6), lookahead=3))
        assert results[:3] == [0, 1, 4] and results[5] == 25
        assert results[3] == Failed('DatasetError: frame 3: depth image unreadable')
        assert results[4] == Failed('FileNotFoundError: no such file: rgb/4.jpg')
        with pytest.raises(ZeroDivisionError):
            list(pool.imap(_bug, range(3)))
        with pytest.raises(DatasetError, match=r'^3: DatasetError: frame 3'):
            list(pool.ordered_map(_square_or_fail, range(6)))


def test_local_pool_recomputes_the_frames_of_a_dead_process(tmp_path: Path) -> None:
    jobs = [(tmp_path / 'marker', x) for x in range(8)]
    with open_executor(ExecutorSpec('local', 2)) as pool:
        assert list(pool.imap(_die_once, jobs)) == [x + 100 for x in range(8)]
    assert (tmp_path / 'marker').exists()  # it did die once


def test_dask_cluster_gives_the_same_results_and_failures(cluster) -> None:
    with open_executor(_dask(cluster)) as pool:
        assert pool.workers == 2
        results = list(pool.imap(_square_or_fail, range(6)))
        with pytest.raises(ZeroDivisionError):
            list(pool.imap(_bug, range(2)))
    with open_executor(ExecutorSpec('local', 1)) as pool:
        assert results == list(pool.imap(_square_or_fail, range(6)))


def test_dask_synthesis_is_byte_identical_even_when_a_worker_is_killed(
    cluster, tmp_path: Path
) -> None:
    local, remote = tmp_path / 'local', tmp_path / 'dask'
    synth_indoor_command(local, 4, SEED, None, False, workers=1)
    jobs = [(remote, SEED, i, None, 1) for i in range(4)]
    with open_executor(_dask(cluster)) as pool:
        done = []
        for result in pool.imap(_make_frame, jobs, lookahead=4):
            done.append(result)
            if len(done) == 1:  # kill a worker while it computes a frame
                busy = {a: k for a, k in pool.client.processing().items() if k}
                assert busy, 'no frame in flight'
                nanny = next(n for n in cluster.workers.values() if n.worker_address in busy)
                os.kill(nanny.process.pid, signal.SIGKILL)
    assert all(isinstance(d, str) for d in done) and len(done) == 4
    assert _files(remote) == _files(local)
    # The nanny restarted the killed worker; the cluster is whole again for the next tests.
    client = distributed.Client(cluster)
    try:
        client.wait_for_workers(2, timeout=60)
    finally:
        client.close()


def _make_frame(job: tuple[Path, int, int, str | None, int]) -> str:
    return str(make_indoor_frame(*job))


def _indoor_data(root: Path) -> Path:
    folders = [
        write_synthetic_indoor_frame(
            root, synthesize_indoor_frame(SEED, i, room_type='bedroom', image_scale=0.25)
        )
        for i in range(3)
    ]
    broken = folders[0].with_name(f'synth_{SEED}_broken')  # a frame whose depth is garbage
    shutil.copytree(folders[0], broken)
    for png in (broken / 'depth').iterdir():
        png.write_bytes(b'not a png')
    return root


def test_dask_training_and_detection_eval_match_local(cluster, tmp_path: Path) -> None:
    data = _indoor_data(tmp_path / 'data')
    common = dict(
        seed=0,
        progress=False,
        training=TrainingParams(rounds=2, epochs_per_round=2, checkpoint_every_frames=2),
        hypothesis_params=HypothesisParams(num_yaws=4),
    )
    local = train_cog_command(
        data, ['bed'], tmp_path / 'm1', work=tmp_path / 'w1', workers=1, **common
    )
    remote = train_cog_command(
        data, ['bed'], tmp_path / 'm2', work=tmp_path / 'w2', executor=_dask(cluster), **common
    )
    w1 = np.load(tmp_path / 'm1' / 'cog_bed.npz')['w']
    w2 = np.load(tmp_path / 'm2' / 'cog_bed.npz')['w']
    assert np.array_equal(w1, w2) and np.any(w1 != 0)
    assert [p['duality_gap'] for p in local['bed']['passes']] == [
        p['duality_gap'] for p in remote['bed']['passes']
    ]
    assert local['bed']['frames_unreadable'] == remote['bed']['frames_unreadable']
    (broken,) = remote['bed']['frames_unreadable']
    assert broken['frame'].endswith('broken') and remote['bed']['frames_read'] == 3
    binary = dict(common, solver='binary', training=TrainingParams(rounds=2))
    train_cog_command(data, ['bed'], tmp_path / 'b1', work=tmp_path / 'w1', workers=1, **binary)
    train_cog_command(
        data, ['bed'], tmp_path / 'b2', work=tmp_path / 'w2', executor=_dask(cluster), **binary
    )
    b1 = np.load(tmp_path / 'b1' / 'cog_bed.npz')['w']
    assert np.array_equal(b1, np.load(tmp_path / 'b2' / 'cog_bed.npz')['w']) and np.any(b1)
    with pytest.raises(DatasetError, match=r'broken.*--strict'):
        train_cog_command(
            data, ['bed'], tmp_path / 'm3', work=tmp_path / 'w3', strict=True, **common
        )

    def report(executor: ExecutorSpec) -> dict:
        first = replace(node_detection_params(), stage='first')
        doc = eval_cog_command(data, tmp_path / 'm1', executor=executor, detection=first)
        for row in doc['per_frame']:
            row.pop('seconds')
        doc.pop('seconds_per_frame')
        return doc

    with pytest.raises(DatasetError, match=r'synth_7_broken: DatasetError: .*undecodable'):
        calibrate_cog_command(
            data, tmp_path / 'm1', out=tmp_path / 'c', stage='first', executor=_dask(cluster)
        )
    expected = report(ExecutorSpec('local', 1))
    assert expected['frames'] == 3 and len(expected['failed_frames']) == 1
    assert report(_dask(cluster)) == expected
    assert report(ExecutorSpec('local', 2)) == expected


@pytest.mark.skipif(not KITTI.is_dir(), reason='needs ../shared/data/kitti_scene_flow_2015')
def test_dask_scene_flow_eval_matches_local(cluster, tmp_path: Path, capsys) -> None:
    def run(*extra: str) -> dict:
        out = tmp_path / f'{len(extra)}.json'
        argv = ['eval', 'sceneflow', '--data', str(KITTI), '--frames', '000002,000003']
        assert main([*argv, '--method', 'baseline', '--json', str(out), *extra]) == 0
        doc = json.loads(out.read_text())
        doc.pop('seconds_per_frame', None)
        for stage in doc['stages']:
            stage.pop('seconds_per_frame')
        return doc

    local = run()
    assert [row['frame'] for row in local['frames']] == ['000002', '000003']
    assert run('--executor', 'dask', '--scheduler', cluster.scheduler_address) == local
    assert run('--workers', '2') == local
    capsys.readouterr()
