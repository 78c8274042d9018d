"""Exact and approximate time synchronizers: message_filters semantics and drop accounting."""

from __future__ import annotations

import numpy as np
import pytest
from sensor_msgs.msg import Image

from cog_ros.core.errors import InputError
from msg_adapters.header import make_header
from msg_adapters.sync import ApproximateTimeSynchronizer, DropReason, TimeSynchronizer

MS = 1_000_000


class Recorder:
    def __init__(self) -> None:
        self.sets: list[tuple[str, ...]] = []
        self.drops: list[tuple[int, int, DropReason]] = []

    def __call__(self, *msgs: str) -> None:
        self.sets.append(msgs)

    def on_drop(self, index: int, stamp_ns: int, reason: DropReason) -> None:
        self.drops.append((index, stamp_ns, reason))


def feed(sync, events: list[tuple[int, int]]) -> None:
    """Add ``(input, stamp)`` events; each message is the string ``'<input>@<stamp>'``."""
    for index, stamp in events:
        sync.add(index, f'{index}@{stamp}', stamp)


def exact(n: int = 2, queue_size: int = 10) -> tuple[TimeSynchronizer, Recorder]:
    rec = Recorder()
    return TimeSynchronizer(n, queue_size, rec, on_drop=rec.on_drop), rec


def approx(
    n: int = 2, queue_size: int = 10, slop_ms: float = 10
) -> tuple[ApproximateTimeSynchronizer, Recorder]:
    rec = Recorder()
    sync = ApproximateTimeSynchronizer(n, queue_size, slop_ms / 1000, rec, on_drop=rec.on_drop)
    return sync, rec


def test_exact_pairs_in_order():
    sync, rec = exact()
    feed(sync, [(0, 1), (1, 1), (0, 2), (1, 2), (1, 3), (0, 3)])
    assert rec.sets == [('0@1', '1@1'), ('0@2', '1@2'), ('0@3', '1@3')]
    assert sync.fired == 3 and sync.dropped == 0 and sync.queue_lengths == (0, 0)


def test_exact_out_of_order_and_late():
    sync, rec = exact()
    feed(sync, [(0, 3), (0, 1), (0, 2), (1, 2), (1, 1), (1, 3)])
    # Firing at 2 drops the older 0@1; 1@1 then arrives after a set at 2 was fired: late.
    assert rec.sets == [('0@2', '1@2'), ('0@3', '1@3')]
    assert rec.drops == [(0, 1, DropReason.SUPERSEDED), (1, 1, DropReason.LATE)]
    assert sync.drop_counts[DropReason.SUPERSEDED] == 1 and sync.drop_counts['late'] == 1
    assert sync.drops_per_input == (1, 1)


@pytest.mark.parametrize('n', [3, 4])
def test_exact_needs_every_input(n):
    sync, rec = exact(n)
    feed(sync, [(i, 5) for i in range(n - 1)] + [(0, 6)])
    assert rec.sets == []
    feed(sync, [(n - 1, 5)])
    assert rec.sets == [tuple(f'{i}@5' for i in range(n))]
    assert sync.queue_lengths == (1,) + (0,) * (n - 1)


def test_duplicate_stamp_replaces_the_old_message():
    sync, rec = exact()
    sync.add(0, 'first', 7)
    sync.add(0, 'second', 7)
    sync.add(1, 'right', 7)
    assert rec.sets == [('second', 'right')]
    assert rec.drops == [(0, 7, DropReason.DUPLICATE_STAMP)]


def test_queue_overflow_keeps_the_newest_stamps():
    sync, rec = exact(queue_size=2)
    feed(sync, [(0, 1), (0, 2), (0, 3)])
    assert rec.drops == [(0, 1, DropReason.QUEUE_OVERFLOW)]
    feed(sync, [(1, 1)])  # its partner is gone
    assert rec.sets == []
    feed(sync, [(0, 0)])  # older than everything in a full queue: evicted at once
    assert rec.drops[-1] == (0, 0, DropReason.QUEUE_OVERFLOW)
    feed(sync, [(1, 3)])
    assert rec.sets == [('0@3', '1@3')]
    assert set(rec.drops[-2:]) == {(0, 2, DropReason.SUPERSEDED), (1, 1, DropReason.SUPERSEDED)}
    assert sync.dropped == 4 == len(rec.drops)


def test_approx_slop_boundary_is_inclusive():
    sync, rec = approx(slop_ms=10)
    feed(sync, [(0, 0), (1, 10 * MS)])
    assert rec.sets == [('0@0', f'1@{10 * MS}')]
    sync, rec = approx(slop_ms=10)
    feed(sync, [(0, 0), (1, 10 * MS + 1)])
    assert rec.sets == []


def test_approx_zero_slop_is_exact():
    sync, rec = approx(slop_ms=0)
    feed(sync, [(0, 5), (1, 6), (1, 5)])
    assert rec.sets == [('0@5', '1@5')]


def test_approx_picks_the_tightest_set_and_drops_older():
    sync, rec = approx(slop_ms=50)
    feed(sync, [(0, 100 * MS), (0, 130 * MS), (1, 125 * MS)])
    assert rec.sets == [(f'0@{130 * MS}', f'1@{125 * MS}')]
    assert rec.drops == [(0, 100 * MS, DropReason.SUPERSEDED)]


def test_approx_spread_must_fit_the_slop_not_just_distances_to_the_new_message():
    sync, rec = approx(3, slop_ms=15)
    feed(sync, [(0, 0), (1, 20 * MS), (2, 10 * MS)])  # each within 10 ms of 2@10, spread 20
    assert rec.sets == []
    feed(sync, [(0, 12 * MS)])
    assert rec.sets == [(f'0@{12 * MS}', f'1@{20 * MS}', f'2@{10 * MS}')]
    assert rec.drops == [(0, 0, DropReason.SUPERSEDED)]


def test_approx_late_and_out_of_order():
    sync, rec = approx(slop_ms=5)
    feed(sync, [(1, 200 * MS), (0, 100 * MS), (1, 101 * MS), (0, 199 * MS)])
    assert rec.sets == [(f'0@{100 * MS}', f'1@{101 * MS}'), (f'0@{199 * MS}', f'1@{200 * MS}')]
    feed(sync, [(0, 150 * MS), (1, 200 * MS)])  # both at or before their last fired stamps
    assert rec.drops == [(0, 150 * MS, DropReason.LATE), (1, 200 * MS, DropReason.LATE)]


def test_approx_duplicate_and_overflow():
    sync, rec = approx(queue_size=2, slop_ms=1)
    sync.add(0, 'a', 10 * MS)
    sync.add(0, 'b', 10 * MS)
    feed(sync, [(0, 20 * MS), (0, 30 * MS)])
    assert rec.drops == [
        (0, 10 * MS, DropReason.DUPLICATE_STAMP),
        (0, 10 * MS, DropReason.QUEUE_OVERFLOW),
    ]
    feed(sync, [(1, 20 * MS)])
    assert rec.sets == [(f'0@{20 * MS}', f'1@{20 * MS}')]
    assert sync.queue_lengths == (1, 0)


@pytest.mark.parametrize('n', [2, 3, 4])
def test_approx_jittered_cameras_pair_every_frame_once(n):
    rng = np.random.default_rng(n)
    frames = 40
    period, jitter, slop = 100 * MS, 2 * MS, 5 * MS
    stamps = [
        [k * period + int(rng.integers(-jitter, jitter + 1)) for k in range(frames)]
        for _ in range(n)
    ]
    events = [(i, s) for i in range(n) for s in stamps[i]]
    # Arrival order: by stamp plus a random transport delay of up to a third of a period.
    delays = rng.uniform(0, period / 3, len(events))
    order = np.argsort([s + d for (_, s), d in zip(events, delays)])
    sync, rec = approx(n, queue_size=5, slop_ms=slop / MS)
    feed(sync, [events[k] for k in order])
    assert rec.sets == [tuple(f'{i}@{stamps[i][k]}' for i in range(n)) for k in range(frames)]
    assert sync.dropped == 0


def test_stamp_defaults_to_the_header():
    rec = Recorder()
    sync = ApproximateTimeSynchronizer(2, 5, 0.01, rec)
    left = Image(header=make_header(1_000 * MS, 'left'))
    right = Image(header=make_header(1_004 * MS, 'right'))
    sync.add(0, left)
    sync.add(1, right)
    assert rec.sets == [(left, right)]


def test_clear_forgets_queues_and_fired_stamps():
    sync, rec = exact()
    feed(sync, [(0, 5), (1, 5), (0, 9)])
    sync.clear()
    assert sync.queue_lengths == (0, 0)
    feed(sync, [(0, 1), (1, 1)])  # would be late without clear(), e.g. after a bag loops
    assert rec.sets[-1] == ('0@1', '1@1') and sync.fired == 2


def test_callback_may_add_to_the_synchronizer():
    outputs: list[tuple[str, ...]] = []

    def callback(*msgs: str) -> None:
        outputs.append(msgs)
        if len(outputs) == 1:
            sync.add(0, 'again', 2)

    sync = TimeSynchronizer(2, 5, callback)
    sync.add(0, 'a', 1)
    sync.add(1, 'b', 1)
    sync.add(1, 'c', 2)
    assert outputs == [('a', 'b'), ('again', 'c')]


def test_argument_errors():
    with pytest.raises(InputError, match='n_inputs must be >= 2, got 1'):
        TimeSynchronizer(1, 5, print)
    with pytest.raises(InputError, match='queue_size must be >= 1, got 0'):
        ApproximateTimeSynchronizer(2, 0, 0.1, print)
    with pytest.raises(InputError, match='slop_s must be >= 0'):
        ApproximateTimeSynchronizer(2, 5, -0.1, print)
    with pytest.raises(InputError, match=r'index must be in \[0, 2\), got 2'):
        TimeSynchronizer(2, 5, print).add(2, 'x', 0)
    with pytest.raises(TypeError):
        TimeSynchronizer(2, 5, print).add(0, 'x', 1.5)
