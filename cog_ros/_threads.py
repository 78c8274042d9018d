"""One BLAS / OpenMP thread for the programs of this package, unless the user chose a number.

Threaded OpenBLAS made cuboid detection 3× slower on the 2-core machines this project runs on
(its threads compete with the executor and with each other over small matrices). OpenBLAS,
OpenMP and MKL read their thread count from the environment once, when the library is loaded,
i.e. at the first ``import numpy`` (or scipy, OpenCV, Open3D). So ``limit_blas_threads`` must
run before that: ``cog_ros.nodes`` and ``cog_ros.tools`` call it first thing in their
``__init__``, which Python runs before any module of theirs, so every console script
(``scene_flow_node``, ``layout_node``, ``cog_detector``, ``cog-ros``) starts single-threaded.
``cog_ros.core`` and ``msg_adapters`` do not: used as a library they leave the host program's
threading alone.

If any of ``THREAD_ENV_VARS`` is set (non-empty), nothing is changed: the user's value wins
(OpenBLAS falls back to ``OMP_NUM_THREADS`` when ``OPENBLAS_NUM_THREADS`` is unset, so one user
variable must not be overridden by setting another). If numpy was imported before, the variables
are still set (for libraries loaded later and child processes), but the already loaded OpenBLAS
keeps its thread count; threadpoolctl could change it then, and is not a dependency of this
project. This module imports nothing but the standard library.
"""

from __future__ import annotations

import os
import sys
from collections.abc import MutableMapping

THREAD_ENV_VARS = ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', 'MKL_NUM_THREADS')


def limit_blas_threads(environ: MutableMapping[str, str] | None = None) -> bool:
    """Set every ``THREAD_ENV_VARS`` to ``'1'`` unless the user has set one of them.

    Args:
        environ: the environment to change; ``os.environ`` when None.

    Returns:
        True when the variables were set before numpy was imported, so BLAS runs one thread;
        False when the user's values were kept or numpy was already loaded.
    """
    env = os.environ if environ is None else environ
    if any(env.get(name) for name in THREAD_ENV_VARS):
        return False
    for name in THREAD_ENV_VARS:
        env[name] = '1'
    return 'numpy' not in sys.modules
