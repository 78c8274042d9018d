"""A small node framework: params from a dataclass, QoS, counted inputs and outputs, sync.

Every input callback is wrapped so that a bad message is logged with its reason, counted, and
the node carries on with the next one. Counters are per instance: ``handled`` (messages per input
topic), ``processed`` (inputs that were used: synchronized sets per callback name, or single
messages such as an Imu), ``rejected`` (per reason: each rejected set or message counts once) and
``published`` (messages per output topic). Every input unit therefore ends up in exactly one of
``processed`` and ``rejected`` (sets still waiting for their partners aside); the in-process
replay uses ``handled`` to know when a message has been fully processed. Rejections are logged
throttled per reason (:class:`~cog_ros.nodes.throttle.ReasonThrottle`), with the number of
similar messages not logged.

Overload policy (``sync.process_every_set``): in sensor mode (false) the executor thread only
receives and synchronizes; each complete set goes to a one-slot mailbox and a worker thread
computes the newest one (:class:`~cog_ros.nodes.latest_worker.LatestSetWorker`), so a set that
waited while a newer one arrived is rejected as ``superseded`` and /diagnostics, timers and
parameter services stay on time. In replay mode (true) every set is computed, in order, in the
executor thread. Samples DDS lost before they reached a callback are estimated from publication
sequence gaps (``lost``, per topic, see :mod:`~cog_ros.nodes.input_stats`). ``partial`` counts
processed sets whose outputs were incomplete (e.g. no flow across a gap), per reason.
"""

from __future__ import annotations

import functools
import threading
import time
import traceback
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, TypeVar

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.qos import (
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
    qos_profile_sensor_data,
)

from cog_ros.core.config import SyncParams
from cog_ros.core.errors import CogError
from cog_ros.nodes.bagio import msgtype_of
from cog_ros.nodes.diagnostics import NodeSnapshot, diagnostic_status
from cog_ros.nodes.input_stats import RateMeter, RecentTimes, SequenceGaps
from cog_ros.nodes.latest_worker import LatestSetWorker
from cog_ros.nodes.params import declare_params, unknown_parameter_overrides
from cog_ros.nodes.throttle import ReasonThrottle
from msg_adapters.errors import reason_of
from msg_adapters.header import header_stamp_ns, make_header
from msg_adapters.sync import ApproximateTimeSynchronizer, TimeSynchronizer

P = TypeVar('P')

OUTPUT_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE
)
DROP_LOG_PERIOD_S = 5.0  # per reason
INTERNAL_ERROR = 'internal_error'
SUPERSEDED = 'superseded'  # sensor mode: a newer set arrived before the worker was free
SHUTDOWN = 'shutdown'  # the node stopped before (or while) computing the set
WORKER_JOIN_TIMEOUT_S = 30.0


@dataclass(frozen=True, slots=True, eq=False)
class _PendingSet:
    """A synchronized set on its way to the compute."""

    msgs: tuple
    where: str  # for log lines: 'name @ stamp'
    arrived_s: float  # time.monotonic() when the set completed
    previous: tuple | None  # the set completed before it (with_previous only)


class CountingPublisher:
    """A publisher that counts what it sent (the replay waits for the recorder to match it)."""

    def __init__(self, publisher: Publisher, counts: Counter[str]) -> None:
        self._publisher = publisher
        self._counts = counts

    @property
    def topic_name(self) -> str:
        return self._publisher.topic_name

    def publish(self, msg: Any) -> None:
        self._publisher.publish(msg)
        self._counts[self._publisher.topic_name] += 1

    def get_subscription_count(self) -> int:
        return self._publisher.get_subscription_count()


class CogNode(Node):
    """Base class of the cog_ros nodes; subclasses only wire topics and call the core."""

    def __init__(self, node_name: str, params_cls: type[P], **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        self.params: P = declare_params(self, params_cls)
        unknown = unknown_parameter_overrides(self)
        if unknown:
            self.get_logger().warning(
                f'ignoring unknown parameter(s) (not declared by {node_name}): '
                + '; '.join(unknown)
            )
        self.handled: Counter[str] = Counter()
        self.processed: Counter[str] = Counter()
        self.published: Counter[str] = Counter()
        self.rejected: Counter[str] = Counter()
        self.partial: Counter[str] = Counter()
        self.lost = SequenceGaps()
        self.busy_s = 0.0  # time spent in input callbacks and computes (seconds per frame)
        self._books = threading.RLock()  # the counters: the worker thread updates them too
        self._reported = (0, 0, 0)  # rejected, superseded and lost at the last /diagnostics
        self._drop_log = ReasonThrottle(DROP_LOG_PERIOD_S)
        self._compute_times = RecentTimes()
        self._latencies = RecentTimes()
        self._latency_ratios = RecentTimes()  # each set's latency / its own compute time
        self._age_ratios = RecentTimes()  # each set's age at publishing / its own compute time
        self._ages = RecentTimes()
        self._input_rate = RateMeter()
        self._output_rate = RateMeter()
        self._synchronizers: list[TimeSynchronizer | ApproximateTimeSynchronizer] = []
        self._set_names: list[str] = []
        self._workers: list[LatestSetWorker] = []
        self.context.on_shutdown(self._stop_workers)
        period_s = self.params.diagnostics.period_s
        if period_s > 0:
            self._diagnostics = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
            self.create_timer(period_s, self.publish_diagnostics)
        self.input_topics: list[str] = []
        self.output_types: dict[str, str] = {}
        self.output_publishers: list[CountingPublisher] = []

    # -- wiring ---------------------------------------------------------------------------------
    def input_qos(self, sync: SyncParams) -> QoSProfile:
        """Sensor-data QoS (REP 2003) unless ``reliable_inputs`` (bag replay) is set."""
        if sync.reliable_inputs:
            return QoSProfile(
                history=HistoryPolicy.KEEP_LAST,
                depth=max(sync.queue_size, 10),
                reliability=ReliabilityPolicy.RELIABLE,
            )
        return qos_profile_sensor_data

    def subscribe(
        self,
        msg_type: type,
        topic: str,
        callback: Callable[[Any], None],
        qos: QoSProfile,
        *,
        processed: str | None = None,
    ) -> None:
        """Subscribe with a guarded callback; ``processed``: count each message that the
        callback accepts (returns from) under this name (None: the callback counts itself)."""
        resolved = self.resolve_topic_name(topic)
        key = None if processed is None else self.resolve_topic_name(processed)
        self.create_subscription(
            msg_type,
            topic,
            lambda msg, info: self._guarded(resolved, callback, msg, key, info),
            qos,
        )
        self.input_topics.append(resolved)

    def advertise(self, msg_type: type, topic: str) -> CountingPublisher:
        publisher = CountingPublisher(
            self.create_publisher(msg_type, topic, OUTPUT_QOS), self.published
        )
        self.output_types[publisher.topic_name] = msgtype_of(msg_type)
        self.output_publishers.append(publisher)
        return publisher

    def subscribe_synchronized(
        self,
        sync: SyncParams,
        inputs: list[tuple[type, str]],
        callback: Callable[..., None],
        *,
        name: str = 'frames',
        with_previous: bool = False,
    ) -> TimeSynchronizer | ApproximateTimeSynchronizer:
        """Subscribe to ``inputs`` ((type, topic) pairs) and call ``callback`` with one message
        of each once their stamps match (exactly, or within ``slop_s``). Messages evicted
        without a match are logged and counted (each message once); a set the callback rejects
        (raises) counts once under its reason, one it accepts once in ``processed[name]``.

        ``with_previous``: also pass ``previous=``, the set the synchronizer completed just
        before this one (None for the first), whether or not it was computed: what frame-to-
        frame algorithms need when sensor mode skips sets."""
        names = [topic for _, topic in inputs]

        def compute(pending: _PendingSet) -> None:
            run = callback
            if with_previous:
                run = functools.partial(callback, previous=pending.previous)
            self._compute_set(name, run, pending, in_worker=worker is not None)

        worker = None
        if not sync.process_every_set:
            worker = LatestSetWorker(
                compute,
                on_superseded=lambda pending: self.reject(
                    SUPERSEDED,
                    f'{pending.where} superseded by a newer set while computing (sensor mode '
                    'keeps only the newest set; process_every_set: true to compute all)',
                ),
                name=f'{self.get_name()}.{name}',
            )
            self._workers.append(worker)
        last_set: list[tuple | None] = [None]

        def on_set(*msgs: Any) -> None:
            previous, last_set[0] = last_set[0], msgs
            pending = _PendingSet(
                msgs,
                f'{name} @ {header_stamp_ns(msgs[0]) * 1e-9:.3f} s',
                time.monotonic(),
                previous if with_previous else None,
            )
            if worker is None:
                compute(pending)
            else:
                worker.submit(pending)

        def on_drop(index: int, stamp_ns: int, reason: str) -> None:
            self.reject(
                f'unsynchronized_{reason}',
                f'{names[index]} @ {stamp_ns * 1e-9:.3f} s never matched the other inputs '
                f'({reason}; missing camera_info or stamps further apart than slop_s?)',
            )

        synchronizer: TimeSynchronizer | ApproximateTimeSynchronizer
        if sync.exact_sync:
            synchronizer = TimeSynchronizer(len(inputs), sync.queue_size, on_set, on_drop=on_drop)
        else:
            synchronizer = ApproximateTimeSynchronizer(
                len(inputs), sync.queue_size, sync.slop_s, on_set, on_drop=on_drop
            )
        qos = self.input_qos(sync)
        for index, (msg_type, topic) in enumerate(inputs):

            def add(msg: Any, index: int = index) -> None:
                synchronizer.add(index, msg, header_stamp_ns(msg))

            self.subscribe(msg_type, topic, add, qos)
        self._synchronizers.append(synchronizer)
        self._set_names.append(name)
        return synchronizer

    @property
    def sets_completed(self) -> int:
        """Synchronized sets completed so far (each then computed, superseded or rejected)."""
        return sum(s.fired for s in self._synchronizers)

    # -- the worker threads ---------------------------------------------------------------------
    def idle(self) -> bool:
        """Nothing computing or waiting on a worker thread (always True in replay mode)."""
        return all(worker.in_flight == 0 for worker in self._workers)

    def _stop_workers(self, join_timeout_s: float = 0.0) -> None:
        for worker in self._workers:
            if worker.stop(join_timeout_s=join_timeout_s) is not None:
                with self._books:
                    self.rejected[SHUTDOWN] += 1

    def destroy_node(self) -> None:
        self._stop_workers(WORKER_JOIN_TIMEOUT_S)
        super().destroy_node()

    def publish_diagnostics(self) -> None:
        """Counters, rates and timings on /diagnostics; WARN while inputs were dropped or lost
        since the last report (sensor mode: also when sets were superseded)."""
        now_s = time.monotonic()
        with self._books:
            reported = (
                sum(self.rejected.values()),
                self.rejected[SUPERSEDED],
                sum(self.lost.lost.values()),
            )
            fresh = [now - before for now, before in zip(reported, self._reported, strict=True)]
            self._reported = reported
            sets_in = self.sets_completed
            sets_done = sum(self.processed[k] for k in self._set_names)
            snapshot = NodeSnapshot(
                handled=dict(self.handled),
                processed=dict(self.processed),
                published=dict(self.published),
                rejected=dict(self.rejected),
                partial=dict(self.partial),
                lost=dict(self.lost.lost),
                busy_s=self.busy_s,
                policy='latest_set' if self._workers else 'every_set',
                in_flight=sum(w.in_flight for w in self._workers),
                input_rate_hz=self._input_rate.rate(sets_in, now_s),
                output_rate_hz=self._output_rate.rate(sets_done, now_s),
                compute_s=self._compute_times.summary(),
                latency_s=self._latencies.summary(),
                latency_per_compute=self._latency_ratios.summary(),
                age_s=self._ages.summary(),
                age_per_compute=self._age_ratios.summary(),
                fresh_rejected=fresh[0],
                fresh_superseded=fresh[1],
                fresh_lost=fresh[2],
            )
        status = diagnostic_status(self.get_fully_qualified_name(), snapshot)
        self._diagnostics.publish(
            DiagnosticArray(
                header=make_header(self.get_clock().now().nanoseconds), status=[status]
            )
        )

    # -- bookkeeping ----------------------------------------------------------------------------
    def reject(self, reason: str, detail: str) -> None:
        """Count a dropped input under ``reason`` and log it (throttled per reason); the node
        continues. Thread-safe."""
        with self._books:
            self.rejected[reason] += 1
            so_far = self.rejected[reason]
            suppressed = self._drop_log.admit(reason)
        if suppressed is None:
            return
        skipped = (
            f'; {suppressed} more not logged in the last {DROP_LOG_PERIOD_S:g} s'
            if suppressed
            else ''
        )
        log = self.get_logger()
        # Superseded sets are the sensor-mode policy at work (diagnostics WARN), not bad input.
        (log.info if reason == SUPERSEDED else log.warning)(
            f'dropped input ({reason}, {so_far} so far{skipped}): {detail}'
        )

    def _compute_set(
        self, name: str, callback: Callable[..., None], pending: _PendingSet, *, in_worker: bool
    ) -> None:
        """One synchronized set: counted, timed (compute; latency from the set's completion to
        the end of its outputs; in sensor mode also the age of its newest stamp by then)."""
        started = time.perf_counter()
        self._run_counted(name, callback, pending.msgs, pending.where)
        elapsed = time.perf_counter() - started
        # Age needs stamps on the node's clock (a live sensor); replayed stamps are old.
        age_s = (
            (self.get_clock().now().nanoseconds - max(map(header_stamp_ns, pending.msgs))) * 1e-9
            if in_worker
            else None
        )
        with self._books:
            self._compute_times.add(elapsed)
            latency_s = time.monotonic() - pending.arrived_s
            self._latencies.add(latency_s)
            self._latency_ratios.add(latency_s / max(elapsed, 1e-9))
            if age_s is not None:
                self._ages.add(age_s)
                self._age_ratios.add(age_s / max(elapsed, 1e-9))
            if in_worker:  # in replay mode the input callback's time already includes it
                self.busy_s += elapsed

    def note_partial(self, reason: str) -> None:
        """Count a processed set whose outputs were incomplete (thread-safe)."""
        with self._books:
            self.partial[reason] += 1

    def _run_counted(
        self, name: str | None, callback: Callable[..., None], msgs: tuple, where: str
    ) -> None:
        """``callback(*msgs)``: counted in ``processed[name]`` when it returns (name None: not
        counted), as a rejection with the error's reason when it raises."""
        try:
            callback(*msgs)
        except CogError as err:
            self.reject(reason_of(err), f'{where}: {err}')
        except Exception:
            if not self.context.ok():  # shut down while computing: publishing fails
                with self._books:
                    self.rejected[SHUTDOWN] += 1
                return
            with self._books:
                self.rejected[INTERNAL_ERROR] += 1
                suppressed = self._drop_log.admit(INTERNAL_ERROR)
            if suppressed is not None:
                skipped = f' ({suppressed} more since the last report)' if suppressed else ''
                self.get_logger().error(
                    f'internal error on {where}{skipped}:\n{traceback.format_exc()}'
                )
        else:
            if name is not None:
                with self._books:
                    self.processed[name] += 1

    def _guarded(
        self,
        topic: str,
        callback: Callable[[Any], None],
        msg: Any,
        processed: str | None,
        info: dict[str, Any] | None = None,
    ) -> None:
        started = time.perf_counter()
        if info is not None:
            with self._books:
                self.lost.observe(topic, info.get('publication_sequence_number'))
        try:
            self._run_counted(processed, callback, (msg,), f'on {topic}')
        finally:
            with self._books:
                self.handled[topic] += 1
                self.busy_s += time.perf_counter() - started
