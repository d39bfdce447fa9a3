"""Input checks shared by every public record: each failure is a `FieldError` naming the field."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np


class FieldError(ValueError):
    """A refused value, with where it is: path (the field, "vehicle.mass_kg", "gains.pd.kp_pos"),
    index (the element of a vector field, or None), message ("must be > 0, got -1.0") and related
    (the paths of other fields the message names as {0}, {1}, …). str(): "path[index]: message".

    >>> e = FieldError("vehicle.thrust_max_frac", "must exceed {0}", related=("vehicle.thrust_min_frac",))
    >>> str(e), str(e.moved("vehicle.", "scenario.vehicle."))
    ('vehicle.thrust_max_frac: must exceed vehicle.thrust_min_frac', \
'scenario.vehicle.thrust_max_frac: must exceed scenario.vehicle.thrust_min_frac')
    """

    def __init__(self, path: str, message: str, index: int | None = None, related: tuple[str, ...] = ()):
        self.path, self.message, self.index, self.related = path, message, index, tuple(related)
        where = path if index is None else f"{path}[{index}]"
        super().__init__(f"{where}: {message.format(*self.related) if self.related else message}")

    def __reduce__(self):
        return FieldError, (self.path, self.message, self.index, self.related)

    def moved(self, prefix: str, to: str) -> FieldError:
        """The same error with the paths under `prefix` re-rooted under `to` (a file's spelling)."""
        def move(path: str) -> str:
            return to + path[len(prefix):] if path.startswith(prefix) else path
        return FieldError(move(self.path), self.message, self.index, tuple(move(r) for r in self.related))


def _short(value, limit: int = 80) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 1] + "…"


def finite(name: str, value: float, index: int | None = None) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise FieldError(name, f"expected a number, got {_short(value)}", index) from None
    except OverflowError:  # an integer beyond the float range (10**400)
        raise FieldError(name, f"must be finite, got an integer of {len(str(abs(value)))} digits", index) from None
    if not math.isfinite(v):
        raise FieldError(name, f"must be finite, got {v}", index)
    return v


def positive(name: str, value: float, index: int | None = None) -> float:
    v = finite(name, value, index)
    if v <= 0.0:
        raise FieldError(name, f"must be > 0, got {v}", index)
    return v


def nonnegative(name: str, value: float, index: int | None = None) -> float:
    v = finite(name, value, index)
    if v < 0.0:
        raise FieldError(name, f"must be >= 0, got {v}", index)
    return v


def vector(name: str, value: Sequence[float], n: int, *, sign: str = "any") -> tuple[float, ...]:
    """A length-n tuple of finite floats; sign is 'any', 'nonnegative' or 'positive'."""
    try:
        arr = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise FieldError(name, f"expected {n} numbers, got {_short(value)}") from None
    except OverflowError:
        raise FieldError(name, "must be finite numbers, got an integer beyond the float range") from None
    if arr.size != n:
        raise FieldError(name, f"expected {n} numbers, got {arr.size}")
    check = {"any": finite, "nonnegative": nonnegative, "positive": positive}[sign]
    return tuple(check(name, x, i) for i, x in enumerate(arr))


def integer_multiple(name: str, numerator: float, denominator: float) -> int:
    """round(numerator/denominator) when that ratio is a whole number >= 1, else ValueError."""
    ratio = numerator / denominator
    k = round(ratio)
    if k < 1 or abs(ratio - k) > 1e-9 * max(1.0, ratio):
        raise FieldError(name, f"{numerator:g}/{denominator:g} = {ratio:g} is not a whole number >= 1")
    return int(k)

