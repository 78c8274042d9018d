"""Exact and approximate time synchronizers with message_filters semantics, without rclpy.

Subscription callbacks call ``add(index, msg, stamp_ns)``; once every input has a matching
message the synchronizer calls ``callback(msg_0, ..., msg_{n-1})`` (outside its lock, in the
thread of the ``add`` that completed the set). Messages that leave a queue without ever being
part of a fired set are counted per ``DropReason`` (``drop_counts``, ``dropped``) and reported
to the optional ``on_drop(index, stamp_ns, reason)`` so nodes can log them.

Per input, the queue keeps the newest ``queue_size`` stamps; a second message with the same
stamp replaces the first; a message not newer than the last one this input contributed to a
fired set is dropped as late, so each input's fired stamps strictly increase.
"""

from __future__ import annotations

import bisect
import operator
import threading
from collections import Counter
from collections.abc import Callable
from enum import StrEnum
from typing import Any

from cog_ros.core.errors import InputError
from msg_adapters.header import header_stamp_ns


class DropReason(StrEnum):
    """Why a message left a synchronizer queue without being used."""

    QUEUE_OVERFLOW = 'queue_overflow'  # the oldest stamp of a full queue
    DUPLICATE_STAMP = 'duplicate_stamp'  # replaced by a later message with the same stamp
    LATE = 'late'  # not newer than this input's last fired message
    SUPERSEDED = 'superseded'  # older than this input's message in a fired set


DropCallback = Callable[[int, int, DropReason], None]
_Drop = tuple[int, int, DropReason]


class _Synchronizer:
    def __init__(
        self,
        n_inputs: int,
        queue_size: int,
        callback: Callable[..., Any],
        on_drop: DropCallback | None,
    ) -> None:
        if n_inputs < 2:
            raise InputError(f'n_inputs must be >= 2, got {n_inputs}')
        if queue_size < 1:
            raise InputError(f'queue_size must be >= 1, got {queue_size}')
        self.n_inputs = int(n_inputs)
        self.queue_size = int(queue_size)
        self._callback = callback
        self._on_drop = on_drop
        self._queues: list[dict[int, Any]] = [{} for _ in range(self.n_inputs)]
        self._last_fired_ns: list[int | None] = [None] * self.n_inputs
        self._drop_counts: Counter[DropReason] = Counter()
        self._drops_per_input = [0] * self.n_inputs
        self._fired = 0
        self._lock = threading.Lock()

    def add(self, index: int, msg: Any, stamp_ns: int | None = None) -> None:
        """Offer ``msg`` on input ``index``; ``stamp_ns`` defaults to ``msg.header.stamp``."""
        if not 0 <= index < self.n_inputs:
            raise InputError(f'index must be in [0, {self.n_inputs}), got {index}')
        stamp = header_stamp_ns(msg) if stamp_ns is None else operator.index(stamp_ns)
        drops: list[_Drop] = []
        with self._lock:
            matched = None
            if self._insert(index, msg, stamp, drops):
                stamps = self._match(index, stamp)
                if stamps is not None:
                    matched = self._take(stamps, drops)
                    self._fired += 1
            for i, _, reason in drops:
                self._drop_counts[reason] += 1
                self._drops_per_input[i] += 1
        if self._on_drop is not None:
            for drop in drops:
                self._on_drop(*drop)
        if matched is not None:
            self._callback(*matched)

    def _insert(self, index: int, msg: Any, stamp: int, drops: list[_Drop]) -> bool:
        last = self._last_fired_ns[index]
        if last is not None and stamp <= last:
            drops.append((index, stamp, DropReason.LATE))
            return False
        queue = self._queues[index]
        if stamp in queue:
            drops.append((index, stamp, DropReason.DUPLICATE_STAMP))
        queue[stamp] = msg
        while len(queue) > self.queue_size:
            oldest = min(queue)
            del queue[oldest]
            drops.append((index, oldest, DropReason.QUEUE_OVERFLOW))
        return stamp in queue

    def _match(self, index: int, stamp: int) -> list[int] | None:
        """The stamps (one per input) of a complete set containing the new message, or None."""
        raise NotImplementedError

    def _take(self, stamps: list[int], drops: list[_Drop]) -> list[Any]:
        msgs = []
        for i, (queue, stamp) in enumerate(zip(self._queues, stamps)):
            msgs.append(queue.pop(stamp))
            for old in sorted(t for t in queue if t < stamp):
                del queue[old]
                drops.append((i, old, DropReason.SUPERSEDED))
            self._last_fired_ns[i] = stamp
        return msgs

    def clear(self) -> None:
        """Forget queued messages and fired stamps (e.g. after a clock jump); keep counters."""
        with self._lock:
            for queue in self._queues:
                queue.clear()
            self._last_fired_ns = [None] * self.n_inputs

    @property
    def fired(self) -> int:
        """How many sets have been passed to the callback."""
        return self._fired

    @property
    def dropped(self) -> int:
        """How many messages left the queues without being part of a fired set."""
        with self._lock:
            return sum(self._drop_counts.values())

    @property
    def drop_counts(self) -> dict[DropReason, int]:
        """Dropped messages per reason (all reasons present)."""
        with self._lock:
            return {reason: self._drop_counts[reason] for reason in DropReason}

    @property
    def drops_per_input(self) -> tuple[int, ...]:
        with self._lock:
            return tuple(self._drops_per_input)

    @property
    def queue_lengths(self) -> tuple[int, ...]:
        with self._lock:
            return tuple(len(q) for q in self._queues)


class TimeSynchronizer(_Synchronizer):
    """Fires when every input has a message with exactly the same stamp.

    After firing at stamp t, queued messages older than t are dropped (SUPERSEDED) and later
    arrivals at or before t are dropped as LATE.
    """

    def __init__(
        self,
        n_inputs: int,
        queue_size: int,
        callback: Callable[..., Any],
        *,
        on_drop: DropCallback | None = None,
    ) -> None:
        super().__init__(n_inputs, queue_size, callback, on_drop)

    def _match(self, index: int, stamp: int) -> list[int] | None:
        if all(stamp in queue for queue in self._queues):
            return [stamp] * self.n_inputs
        return None


class ApproximateTimeSynchronizer(_Synchronizer):
    """Fires when every input has a message within ``slop_s`` of the new one, max - min <= slop.

    On each arrival only sets containing the new message are considered (the only sets that
    can have become complete); of those the one with the smallest spread fires (ties: the
    smallest summed distance to the new stamp, then the earliest). Messages used, and older
    ones on the same inputs (SUPERSEDED), leave the queues.
    """

    def __init__(
        self,
        n_inputs: int,
        queue_size: int,
        slop_s: float,
        callback: Callable[..., Any],
        *,
        on_drop: DropCallback | None = None,
    ) -> None:
        if not slop_s >= 0:
            raise InputError(f'slop_s must be >= 0, got {slop_s}')
        super().__init__(n_inputs, queue_size, callback, on_drop)
        self.slop_ns = round(slop_s * 1e9)

    def _match(self, index: int, stamp: int) -> list[int] | None:
        slop = self.slop_ns
        near: dict[int, list[int]] = {}
        for i, queue in enumerate(self._queues):
            if i != index:
                near[i] = sorted(t for t in queue if abs(t - stamp) <= slop)
                if not near[i]:
                    return None
        # The best set's minimum is one of these; for a given lower bound, the earliest stamp
        # at or above it on every input minimises the set's maximum.
        lows = sorted({stamp}.union(*({t for t in ts if t <= stamp} for ts in near.values())))
        best: tuple[tuple[int, int, int], list[int]] | None = None
        for low in lows:
            chosen = [stamp] * self.n_inputs
            for i, ts in near.items():
                j = bisect.bisect_left(ts, low)
                if j == len(ts) or ts[j] > low + slop:
                    break
                chosen[i] = ts[j]
            else:
                key = (max(chosen) - min(chosen), sum(abs(t - stamp) for t in chosen), low)
                if key[0] <= slop and (best is None or key < best[0]):
                    best = (key, chosen)
        return None if best is None else best[1]
