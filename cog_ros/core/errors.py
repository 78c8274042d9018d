"""The error hierarchy of the core library: one base, input errors that say expected vs actual."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


class CogError(Exception):
    """Base class of every error raised on purpose by cog_ros."""


class InputError(CogError, ValueError):
    """An argument has the wrong shape, dtype, range or content."""


class ShapeError(InputError):
    """An array does not have the expected shape."""


class DatasetError(InputError):
    """A dataset file is missing or malformed; the message names the file."""


class ConfigError(InputError):
    """A parameter file or mapping does not match its params dataclass."""


def check_shape(name: str, array: np.ndarray, dims: Sequence[int | None]) -> None:
    """Raise ShapeError unless ``array.shape`` matches ``dims`` (None = any size)."""
    if array.ndim != len(dims) or any(d is not None and d != s for d, s in zip(dims, array.shape)):
        expected = tuple('*' if d is None else d for d in dims)
        raise ShapeError(f'{name}: expected shape {expected}, got {tuple(array.shape)}')


def check_dtype(name: str, array: np.ndarray, allowed: Sequence[type | np.dtype]) -> None:
    """Raise InputError unless ``array.dtype`` is one of ``allowed``."""
    if not any(array.dtype == np.dtype(a) for a in allowed):
        names = ', '.join(np.dtype(a).name for a in allowed)
        raise InputError(f'{name}: expected dtype in ({names}), got {array.dtype.name}')
