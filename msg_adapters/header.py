"""Header and time stamp helpers (builtin_interfaces/Time <-> int nanoseconds)."""

from __future__ import annotations

from typing import Any

from builtin_interfaces.msg import Time
from std_msgs.msg import Header

from cog_ros.core.errors import InputError

NS_PER_S = 1_000_000_000
_INT32_MIN, _INT32_MAX = -(2**31), 2**31 - 1


def stamp_to_ns(stamp: Any) -> int:
    """Nanoseconds of a ``builtin_interfaces/Time``-like object (fields ``sec``, ``nanosec``)."""
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


def ns_to_stamp(stamp_ns: int) -> Time:
    """A ``builtin_interfaces/Time`` from integer nanoseconds (``nanosec`` is always >= 0)."""
    stamp_ns = int(stamp_ns)
    sec, nanosec = divmod(stamp_ns, NS_PER_S)
    if not _INT32_MIN <= sec <= _INT32_MAX:
        raise InputError(f'stamp_ns: expected seconds within int32, got {stamp_ns} ns')
    return Time(sec=sec, nanosec=nanosec)


def header_stamp_ns(msg: Any) -> int:
    """Nanoseconds of ``msg.header.stamp`` for any stamped message."""
    return stamp_to_ns(msg.header.stamp)


def make_header(stamp_ns: int = 0, frame_id: str = '') -> Header:
    """A ``std_msgs/Header`` with the given stamp (int nanoseconds) and frame."""
    return Header(stamp=ns_to_stamp(stamp_ns), frame_id=str(frame_id))


def resolve_header(header: Any | None, frame_id: str = '', stamp_ns: int = 0) -> Header:
    """A fresh Header: a copy of ``header`` if given, else one made from ``frame_id``/``stamp_ns``.

    Builders accept either form; passing both is ambiguous and rejected.
    """
    if header is None:
        return make_header(stamp_ns, frame_id)
    if frame_id or stamp_ns:
        raise InputError(
            f'pass either header or frame_id/stamp_ns, got header and '
            f'frame_id={frame_id!r}, stamp_ns={stamp_ns}'
        )
    return make_header(stamp_to_ns(header.stamp), header.frame_id)
