"""Where per-frame work runs: in this process, in a local process pool, or on a Dask cluster.

The commands (``synth``, ``train cog``, ``eval``) split their work per frame and hand it to
:meth:`FrameExecutor.imap`, which yields the results *in input order*, so every executor gives
the same outputs for the same seed. Jobs are small (paths, indices, weights); large arrays stay
where the job runs or on shared storage (the frame folders, the feature cache), and only small
results travel back.

- ``local`` (default): ``workers`` 1 runs in this process, more start a pool of spawned
  processes. A process that dies takes the pool with it: a new pool recomputes the frames that
  were running (up to :data:`MAX_RESTARTS` times).
- ``dask``: the scheduler at ``scheduler`` (or ``$COG_ROS_DASK_SCHEDULER``), else a
  ``distributed.LocalCluster`` of ``workers`` single-threaded processes bound to 127.0.0.1
  without a dashboard. The scheduler recomputes the tasks of a worker lost mid-run.

A frame whose input cannot be read (a :class:`~cog_ros.core.errors.CogError` or ``OSError``
inside its job) comes back as a :class:`Failed` result naming it; the caller reports, counts and
goes on, or stops (``strict``). Any other exception is a bug and propagates.
"""

from __future__ import annotations

import multiprocessing
import os
from collections import deque
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

from cog_ros.core.errors import CogError, DatasetError, InputError

EXECUTORS = ('local', 'dask')
SCHEDULER_ENV = 'COG_ROS_DASK_SCHEDULER'
MAX_RESTARTS = 3  # local pool rebuilt at most this often per imap


@dataclass(frozen=True, slots=True)
class ExecutorSpec:
    """Which executor, how many workers (local pool or local cluster), which scheduler."""

    kind: str = 'local'
    workers: int = 2
    scheduler: str | None = None  # dask only; None: $COG_ROS_DASK_SCHEDULER or a LocalCluster

    def __post_init__(self) -> None:
        if self.kind not in EXECUTORS:
            choices = ', '.join(EXECUTORS)
            raise InputError(f'--executor: expected one of {choices}, got {self.kind!r}')
        if self.workers < 1:
            raise InputError(f'--workers: expected >= 1, got {self.workers}')
        if self.scheduler is not None and self.kind != 'dask':
            raise InputError('--scheduler: only with --executor dask')

    @classmethod
    def from_cli(
        cls, kind: str | None, workers: int | None, scheduler: str | None
    ) -> ExecutorSpec:
        """The command-line flags, with ``$COG_ROS_DASK_SCHEDULER`` as the scheduler default
        (setting it alone selects dask)."""
        env = os.environ.get(SCHEDULER_ENV) or None
        if kind is None:
            kind = 'dask' if scheduler or env else 'local'
        if kind == 'dask' and scheduler is None:
            scheduler = env
        return cls(kind, 2 if workers is None else workers, scheduler)


@dataclass(frozen=True, slots=True)
class Failed:
    """A job whose input could not be read: the error, as text."""

    error: str


def _guarded(fn: Callable[[Any], Any], item: Any) -> Any:
    try:
        return fn(item)
    except (CogError, OSError) as exc:
        return Failed(f'{type(exc).__name__}: {exc}')


class FrameExecutor:
    """An ordered, bounded-lookahead map over frames (module docstring)."""

    def __init__(self, spec: ExecutorSpec, client: Any = None) -> None:
        self.spec = spec
        self._client = client

    @property
    def client(self) -> Any:
        """The ``distributed.Client`` (None for the local executor)."""
        return self._client

    @property
    def workers(self) -> int:
        """Processes that run jobs concurrently."""
        if self._client is not None:
            return max(1, sum(self._client.nthreads().values()))
        return self.spec.workers

    def imap(
        self, fn: Callable[[Any], Any], items: Iterable[Any], *, lookahead: int | None = None
    ) -> Iterator[Any]:
        """``fn(item)`` for each item, yielded in order (:class:`Failed` for unreadable input);
        at most ``lookahead`` (default 2 × workers + 2) jobs are queued or held at a time."""
        items = list(items)
        window = lookahead or 2 * self.workers + 2
        if self._client is not None:
            yield from self._imap_dask(fn, items, window)
        elif self.spec.workers == 1 or len(items) < 2:
            for item in items:
                yield _guarded(fn, item)
        else:
            yield from self._imap_pool(fn, items, window)

    def ordered_map(self, fn: Callable[[Any], Any], items: Iterable[Any]) -> Iterator[Any]:
        """:meth:`imap` for work that must not skip a frame: unreadable input raises a
        :class:`~cog_ros.core.errors.DatasetError` naming the item (its ``name`` if it has one)."""
        items = list(items)
        for index, result in enumerate(self.imap(fn, items)):
            if isinstance(result, Failed):
                raise DatasetError(f'{getattr(items[index], "name", index)}: {result.error}')
            yield result

    def _imap_pool(self, fn: Callable, items: Sequence[Any], window: int) -> Iterator[Any]:
        context = multiprocessing.get_context('spawn')
        workers = min(self.spec.workers, len(items))
        restarts = 0
        pool = ProcessPoolExecutor(workers, mp_context=context)
        pending: deque[tuple[int, Future]] = deque()
        next_item = 0
        try:
            while next_item < len(items) or pending:
                while next_item < len(items) and len(pending) < window:
                    pending.append((next_item, pool.submit(_guarded, fn, items[next_item])))
                    next_item += 1
                _, future = pending[0]
                try:
                    result = future.result()
                except BrokenProcessPool:  # a worker died: recompute what was in flight
                    restarts += 1
                    if restarts > MAX_RESTARTS:
                        raise
                    pool.shutdown(wait=False, cancel_futures=True)
                    pool = ProcessPoolExecutor(workers, mp_context=context)
                    redo = [i for i, _ in pending]
                    pending = deque((i, pool.submit(_guarded, fn, items[i])) for i in redo)
                    continue
                pending.popleft()
                yield result
        finally:
            pool.shutdown(wait=True, cancel_futures=True)

    def _imap_dask(self, fn: Callable, items: Sequence[Any], window: int) -> Iterator[Any]:
        client = self._client
        pending: deque[Any] = deque()
        next_item = 0
        try:
            while next_item < len(items) or pending:
                while next_item < len(items) and len(pending) < window:
                    pending.append(client.submit(_guarded, fn, items[next_item], pure=False))
                    next_item += 1
                future = pending.popleft()
                yield future.result()
                future.release()
        finally:
            for future in pending:
                future.cancel()


@contextmanager
def open_executor(spec: ExecutorSpec) -> Iterator[FrameExecutor]:
    """A :class:`FrameExecutor` for ``spec``; a Dask client (and local cluster) lives as long
    as the ``with`` block."""
    if spec.kind == 'local':
        yield FrameExecutor(spec)
        return
    try:
        from distributed import Client
    except ImportError as exc:  # pragma: no cover - dask is in requirements.txt
        raise InputError(f'--executor dask needs the dask + distributed packages ({exc})') from exc
    if spec.scheduler:
        try:
            client = Client(spec.scheduler, timeout='20s')
        except (OSError, TimeoutError) as exc:
            raise InputError(f'--scheduler {spec.scheduler}: cannot connect ({exc})') from exc
        try:
            yield FrameExecutor(spec, client)
        finally:
            client.close()
        return
    with local_cluster(spec.workers) as cluster, Client(cluster) as client:
        yield FrameExecutor(spec, client)


def local_cluster(workers: int) -> Any:
    """A ``distributed.LocalCluster`` of ``workers`` single-threaded processes, listening on
    127.0.0.1 only, without a dashboard (use it as a context manager)."""
    from distributed import LocalCluster

    return LocalCluster(
        n_workers=workers,
        threads_per_worker=1,
        processes=True,
        host='127.0.0.1',
        dashboard_address=None,
        # The scheduler's HTTP endpoint (health, metrics; no dashboard) on a free port, so
        # that two clusters on one machine do not compete for 8787.
        scheduler_kwargs={'dashboard_address': '127.0.0.1:0'},
        silence_logs=40,
    )


@dataclass
class Failures:
    """The frames skipped because their input could not be read, each warned about by name;
    ``strict``: the first one raises instead."""

    strict: bool
    warn: Callable[[str], None]
    failed: list[dict[str, str]] = field(default_factory=list)

    def ok(self, name: str, result: Any) -> bool:
        """True for a good result; False (recorded, warned) for a :class:`Failed` one."""
        if not isinstance(result, Failed):
            return True
        if self.strict:
            raise DatasetError(f'frame {name}: {result.error} (--strict)')
        self.warn(f'frame {name} skipped: {result.error}')
        self.failed.append({'frame': name, 'error': result.error})
        return False
