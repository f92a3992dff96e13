"""Checks on a detector's keyword parameters, each a one-line :class:`DetectorError`.

Written so that NaN fails them (``nu <= 0`` is False for NaN: a detector built with it never
fires, without a word), and a float or a string where a whole number goes is refused, not
turned into a ``TypeError`` deep inside the first update.
"""

from __future__ import annotations

import math
import numbers

from topolog.errors import DetectorError


def positive(name: str, value: object) -> float:
    """Return ``value`` as a float when it is a finite number above 0."""
    number = _real(value)
    if number is None or not number > 0:
        raise DetectorError(f"{name} must be a finite number > 0, got {value!r}")
    return number


def at_least_zero(name: str, value: object) -> float:
    """Return ``value`` as a float when it is a finite number of at least 0."""
    number = _real(value)
    if number is None or not number >= 0:
        raise DetectorError(f"{name} must be a finite number >= 0, got {value!r}")
    return number


def whole(name: str, value: object, low: int, high: int | None = None) -> int:
    """Return ``value`` when it is a whole number in ``[low, high]`` (``high`` None: no top)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise DetectorError(f"{name} must be a whole number, got {value!r}")
    number = int(value)
    if number < low or (high is not None and number > high):
        span = f"from {low} to {high}" if high is not None else f">= {low}"
        raise DetectorError(f"{name} must be {span}, got {number}")
    return number


def _real(value: object) -> float | None:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        return None
    number = float(value)
    return number if math.isfinite(number) else None
