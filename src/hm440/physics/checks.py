"""Input checks shared by the physics API: bad input raises ValueError naming
the quantity (never a silent clamp, never a NaN that travels on)."""
from __future__ import annotations

import math


def finite(name: str, value) -> float:
    """Return ``value`` as float; ValueError if it is not a finite number."""
    if type(value) is float and value - value == 0.0:  # the common case: a finite float
        return value
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(x):
        raise ValueError(f"{name} must be finite, got {x!r}")
    return x


def nonnegative(name: str, value) -> float:
    """Finite and >= 0 (pressures, geometry)."""
    x = finite(name, value)
    if x < 0.0:
        raise ValueError(f"{name} must not be negative, got {x!r}")
    return x


def in_range(name: str, value, lo: float, hi: float) -> float:
    """Finite and within [lo, hi] (throttle angle)."""
    x = finite(name, value)
    if x < lo or x > hi:
        raise ValueError(f"{name} must lie in [{lo:g}, {hi:g}], got {x!r}")
    return x
