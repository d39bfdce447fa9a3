"""What the control folders of a tab share: the mute of bulk writes, and number and vector inputs
whose limits the server checks (never the browser: it would clamp a typed 999 to 50 on blur,
silently)."""

from __future__ import annotations

import threading

from app.viser_internals import widget_id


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


def number_input(gui, limits: dict, label: str, value: float, bounds: tuple[float, float], step: float, **kw):
    """A number input without browser min/max; its app limits go to `limits` (widget uuid → (lo, hi)),
    which the input guard (app/guard.py) reads."""
    h = gui.add_number(label, value, step=step, **kw)
    limits[widget_id(h)] = bounds
    return h


def vector_input(gui, limits: dict, label: str, value, bounds: tuple, step: float, **kw):
    """A vector input without browser min/max; its app limits ((lo,)*3, (hi,)*3) go to `limits`."""
    h = gui.add_vector3(label, tuple(float(x) for x in value), step=step, **kw)
    limits[widget_id(h)] = bounds
    return h


def capitalised(text: str) -> str:
    """text with its first letter upper-case ("kp" → "Kp", "figure-8" → "Figure-8")."""
    return text[:1].upper() + text[1:]
