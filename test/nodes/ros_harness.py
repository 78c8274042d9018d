"""Helpers for node tests: a private Context + executor, matching waits, spinning until done."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

RELIABLE = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)


@contextmanager
def ros_context() -> Iterator[tuple[Context, SingleThreadedExecutor]]:
    context = Context()
    rclpy.init(context=context, args=[])
    executor = SingleThreadedExecutor(context=context)
    try:
        yield context, executor
    finally:
        executor.shutdown()
        rclpy.shutdown(context=context)


def spin_until(
    executor: SingleThreadedExecutor, done: Callable[[], bool], timeout_s: float = 20.0
) -> bool:
    deadline = time.monotonic() + timeout_s
    while not done():
        if time.monotonic() > deadline:
            return False
        executor.spin_once(timeout_sec=0.01)
    return True


class Collector:
    """Subscribes to topics and keeps what arrives."""

    def __init__(self, node: Node, topics: dict[str, type]) -> None:
        self.messages: dict[str, list] = {t: [] for t in topics}
        self.subscriptions = [
            node.create_subscription(msg_type, topic, self.messages[topic].append, RELIABLE)
            for topic, msg_type in topics.items()
        ]
