"""Errors raised by the message adapters (all are also ``ValueError`` except the base).

Each carries a short ``reason`` (snake_case) naming the kind of failure: the nodes count and
log rejected inputs per reason (``/diagnostics`` key ``dropped <reason>``), so one message
class such as MessageSizeError can still tell "data too short" from "data too long".
"""

from __future__ import annotations

from cog_ros.core.errors import CogError


class AdapterError(CogError):
    """Base class of every error raised on purpose while converting a message."""

    default_reason = 'bad_message'

    def __init__(self, message: str, *, reason: str | None = None) -> None:
        super().__init__(message)
        self.reason = reason or self.default_reason


class UnsupportedEncodingError(AdapterError, ValueError):
    """An Image encoding this package does not convert; the message lists the supported ones."""

    default_reason = 'unsupported_encoding'


class MessageSizeError(AdapterError, ValueError):
    """A message's buffer or array lengths do not match its declared sizes."""

    default_reason = 'bad_message_size'


class MessageContentError(AdapterError, ValueError):
    """A message is well-formed but its values make no sense (e.g. an uncalibrated camera)."""

    default_reason = 'bad_message_content'


def reason_of(error: BaseException) -> str:
    """The counting key of a rejected input: the error's ``reason``, else its class name."""
    reason = getattr(error, 'reason', None)
    return reason if isinstance(reason, str) and reason else type(error).__name__
