"""Log throttling per reason: one warning per reason and period, saying how many were skipped.

rclpy's ``throttle_duration_sec`` throttles per call site, so one frequent reason silences all
the others logged from the same line. Here every reason has its own clock.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field


@dataclass
class ReasonThrottle:
    """``admit(reason)`` says whether to log now; its value is how many were suppressed."""

    period_s: float = 5.0
    clock: Callable[[], float] = time.monotonic
    _last: dict[str, float] = field(default_factory=dict)
    _suppressed: dict[str, int] = field(default_factory=dict)

    def admit(self, reason: str) -> int | None:
        """None while ``reason`` was logged less than ``period_s`` ago (counted as suppressed);
        otherwise the number suppressed since the last time it was logged (and it resets)."""
        now = self.clock()
        last = self._last.get(reason)
        if last is not None and now - last < self.period_s:
            self._suppressed[reason] = self._suppressed.get(reason, 0) + 1
            return None
        self._last[reason] = now
        return self._suppressed.pop(reason, 0)

    @property
    def suppressed(self) -> dict[str, int]:
        """Messages not logged yet, per reason (since each reason's last log line)."""
        return dict(self._suppressed)
