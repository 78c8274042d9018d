"""Offline replay: bag -> real rclpy nodes (in this process) -> results bag.

Every bag message on a topic that some node subscribes to is published through a real rclpy
publisher; replay then spins until each subscribing node has handled it and until every output
the nodes published has reached the recorder, so every frame is processed, in order. Like
``ros2 bag record -a`` during a play, the results bag holds the input messages too (ground truth
and frame names included), so it is self-contained for evaluation and pictures.

Deterministic: two replays of one bag give the same messages (topics, log times and CDR bytes)
except ``/replay/stats``, the one message that carries measured compute times.

A replay fails (ReplayError, and no results file appears) when the bag lacks a topic some node
subscribes to, or when a node was fed but published nothing (every input dropped).
"""

from __future__ import annotations

import json
import signal
import threading
import time
from collections import Counter
from collections.abc import Callable, Iterator, Sequence
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from std_msgs.msg import String
from tqdm import tqdm

from cog_ros.core.errors import CogError
from cog_ros.nodes.bagio import McapWriter, bag_topics, message_class, read_raw_messages
from cog_ros.nodes.console import default_params_file
from cog_ros.nodes.framework import CogNode
from cog_ros.nodes.registry import NODES

_QOS = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)


class ReplayError(CogError):
    """Replay could not deliver a message or collect a node's outputs in time."""


@dataclass
class ReplayReport:
    messages_in: int = 0
    messages_out: Counter[str] = field(default_factory=Counter)
    passthrough: int = 0
    rejected: dict[str, Counter[str]] = field(default_factory=dict)
    seconds: float = 0.0


def _make_nodes(names: Sequence[str], context: Context, params_file: Path | None) -> list[CogNode]:
    nodes = []
    for name in names:
        entry = NODES.get(name)
        if entry is None:
            raise ReplayError(f'unknown node {name!r}; available: {sorted(NODES)}')
        files = [f for f in (default_params_file(name), params_file) if f is not None]
        cli_args = ['--ros-args'] + [a for f in files for a in ('--params-file', str(f))]
        nodes.append(
            entry.factory(
                context=context,
                namespace=entry.replay_namespace,
                cli_args=cli_args,
                parameter_overrides=[
                    Parameter('sync.reliable_inputs', value=True),
                    Parameter('sync.process_every_set', value=True),
                ],
            )
        )
    return nodes


def _check_inputs_present(
    nodes: Sequence[CogNode], topics: dict[str, tuple[str, int]], bag: Path
) -> None:
    """Every topic a node subscribes to must be in the bag, or it could never produce output."""
    for node in nodes:
        missing = [t for t in node.input_topics if topics.get(t, ('', 0))[1] == 0]
        if missing:
            raise ReplayError(
                f'{bag} has no {", ".join(missing)} messages, which {node.get_name()} needs '
                f'(bag topics: {", ".join(sorted(topics)) or "none"})'
            )


def _check_outputs(nodes: Sequence[CogNode], bag: Path) -> None:
    """A node that was fed and published nothing failed on every input: no results bag."""
    for node in nodes:
        if not sum(node.published.values()):
            dropped = ', '.join(f'{r} {n}' for r, n in sorted(node.rejected.items()))
            raise ReplayError(
                f'{node.get_name()} published nothing for {bag}: every input was dropped '
                f'({dropped or "no drops counted"})'
            )


@contextmanager
def _interrupts_between_steps() -> Iterator[Callable[[], None]]:
    """Ctrl-C deferred to the points where the replay calls the yielded check (between
    executor steps and messages), which raises KeyboardInterrupt there. Raised asynchronously,
    it can land inside rclpy's C++ message conversion, which turns it into a RuntimeError
    (pybind11) and a traceback instead of the CLI's 'interrupted'. Off the main thread, or with
    SIGINT ignored, nothing changes."""
    pending: list[bool] = []

    def check() -> None:
        if pending:
            raise KeyboardInterrupt

    previous = signal.getsignal(signal.SIGINT)
    if threading.current_thread() is not threading.main_thread() or previous is signal.SIG_IGN:
        yield check
        return
    signal.signal(signal.SIGINT, lambda *_: pending.append(True))
    try:
        yield check
    finally:
        signal.signal(signal.SIGINT, previous)


def _spin_until(
    executor: SingleThreadedExecutor,
    done: Callable[[], bool],
    timeout_s: float,
    what: str,
    interrupted: Callable[[], None],
) -> None:
    deadline = time.monotonic() + timeout_s
    while not done():
        interrupted()
        if time.monotonic() > deadline:
            raise ReplayError(f'timed out after {timeout_s:.0f} s waiting for {what}')
        executor.spin_once(timeout_sec=0.01)


def replay_bag(
    in_bag: Path,
    out_bag: Path,
    node_names: Sequence[str],
    *,
    params_file: Path | None = None,
    timeout_s: float = 60.0,
    progress: bool = True,
) -> ReplayReport:
    """Run ``node_names`` over ``in_bag`` and record their outputs into ``out_bag`` (.mcap)."""
    report = ReplayReport()
    started = time.monotonic()
    topics = bag_topics(in_bag)
    context = Context()
    # No rclpy signal handlers: Ctrl-C must raise KeyboardInterrupt here (the CLI turns it into
    # 'interrupted', exit 130, nothing written) instead of silently shutting the context down.
    rclpy.init(context=context, args=[], signal_handler_options=SignalHandlerOptions.NO)
    executor = SingleThreadedExecutor(context=context)
    with ExitStack() as stack:
        interrupted = stack.enter_context(_interrupts_between_steps())
        stack.callback(rclpy.shutdown, context=context)
        stack.callback(executor.shutdown)
        nodes = _make_nodes(node_names, context, params_file)
        _check_inputs_present(nodes, topics, in_bag)
        io = Node('cog_ros_replay', context=context)
        for node in (*nodes, io):
            executor.add_node(node)
        consumers = {t: [n for n in nodes if t in n.input_topics] for t in topics}
        publishers = {
            t: io.create_publisher(message_class(msgtype), t, _QOS)
            for t, (msgtype, _) in topics.items()
            if consumers[t]
        }
        received: Counter[str] = Counter()
        with McapWriter(out_bag) as writer:
            current_time = [0]

            def recorder(topic: str, msgtype: str) -> Callable[[bytes], None]:
                def record(raw: bytes) -> None:
                    writer.write_raw(topic, msgtype, current_time[0], raw)
                    received[topic] += 1

                return record

            for node in nodes:
                for topic, msgtype in node.output_types.items():
                    io.create_subscription(
                        message_class(msgtype), topic, recorder(topic, msgtype), _QOS, raw=True
                    )
            _spin_until(
                executor,
                lambda: (
                    all(
                        p.get_subscription_count() >= len(consumers[t])
                        for t, p in publishers.items()
                    )
                    and all(
                        p.get_subscription_count() >= 1 for n in nodes for p in n.output_publishers
                    )
                ),
                timeout_s,
                'publishers and subscribers to match',
                interrupted,
            )
            total = sum(count for _, count in topics.values())
            for message in tqdm(
                read_raw_messages(in_bag),
                total=total,
                desc='replay',
                unit='msg',
                disable=not progress,
            ):
                interrupted()
                report.messages_in += 1
                current_time[0] = message.log_time_ns
                writer.write_raw(message.topic, message.msgtype, message.log_time_ns, message.raw)
                if message.topic not in publishers:
                    report.passthrough += 1
                    continue
                topic = message.topic
                expected = [(n, n.handled[topic] + 1) for n in consumers[topic]]
                publishers[topic].publish(message.raw)
                _spin_until(
                    executor,
                    lambda topic=topic, expected=expected: all(
                        n.handled[topic] >= count for n, count in expected
                    ),
                    timeout_s,
                    f'the nodes to handle {topic} @ {message.log_time_ns}',
                    interrupted,
                )
                _spin_until(
                    executor,
                    lambda: all(
                        received[t] >= n.published[t] for n in nodes for t in n.output_types
                    ),
                    timeout_s,
                    'node outputs to reach the recorder',
                    interrupted,
                )
            _check_outputs(nodes, in_bag)
            frames = topics.get('/dataset/frame', ('', 0))[1]
            stats = {
                'nodes': {
                    n.get_name(): {
                        'busy_s': n.busy_s,
                        'handled': dict(n.handled),
                        'processed': dict(n.processed),
                        'rejected': dict(n.rejected),
                    }
                    for n in nodes
                },
                'dataset_frames': frames,
                'seconds_per_frame': (sum(n.busy_s for n in nodes) / frames) if frames else None,
            }
            writer.write('/replay/stats', String(data=json.dumps(stats)), current_time[0])
        report.messages_out.update(received)
        report.rejected = {n.get_name(): Counter(n.rejected) for n in nodes}
    report.seconds = time.monotonic() - started
    return report
