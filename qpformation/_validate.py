"""Input checks shared by the model classes (private)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from .errors import InvalidInputError, InvalidTypeError

__all__: list[str] = []


def name(value: Any, field: str) -> str:
    """Return ``value`` if it is a non-empty robot name, else raise naming ``field``."""
    if not isinstance(value, str):
        raise InvalidTypeError(f"{field} must be a robot name (str), got {value!r}")
    if not value:
        raise InvalidInputError(f"{field} must be a non-empty robot name")
    return value


def real(value: Any, field: str, *, positive: bool = False, nonnegative: bool = False,
         allow_inf: bool = False) -> float:
    """Return ``value`` as a float after checking it is a finite (or allowed inf) number."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise InvalidTypeError(f"{field} must be a number, got {value!r}")
    x = float(value)
    if math.isnan(x):
        raise InvalidInputError(f"{field} must be a number, got NaN")
    if math.isinf(x) and not (allow_inf and x > 0):
        raise InvalidInputError(f"{field} must be finite, got {x}")
    if positive and not x > 0:
        raise InvalidInputError(f"{field} must be > 0, got {x}")
    if nonnegative and not x >= 0:
        raise InvalidInputError(f"{field} must be >= 0, got {x}")
    return x


def point(value: Any, field: str) -> tuple[float, float]:
    """Return a finite planar point ``(x, y)`` [m], else raise naming ``field``."""
    plain = plain_point(value)
    if plain is not None:
        return plain
    if isinstance(value, (str, bytes)) or not isinstance(value, (Sequence, np.ndarray)):
        raise InvalidTypeError(f"{field} must be a point (x, y), got {value!r}")
    if len(value) != 2:
        raise InvalidInputError(f"{field} must be a point (x, y) of 2 numbers, got {value!r}")
    x = real(value[0], f"{field}[0]")
    y = real(value[1], f"{field}[1]")
    return (x, y)


def plain_point(value: Any) -> tuple[float, float] | None:
    """``value`` if it is a tuple of two finite floats (the common case, fast), else None."""
    if type(value) is tuple and len(value) == 2:
        x, y = value
        if type(x) is float and type(y) is float and math.isfinite(x) and math.isfinite(y):
            return value
    return None
