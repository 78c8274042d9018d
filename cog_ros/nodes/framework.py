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
"""

from __future__ import annotations

import os
import sys
import time
import traceback
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.exceptions import NameValidationException, ParameterException
from rclpy.executors import ExternalShutdownException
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
from cog_ros.nodes.package_files import find_config_file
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
        self.busy_s = 0.0  # time spent in input callbacks (benchmarks, seconds per frame)
        self._rejected_reported = 0
        self._drop_log = ReasonThrottle(DROP_LOG_PERIOD_S)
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
            msg_type, topic, lambda msg: self._guarded(resolved, callback, msg, key), qos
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
    ) -> TimeSynchronizer | ApproximateTimeSynchronizer:
        """Subscribe to ``inputs`` ((type, topic) pairs) and call ``callback`` with one message
        of each once their stamps match (exactly, or within ``slop_s``). Messages evicted
        without a match are logged and counted (each message once); a set the callback rejects
        (raises) counts once under its reason, one it accepts once in ``processed[name]``."""
        names = [topic for _, topic in inputs]

        def on_set(*msgs: Any) -> None:
            self._run_counted(
                name, callback, msgs, f'{name} @ {header_stamp_ns(msgs[0]) * 1e-9:.3f} s'
            )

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
        return synchronizer

    def publish_diagnostics(self) -> None:
        """Counters on /diagnostics: WARN while inputs were dropped since the last report."""
        total_rejected = sum(self.rejected.values())
        fresh = total_rejected - self._rejected_reported
        self._rejected_reported = total_rejected
        values = (
            [KeyValue(key=f'handled {t}', value=str(n)) for t, n in sorted(self.handled.items())]
            + [
                KeyValue(key=f'processed {k}', value=str(n))
                for k, n in sorted(self.processed.items())
            ]
            + [
                KeyValue(key=f'published {t}', value=str(n))
                for t, n in sorted(self.published.items())
            ]
            + [
                KeyValue(key=f'dropped {r}', value=str(n))
                for r, n in sorted(self.rejected.items())
            ]
            + [KeyValue(key='busy_s', value=f'{self.busy_s:.3f}')]
        )
        status = DiagnosticStatus(
            level=DiagnosticStatus.WARN if fresh else DiagnosticStatus.OK,
            name=self.get_fully_qualified_name(),
            message=f'dropped {fresh} input(s) since the last report' if fresh else 'ok',
            hardware_id='',
            values=values,
        )
        self._diagnostics.publish(
            DiagnosticArray(
                header=make_header(self.get_clock().now().nanoseconds), status=[status]
            )
        )

    # -- bookkeeping ----------------------------------------------------------------------------
    def reject(self, reason: str, detail: str) -> None:
        """Count a dropped input under ``reason`` and log it (throttled per reason); the node
        continues."""
        self.rejected[reason] += 1
        suppressed = self._drop_log.admit(reason)
        if suppressed is None:
            return
        skipped = (
            f'; {suppressed} more not logged in the last {DROP_LOG_PERIOD_S:g} s'
            if suppressed
            else ''
        )
        self.get_logger().warning(
            f'dropped input ({reason}, {self.rejected[reason]} so far{skipped}): {detail}'
        )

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
            self.rejected[INTERNAL_ERROR] += 1
            suppressed = self._drop_log.admit(INTERNAL_ERROR)
            if suppressed is not None:
                skipped = f' ({suppressed} more since the last report)' if suppressed else ''
                self.get_logger().error(
                    f'internal error on {where}{skipped}:\n{traceback.format_exc()}'
                )
        else:
            if name is not None:
                self.processed[name] += 1

    def _guarded(
        self, topic: str, callback: Callable[[Any], None], msg: Any, processed: str | None
    ) -> None:
        started = time.perf_counter()
        try:
            self._run_counted(processed, callback, (msg,), f'on {topic}')
        finally:
            self.handled[topic] += 1
            self.busy_s += time.perf_counter() - started


def default_params_file(node_name: str) -> Path | None:
    """``config/<node>.yaml`` from the work tree or the installed share/cog_ros/config."""
    return find_config_file(f'{node_name}.yaml')


def _debug_requested(argv: list[str]) -> bool:
    """``--log-level debug`` (or ``NAME:=debug``) among the ROS arguments, or COG_ROS_DEBUG=1."""
    if os.environ.get('COG_ROS_DEBUG', '') not in ('', '0'):
        return True
    levels = [argv[i + 1] for i, a in enumerate(argv[:-1]) if a == '--log-level']
    return any(level.rpartition(':=')[2].lower() == 'debug' for level in levels)


class _BadRosArguments(Exception):
    """rclpy.init refused the command line (a malformed -p, -r or --params-file)."""


# What a user can cause at start-up (arguments, parameter values, files): one line, exit code 2.
STARTUP_ERRORS = (CogError, ParameterException, NameValidationException, _BadRosArguments)


def run_node(node_factory: Callable[..., Node], node_name: str, args: list[str] | None) -> None:
    """Console-script main: spin one node with the package's default params file applied first.

    A start-up error caused by the user (a bad parameter value or file) prints one line and
    exits with code 2; the traceback only with ``--ros-args --log-level debug``.
    """
    argv = list(sys.argv if args is None else args)
    params_file = default_params_file(node_name)
    if params_file is not None:
        # The packaged YAML goes first so that a user's --params-file / -p override it.
        argv = [argv[0], '--ros-args', '--params-file', str(params_file), *argv[1:]]
    node = None
    try:
        try:
            rclpy.init(args=argv)
        except Exception as err:  # rclpy's RCLError has no public name
            raise _BadRosArguments(str(err)) from err
        try:
            node = node_factory()
        except Exception:
            if not rclpy.ok():  # Ctrl-C while the node was being built: not an error
                return
            raise
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except STARTUP_ERRORS as err:
        if _debug_requested(argv):
            traceback.print_exc()
        message = ' '.join(str(err).split()) or type(err).__name__
        print(
            f'{node_name}: error: {message} (--ros-args --log-level debug for the traceback)',
            file=sys.stderr,
        )
        raise SystemExit(2) from None
    finally:
        if node is not None:
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
