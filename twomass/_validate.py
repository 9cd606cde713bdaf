"""Small input checks shared by the core (messages name the bad field)."""
from __future__ import annotations

import math
import numbers


def check_finite(name: str, value) -> float:
    """Return ``value`` as a float, or raise ValueError naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"{name} must be a real number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return value


def check_positive(name: str, value) -> float:
    """Return ``value`` as a positive finite float, or raise ValueError."""
    value = check_finite(name, value)
    if value <= 0.0:
        raise ValueError(f"{name} must be positive, got {value!r}")
    return value


def check_range(name: str, value, lo: float, hi: float, *, allow_inf: bool = False) -> float:
    """Return ``value`` as a float in [lo, hi], or raise ValueError naming the range."""
    if allow_inf and isinstance(value, numbers.Real) and not isinstance(value, bool) \
            and value == math.inf:
        return math.inf
    value = check_finite(name, value)
    if not lo <= value <= hi:
        raise ValueError(f"{name} must be in [{lo:g}, {hi:g}], got {value!r}")
    return value
