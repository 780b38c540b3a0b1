"""Argument checks shared by every layer (a value module: no I/O, no devices)."""

from __future__ import annotations

import math

__all__ = ["check_finite"]


def check_finite(name: str, value: float, lo: float | None = None, hi: float | None = None) -> float:
    """Return ``float(value)`` or raise ValueError naming ``name`` and the valid range.

    Strings and booleans are refused: ``move("0.01", ...)`` or ``set_intensity(True)`` is a
    caller's mistake, not a number.
    """
    if isinstance(value, (str, bytes, bool)):
        raise ValueError(f"{name} must be a number, got {value!r}")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    rng = f"[{'-inf' if lo is None else lo}, {'inf' if hi is None else hi}]"
    if not math.isfinite(v) or (lo is not None and v < lo) or (hi is not None and v > hi):
        raise ValueError(f"{name} must be a finite number in {rng}, got {value!r}")
    return v
