"""Input checks shared by every public record: each failure names the field."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np


def _short(value, limit: int = 80) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 1] + "…"


def finite(name: str, value: float) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected a number, got {_short(value)}") from None
    except OverflowError:  # an integer beyond the float range (10**400)
        raise ValueError(f"{name}: must be finite, got an integer of {len(str(abs(value)))} digits") from None
    if not math.isfinite(v):
        raise ValueError(f"{name}: must be finite, got {v}")
    return v


def positive(name: str, value: float) -> float:
    v = finite(name, value)
    if v <= 0.0:
        raise ValueError(f"{name}: must be > 0, got {v}")
    return v


def nonnegative(name: str, value: float) -> float:
    v = finite(name, value)
    if v < 0.0:
        raise ValueError(f"{name}: must be >= 0, got {v}")
    return v


def vector(name: str, value: Sequence[float], n: int, *, sign: str = "any") -> tuple[float, ...]:
    """A length-n tuple of finite floats; sign is 'any', 'nonnegative' or 'positive'."""
    try:
        arr = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected {n} numbers, got {_short(value)}") from None
    except OverflowError:
        raise ValueError(f"{name}: must be finite numbers, got an integer beyond the float range") from None
    if arr.size != n:
        raise ValueError(f"{name}: expected {n} numbers, got {arr.size}")
    check = {"any": finite, "nonnegative": nonnegative, "positive": positive}[sign]
    return tuple(check(f"{name}[{i}]", x) for i, x in enumerate(arr))


def integer_multiple(name: str, numerator: float, denominator: float) -> int:
    """round(numerator/denominator) when that ratio is a whole number >= 1, else ValueError."""
    ratio = numerator / denominator
    k = round(ratio)
    if k < 1 or abs(ratio - k) > 1e-9 * max(1.0, ratio):
        raise ValueError(f"{name}: {numerator:g}/{denominator:g} = {ratio:g} is not a whole number >= 1")
    return int(k)

