"""The sensor-mode overload policy: a one-slot mailbox between a synchronizer and a worker thread.

The executor thread only synchronizes and hands each complete input set to :meth:`submit`; a
single worker thread computes. While it is busy, newer sets replace the waiting one (the replaced
set is reported to ``on_superseded``), so the node always works on the newest data, its latency
stays about one compute time plus one input period, and the executor stays free for /diagnostics,
parameter services and the DDS queues.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any


class LatestSetWorker:
    """Computes the newest submitted item on a daemon thread; older waiting items are dropped."""

    def __init__(
        self,
        compute: Callable[[Any], None],
        *,
        on_superseded: Callable[[Any], None],
        name: str,
    ) -> None:
        self._compute = compute
        self._on_superseded = on_superseded
        self._cond = threading.Condition()
        self._pending: Any = None
        self._busy = False
        self._stopped = False
        self._thread = threading.Thread(target=self._loop, name=name, daemon=True)
        self._thread.start()

    def submit(self, item: Any) -> None:
        """Queue ``item`` for the worker, replacing (and reporting) a set still waiting."""
        with self._cond:
            if self._stopped:
                replaced = item
            else:
                replaced, self._pending = self._pending, item
                self._cond.notify_all()
        if replaced is not None:
            self._on_superseded(replaced)

    @property
    def in_flight(self) -> int:
        """Items submitted but not finished: 0, 1 or 2 (one computing, one waiting)."""
        with self._cond:
            return int(self._busy) + int(self._pending is not None)

    def wait_idle(self, timeout_s: float) -> bool:
        """Block until nothing is computing or waiting; False on timeout."""
        with self._cond:
            return self._cond.wait_for(
                lambda: not self._busy and self._pending is None, timeout=timeout_s
            )

    def stop(self, *, join_timeout_s: float = 0.0) -> Any:
        """No more computing after the current item; returns the item left waiting (or None)."""
        with self._cond:
            self._stopped = True
            left, self._pending = self._pending, None
            self._cond.notify_all()
        if join_timeout_s > 0 and self._thread is not threading.current_thread():
            self._thread.join(join_timeout_s)
        return left

    def _loop(self) -> None:
        while True:
            with self._cond:
                self._cond.wait_for(lambda: self._stopped or self._pending is not None)
                if self._stopped:
                    return
                item, self._pending = self._pending, None
                self._busy = True
            try:
                self._compute(item)
            finally:
                with self._cond:
                    self._busy = False
                    self._cond.notify_all()
