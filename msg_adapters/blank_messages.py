"""Default-valued ROS messages built about twice as fast as their generated constructors.

A generated constructor (``Marker()``) builds every nested message through its own constructor,
imports inside ``__init__`` and evaluates ``kwargs.get(name, Default())`` for every field; for a
visualization_msgs/Marker that is ~17 µs, which dominates a MarkerArray of 50 labelled boxes.
``blank_factory(Marker)`` inspects one constructed instance once and returns a function that
fills a new instance's fields directly: immutable defaults (numbers, strings, the field-check
flag) are shared, everything mutable (nested messages, sequences, arrays) is new per call, so
two blanks never alias. The result compares equal to ``Marker()`` and serializes to the same
bytes (test/adapters/test_blank_messages.py checks both, so a change in the generated classes
fails there rather than silently here).
"""

from __future__ import annotations

import array
import functools
from collections.abc import Callable
from typing import Any, TypeVar

import numpy as np

MessageT = TypeVar('MessageT')


def _is_message(value: Any) -> bool:
    return hasattr(type(value), 'get_fields_and_field_types')


def blank_factory(message_type: type[MessageT]) -> Callable[[], MessageT]:
    """A function returning a new default-valued ``message_type`` on each call (see module doc)."""
    if not _is_message(message_type()):
        raise TypeError(f'{message_type!r} is not a generated ROS message class')
    prototype = message_type()
    shared: list[tuple[Callable[[Any, Any], None], Any]] = []
    fresh: list[tuple[Callable[[Any, Any], None], Callable[[], Any]]] = []
    for slot in message_type.__slots__:  # type: ignore[attr-defined]
        set_slot = getattr(message_type, slot).__set__
        value = getattr(prototype, slot)
        if _is_message(value):
            fresh.append((set_slot, blank_factory(type(value))))
        elif isinstance(value, list):
            fresh.append((set_slot, list))
        elif isinstance(value, array.array):
            fresh.append((set_slot, functools.partial(array.array, value.typecode)))
        elif isinstance(value, np.ndarray):
            fresh.append((set_slot, value.copy))
        elif isinstance(value, (bool, int, float, str, bytes)):
            shared.append((set_slot, value))
        else:
            raise TypeError(
                f'{message_type.__name__}.{slot}: unexpected default of type {type(value)!r}'
            )
    shared_fields, fresh_fields, new = tuple(shared), tuple(fresh), message_type.__new__

    def make() -> MessageT:
        message = new(message_type)
        for set_slot, value in shared_fields:
            set_slot(message, value)
        for set_slot, build in fresh_fields:
            set_slot(message, build())
        return message

    make.__doc__ = f'A new default-valued {message_type.__name__} (``blank_factory``).'
    return make
