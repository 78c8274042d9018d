"""std_msgs/String helpers (dataset frame names in bags)."""

from __future__ import annotations

from std_msgs.msg import String


def string_msg(text: str) -> String:
    return String(data=str(text))
