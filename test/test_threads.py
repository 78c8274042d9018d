"""Every console script starts with one BLAS/OpenMP thread unless the user set a count."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from importlib.metadata import distribution
from pathlib import Path

import pytest

from cog_ros._threads import THREAD_ENV_VARS, limit_blas_threads

REPO = Path(__file__).resolve().parents[1]
CONSOLE_SCRIPTS = {
    ep.name: ep.module
    for ep in distribution('cog_ros').entry_points
    if ep.group == 'console_scripts'
}
# Runs a console script (the installed file, with --help) or imports an entry module, then
# reports the thread variables and the thread count of numpy's bundled OpenBLAS (None when this
# numpy has no bundled OpenBLAS to ask, e.g. a distribution build linked to the system's).
PROBE = """
import ctypes, glob, json, os, runpy, sys
target, names = sys.argv[1], sys.argv[2:]
if os.path.isfile(target):
    sys.argv = [target, '--help']
    try:
        runpy.run_path(target, run_name='__main__')
    except SystemExit:
        pass
else:
    __import__(target)
loaded_numpy = 'numpy' in sys.modules
import numpy
blas_threads = None
for lib in glob.glob(os.path.dirname(numpy.__file__) + '.libs/*openblas*'):
    for name in ('scipy_openblas_get_num_threads64_', 'openblas_get_num_threads64_',
                 'openblas_get_num_threads'):
        function = getattr(ctypes.CDLL(lib), name, None)
        if function is not None:
            blas_threads = function()
            break
env = {name: os.environ.get(name) for name in names}
print('PROBE ' + json.dumps({'env': env, 'blas_threads': blas_threads,
                             'loaded_numpy': loaded_numpy}))
"""


def probe(target: str, **user_env: str) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in THREAD_ENV_VARS}  # conftest set them
    env.update(user_env)
    out = subprocess.run(
        [sys.executable, '-c', PROBE, target, *THREAD_ENV_VARS],
        capture_output=True,
        text=True,
        env=env,
        cwd=REPO,
        timeout=120,
        check=True,
    ).stdout
    line = next(line for line in out.splitlines() if line.startswith('PROBE '))
    return json.loads(line.removeprefix('PROBE '))


def test_every_console_script_is_covered() -> None:
    assert set(CONSOLE_SCRIPTS) == {'cog-ros', 'cog_detector', 'layout_node', 'scene_flow_node'}
    assert all(
        m.startswith(('cog_ros.nodes.', 'cog_ros.tools.')) for m in CONSOLE_SCRIPTS.values()
    )


def test_cog_ros_script_runs_single_threaded() -> None:
    script = Path(sys.executable).with_name('cog-ros')
    assert script.is_file(), f'{script} missing: pip install -e . first'
    report = probe(str(script))
    assert report['env'] == dict.fromkeys(THREAD_ENV_VARS, '1')
    assert report['blas_threads'] in (1, None)


@pytest.mark.parametrize('name', ['cog_detector', 'layout_node', 'scene_flow_node'])
def test_node_entry_modules_run_single_threaded(name: str) -> None:
    report = probe(CONSOLE_SCRIPTS[name])
    assert report['loaded_numpy']  # the module did load numpy, after the variables were set
    assert report['env'] == dict.fromkeys(THREAD_ENV_VARS, '1')
    assert report['blas_threads'] in (1, None)


@pytest.mark.parametrize('variable', THREAD_ENV_VARS)
def test_a_user_value_is_kept(variable: str) -> None:
    report = probe(str(Path(sys.executable).with_name('cog-ros')), **{variable: '2'})
    assert report['env'] == {name: '2' if name == variable else None for name in THREAD_ENV_VARS}


def test_limit_blas_threads_on_a_mapping() -> None:
    env: dict[str, str] = {'OPENBLAS_NUM_THREADS': ''}  # empty counts as unset
    limit_blas_threads(env)
    assert env == dict.fromkeys(THREAD_ENV_VARS, '1')
    env = {'OMP_NUM_THREADS': '4'}
    assert limit_blas_threads(env) is False
    assert env == {'OMP_NUM_THREADS': '4'}


def test_this_process_has_a_thread_limit() -> None:
    # conftest.py applies the same rule before anything imports numpy: 1, or the user's value.
    assert any(os.environ.get(name) for name in THREAD_ENV_VARS)
