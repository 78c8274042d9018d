"""The sensor-mode overload pieces without DDS: the latest-set mailbox, the DDS-loss estimate
from sequence gaps, rates and timings, and the /diagnostics status they produce."""

from __future__ import annotations

import threading

from diagnostic_msgs.msg import DiagnosticStatus

from cog_ros.nodes.diagnostics import NodeSnapshot, diagnostic_status
from cog_ros.nodes.input_stats import RateMeter, RecentTimes, SequenceGaps
from cog_ros.nodes.latest_worker import LatestSetWorker


def _blocking_worker() -> tuple[LatestSetWorker, list, list, threading.Event, threading.Event]:
    computed: list = []
    superseded: list = []
    started, release = threading.Event(), threading.Event()

    def compute(item) -> None:
        started.set()
        release.wait(10.0)
        computed.append(item)

    worker = LatestSetWorker(compute, on_superseded=superseded.append, name='test')
    return worker, computed, superseded, started, release


def test_worker_computes_the_newest_set_and_reports_the_skipped_ones() -> None:
    worker, computed, superseded, started, release = _blocking_worker()
    worker.submit(0)
    assert started.wait(10.0)  # 0 is computing: the next ones wait in the one slot
    for item in (1, 2, 3):
        worker.submit(item)
    assert worker.in_flight == 2
    release.set()
    assert worker.wait_idle(10.0)
    assert computed == [0, 3]
    assert superseded == [1, 2]
    assert worker.in_flight == 0
    assert worker.stop(join_timeout_s=5.0) is None


def test_a_stopped_worker_hands_back_what_was_waiting_and_computes_nothing_more() -> None:
    worker, computed, superseded, started, release = _blocking_worker()
    worker.submit('a')
    assert started.wait(10.0)
    worker.submit('b')
    assert worker.stop() == 'b'
    release.set()
    worker.submit('c')  # after stop: reported at once, never computed
    assert superseded == ['c']
    assert worker.wait_idle(10.0)
    assert computed == ['a']


def test_sequence_gaps_count_samples_that_never_arrived() -> None:
    gaps = SequenceGaps()
    assert gaps.observe('/a', 7) == 0  # the first sample says nothing about earlier ones
    assert gaps.observe('/a', 8) == 0
    assert gaps.observe('/a', 12) == 3
    assert gaps.observe('/b', 1) == 0
    assert gaps.observe('/a', 2) == 0  # went back: another publisher or a restart
    assert gaps.observe('/a', 4) == 1
    assert gaps.observe('/a', None) == 0  # rmw without sequence numbers
    assert gaps.lost == {'/a': 4, '/b': 0}


def test_rate_meter_and_recent_times() -> None:
    meter = RateMeter()
    assert meter.rate(0, 10.0) is None
    assert meter.rate(30, 11.0) == 30.0
    assert meter.rate(33, 12.0) == 3.0
    times = RecentTimes(size=3)
    assert times.summary() is None
    for seconds in (5.0, 1.0, 2.0, 3.0):
        times.add(seconds)
    assert times.summary() == (2.0, 3.0)  # the 5.0 fell out


def _snapshot(**changes) -> NodeSnapshot:
    fields = {
        'handled': {'/cam/image': 90},
        'processed': {'frames': 9},
        'published': {'/cam/out': 9},
        'rejected': {},
        'partial': {},
        'lost': {'/cam/image': 0},
        'busy_s': 2.5,
        'policy': 'latest_set',
        'in_flight': 1,
        'input_rate_hz': 30.0,
        'output_rate_hz': 3.0,
        'compute_s': (0.3, 0.4),
        'latency_s': (0.32, 0.45),
        'latency_per_compute': (1.05, 1.2),
        'age_s': (0.33, 0.47),
        'age_per_compute': (1.1, 1.25),
        'fresh_rejected': 0,
        'fresh_superseded': 0,
        'fresh_lost': 0,
    }
    fields.update(changes)
    return NodeSnapshot(**fields)


def test_diagnostics_warn_names_superseded_sets_drops_and_dds_losses() -> None:
    ok = diagnostic_status('/n', _snapshot())
    assert ok.level == DiagnosticStatus.OK and ok.message == 'ok'
    values = {v.key: v.value for v in ok.values}
    assert values['overload_policy'] == 'latest_set'
    assert values['latency_s_max'] == '0.450'
    assert values['latency_per_compute_max'] == '1.20'
    assert values['age_s_median'] == '0.330' and values['age_per_compute_max'] == '1.25'
    assert values['lost_in_dds /cam/image'] == '0'
    warn = diagnostic_status(
        '/n',
        _snapshot(
            rejected={'superseded': 26, 'no_imu': 1},
            fresh_rejected=27,
            fresh_superseded=26,
            fresh_lost=4,
        ),
    )
    assert warn.level == DiagnosticStatus.WARN
    assert warn.message == (
        'output 3.0 Hz < input 30.0 Hz: 26 set(s) superseded by newer ones; dropped 1 input(s); '
        '4 message(s) lost in DDS (sequence gaps) since the last report'
    )
    assert {v.key: v.value for v in warn.values}['dropped superseded'] == '26'
