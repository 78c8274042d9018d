"""What a node can measure about its inputs: DDS losses from sequence gaps, rates, timings.

DDS drops samples silently when a subscription's history queue overflows (sensor-data QoS keeps 5)
or when a best-effort sample is lost. rmw_fastrtps reports each sample's publication sequence
number; a jump from n to n + k means k - 1 samples of that publisher never reached the callback.
The estimate assumes one publisher per topic (a camera driver): the message info carries no
publisher id, so a sequence number that does not increase (a second publisher, or a restarted
one) restarts the count instead of being read as a loss, and samples lost after the last one
received cannot be seen.
"""

from __future__ import annotations

import statistics
from collections import deque
from dataclasses import dataclass, field


@dataclass
class SequenceGaps:
    """Per topic: samples lost between consecutive received publication sequence numbers."""

    lost: dict[str, int] = field(default_factory=dict)
    _last: dict[str, int] = field(default_factory=dict)

    def observe(self, topic: str, sequence_number: int | None) -> int:
        """Record a received sample; returns how many were lost just before it."""
        if sequence_number is None or sequence_number <= 0:  # rmw without sequence numbers
            return 0
        last = self._last.get(topic)
        self._last[topic] = sequence_number
        self.lost.setdefault(topic, 0)
        if last is None or sequence_number <= last:
            return 0
        missing = sequence_number - last - 1
        self.lost[topic] += missing
        return missing


@dataclass
class RecentTimes:
    """Median and maximum of the last ``size`` durations (seconds)."""

    size: int = 50
    _values: deque[float] = field(default_factory=deque)

    def add(self, seconds: float) -> None:
        self._values.append(seconds)
        while len(self._values) > self.size:
            self._values.popleft()

    def summary(self) -> tuple[float, float] | None:
        """(median, max), or None before the first value."""
        if not self._values:
            return None
        return statistics.median(self._values), max(self._values)


@dataclass
class RateMeter:
    """Events per second between consecutive :meth:`rate` calls."""

    _count: int = 0
    _time_s: float | None = None

    def rate(self, count: int, now_s: float) -> float | None:
        """The rate since the previous call, given the running total ``count``."""
        previous_count, previous_time = self._count, self._time_s
        self._count, self._time_s = count, now_s
        if previous_time is None or now_s <= previous_time:
            return None
        return (count - previous_count) / (now_s - previous_time)
