"""MCAP bag files: write rclpy messages (atomically) and read raw CDR messages back.

Bags are single ``.mcap`` files in rosbag2 (Jazzy) layout, written with rosbags: ``ros2 bag play``,
rosbags' AnyReader and the mcap reader all open them. A bag is first written under a temporary
name in the destination folder and renamed only when complete, so a failed conversion never
leaves a file that looks valid.
"""

from __future__ import annotations

import importlib
import os
import shutil
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any

from rclpy.serialization import deserialize_message, serialize_message
from rosbags.highlevel import AnyReader
from rosbags.interfaces import Connection
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from cog_ros.core.errors import CogError


class BagError(CogError):
    """A bag cannot be read or written."""


def msgtype_of(msg: Any) -> str:
    """``pkg/msg/Name`` of an rclpy message instance or class."""
    cls = msg if isinstance(msg, type) else type(msg)
    return f'{cls.__module__.split(".")[0]}/msg/{cls.__name__}'


def message_class(msgtype: str) -> type:
    """The rclpy message class of ``pkg/msg/Name``."""
    package, _, name = msgtype.split('/')
    try:
        return getattr(importlib.import_module(f'{package}.msg'), name)
    except (ImportError, AttributeError):
        raise BagError(f'no Python message type for {msgtype!r} is installed') from None


class McapWriter:
    """Context manager writing one ``.mcap`` bag; the file appears only after a clean exit."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        if self.path.suffix != '.mcap':
            raise BagError(f'output bag must end in .mcap, got {self.path}')
        self._typestore = get_typestore(Stores.ROS2_JAZZY)
        self._connections: dict[str, Connection] = {}
        self._tmpdir: Path | None = None
        self._writer: Writer | None = None

    def __enter__(self) -> McapWriter:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._tmpdir = Path(tempfile.mkdtemp(prefix='.partial-', dir=self.path.parent))
        self._writer = Writer(self._tmpdir / 'bag', version=9, storage_plugin=StoragePlugin.MCAP)
        self._writer.open()
        return self

    def write_raw(self, topic: str, msgtype: str, stamp_ns: int, raw: bytes) -> None:
        assert self._writer is not None, 'use McapWriter as a context manager'
        connection = self._connections.get(topic)
        if connection is None:
            connection = self._writer.add_connection(topic, msgtype, typestore=self._typestore)
            self._connections[topic] = connection
        elif connection.msgtype != msgtype:
            raise BagError(f'{topic}: type {msgtype} differs from earlier {connection.msgtype}')
        self._writer.write(connection, int(stamp_ns), bytes(raw))

    def write(self, topic: str, msg: Any, stamp_ns: int) -> None:
        self.write_raw(topic, msgtype_of(msg), stamp_ns, serialize_message(msg))

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        assert self._writer is not None and self._tmpdir is not None
        try:
            self._writer.close()
            if exc_type is None:
                os.replace(self._tmpdir / 'bag' / 'bag.mcap', self.path)
        finally:
            shutil.rmtree(self._tmpdir, ignore_errors=True)


@dataclass(frozen=True, slots=True)
class RawMessage:
    topic: str
    msgtype: str
    log_time_ns: int
    raw: bytes

    def decode(self) -> Any:
        """The rclpy message."""
        return deserialize_message(self.raw, message_class(self.msgtype))


def read_raw_messages(path: Path, topics: list[str] | None = None) -> Iterator[RawMessage]:
    """Messages of a ``.mcap`` file or rosbag2 folder in log-time order; with ``topics``, only
    those on these topics (none when the bag has none of them)."""
    path = Path(path)
    if not path.exists():
        raise BagError(f'bag not found: {path}')
    try:
        with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
            connections = [c for c in reader.connections if topics is None or c.topic in topics]
            if not connections:  # rosbags reads every connection when given none
                return
            for connection, log_time, raw in reader.messages(connections=connections):
                yield RawMessage(connection.topic, connection.msgtype, log_time, bytes(raw))
    except CogError:
        raise
    except Exception as err:
        raise BagError(f'cannot read bag {path}: {err}') from None


def bag_topics(path: Path) -> dict[str, tuple[str, int]]:
    """``{topic: (msgtype, message count)}`` of a bag."""
    try:
        with AnyReader([Path(path)], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
            return {c.topic: (c.msgtype, c.msgcount) for c in reader.connections}
    except Exception as err:
        raise BagError(f'cannot read bag {path}: {err}') from None


def messages_by_log_time(path: Path, topics: dict[str, str]) -> Iterator[dict[str, Any]]:
    """Decoded messages grouped by log time, one dict ``{topics[topic]: message}`` per time
    that has a ``name`` entry (e.g. ``/dataset/frame``: the messages of one dataset frame
    share its log time in converted and replayed bags)."""
    pending: dict[str, Any] = {}
    time_ns: int | None = None
    for message in read_raw_messages(path, list(topics)):
        if message.log_time_ns != time_ns:
            if 'name' in pending:
                yield pending
            pending, time_ns = {}, message.log_time_ns
        pending[topics[message.topic]] = message.decode()
    if 'name' in pending:
        yield pending
