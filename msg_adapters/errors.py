"""Errors raised by the message adapters (all are also ``ValueError`` except the base)."""

from __future__ import annotations

from cog_ros.core.errors import CogError


class AdapterError(CogError):
    """Base class of every error raised on purpose while converting a message."""


class UnsupportedEncodingError(AdapterError, ValueError):
    """An Image encoding this package does not convert; the message lists the supported ones."""


class MessageSizeError(AdapterError, ValueError):
    """A message's buffer or array lengths do not match its declared sizes."""


class MessageContentError(AdapterError, ValueError):
    """A message is well-formed but its values make no sense (e.g. an uncalibrated camera)."""
