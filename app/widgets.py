"""What the control folders of a tab share: the mute of bulk writes, and number and vector inputs
whose limits the server checks (never the browser: it would clamp a typed 999 to 50 on blur,
silently)."""

from __future__ import annotations

import math
import threading

from quadsim_app.guard import attach_note
from quadsim_app.viser_internals import widget_id


class Mute:
    """`with mute:` — widget writes inside, on this thread, report no change (the writer reports
    once afterwards). viser runs the callbacks of a server-side write synchronously on the writing
    thread, so the mute is per thread: a user's change arriving on another callback thread
    meanwhile is never swallowed. Re-entrant."""

    def __init__(self):
        self._local = threading.local()

    @property
    def active(self) -> bool:
        """Writes on this thread are muted."""
        return getattr(self._local, "depth", 0) > 0

    def __enter__(self) -> Mute:
        self._local.depth = getattr(self._local, "depth", 0) + 1
        return self

    def __exit__(self, *exc) -> None:
        self._local.depth -= 1


MAX_PRECISION = 9  # decimals a number box may show (and take when typed)
SHOWN_DIGITS = 8  # significant digits of the value a box shows at most


def _decimals(x: float, significant: int = 4) -> int:
    """Decimals that show x to `significant` digits without trailing zeros (0.0005 → 4, 0.00349 → 5)."""
    x = abs(float(x))
    if x == 0.0 or not math.isfinite(x):
        return 0
    text = f"{x:.{significant}g}"
    if "e" in text:
        mantissa, exp = text.split("e")
        frac = mantissa.split(".")[1] if "." in mantissa else ""
        return max(0, len(frac.rstrip("0")) - int(exp))
    return len(text.split(".")[1].rstrip("0")) if "." in text else 0


def precision_for(value, step: float) -> int:
    """The decimals a box shows: enough for the value it holds (to SHOWN_DIGITS significant digits;
    every component of a vector) and
    three finer than its step, so a typed value one step in a thousand is kept. viser's boxes show
    and take at most this many decimals (its default, the step's, showed 0.0005 as 0.001)."""
    values = value if isinstance(value, tuple | list) else (value,)
    need = max([_decimals(step) + 3, *(_decimals(v, SHOWN_DIGITS) for v in values)])
    return min(MAX_PRECISION, need)


def show_number(handle, value) -> None:
    """Write `value` into a number or vector box with the precision it needs (muted by the caller)."""
    precision = precision_for(value, handle.step)
    if handle.precision < precision:
        handle.precision = precision
    handle.value = value


def _with_note(gui, h, limits: dict, bounds) -> object:
    limits[widget_id(h)] = bounds
    attach_note(h, gui.add_markdown("", visible=False))  # the guard's reason, under the field
    return h


def number_input(gui, limits: dict, label: str, value: float, bounds: tuple[float, float], step: float, **kw):
    """A number input without browser min/max; its app limits go to `limits` (widget uuid → (lo, hi)),
    which the input guard (app/guard.py) reads; a note under it shows why a typed value was refused."""
    h = gui.add_number(label, value, step=step, **kw)
    h.precision = precision_for(value, step)
    return _with_note(gui, h, limits, bounds)


def vector_input(gui, limits: dict, label: str, value, bounds: tuple, step: float, **kw):
    """A vector input without browser min/max; its app limits ((lo,)*3, (hi,)*3) go to `limits`."""
    value = tuple(float(x) for x in value)
    h = gui.add_vector3(label, value, step=step, **kw)
    h.precision = precision_for(value, step)
    return _with_note(gui, h, limits, bounds)


def capitalised(text: str) -> str:
    """text with its first letter upper-case ("kp" → "Kp", "figure-8" → "Figure-8")."""
    return text[:1].upper() + text[1:]
