"""Checks every GUI value a tab sends before viser applies it (docs/internals.md §4.2).

A browser widget sends values of its own kind: a slider or number box a finite number, a dropdown
one of its options, a checkbox true or false. Anything can arrive over the websocket, though (NaN,
±inf, 1e308, strings, None, lists, dicts, an option that does not exist), and viser's own handler
would feed it to `type(current)(value)` and to our callbacks: tracebacks, a `KeyError` for an
unknown option, an `OverflowError` from 10**1e308 on a log slider.

`install_guard(client, on_reject)` puts `check_value` in front of viser's handler of the client's
`GuiUpdateMessage`s. A browser sends a typed number per keystroke (typing "500" sends 5, 50, 500),
so a value of a box one types into (number box, vector, text: `typed_value`) is committed only
once typing pauses: it is held for TYPING_COMMIT_S and dropped when a newer value of that widget
arrives meanwhile; only the last is checked and applied. Sliders are applied at once (they run
live while dragged). A rejected message never reaches the widget: the server keeps the last valid
value; `on_reject(field, reason)` tells the session, which names the field in its error line and
keeps the last good result on screen; the log gets one line; the field's own note (a markdown
handle attached with `attach_note`) shows the reason under it, until a valid value of that widget
arrives. A typed number or vector outside the app's range (`typed_out_of_range`) is not written
back: the user's text stays visible with the reason until they change it. Anything else refused
(NaN, a string, an unknown option) is written back at once. A valid message goes on to viser
unchanged.

Taking over the update stream needs viser internals, all behind app.viser_internals:
`install_guard` returns False, and logs why, if they are not there.
"""

from __future__ import annotations

import asyncio
import html
import logging
import math
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor

import viser

from quadsim_app.viser_internals import intercept_gui_updates, widget_id, widget_removed

log = logging.getLogger(__name__)

# Rejections are reported to the sessions off the event loop, one at a time, in arrival order.
_REPORTER = ThreadPoolExecutor(max_workers=1, thread_name_prefix="quadsim-guard")
MAX_TEXT = 200
TYPING_PAUSE_S = 1.5  # a refused weight being typed is written back after this pause (app/controller.py)
TYPING_COMMIT_S = 0.6  # a typed value is committed once typing has paused this long
_NUMBER_HANDLES = (viser.GuiSliderHandle, viser.GuiNumberHandle)
_OPTION_HANDLES = (viser.GuiDropdownHandle, viser.GuiButtonGroupHandle)


def typed_value(handle, value) -> bool:
    """True for what a browser sends while the user types into a box (number box: a finite number;
    vector: three; text: a string): committed once typing pauses. Anything else is checked at once."""
    if isinstance(handle, viser.GuiNumberHandle):
        return _finite(value)
    if isinstance(handle, viser.GuiVector3Handle):
        return isinstance(value, list | tuple) and len(value) == 3 and all(_finite(v) for v in value)
    if isinstance(handle, viser.GuiTextHandle):
        return isinstance(value, str)
    return False


def attach_note(handle, note) -> None:
    """Give the input `handle` a note (a hidden markdown handle under it) where the guard shows why a
    value of it was refused, until a valid one arrives."""
    handle.quadsim_note = note


def _set_note(handle, text: str | None) -> None:
    note = getattr(handle, "quadsim_note", None)
    if note is None or widget_removed(note):
        return
    if text is None:
        if note.visible:
            note.visible = False
        return
    note.content = f'<small style="color:#c62828">{html.escape(text)}</small>'
    note.visible = True


def field_name(handle) -> str:
    """The widget's label without a shown value ("Q x = 2000" → "Q x")."""
    label = str(getattr(handle, "label", "") or "")
    return label.split(" = ", 1)[0] or f"widget {widget_id(handle)}"


def short(value, limit: int = 60) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 1] + "…"


def _number_problem(v, lo, hi) -> str | None:
    if isinstance(v, bool) or not isinstance(v, int | float):
        return f"must be a number, got {type(v).__name__}"
    if not math.isfinite(v):
        return "must be a finite number"
    if lo is not None and v < lo or hi is not None and v > hi:
        return f"must be within [{lo:g}, {hi:g}]"
    return None


def _finite(v) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def typed_out_of_range(handle, value) -> bool:
    """True for finite numbers of the right shape in a widget one types into (number box, a
    slider's box, vector fields): a browser sends those while the user types (Mantine clamps to
    the range only on blur), so they are refused but not written back over the user's typing."""
    if isinstance(handle, _NUMBER_HANDLES):
        return _finite(value)
    if isinstance(handle, viser.GuiVector3Handle):
        return isinstance(value, list | tuple) and len(value) == 3 and all(_finite(v) for v in value)
    return False


def check_value(handle, value, limits: tuple | None = None) -> str | None:
    """Why `value` is not one the widget `handle` can hold (None: it can). limits: the app's
    (lo, hi) of a number or vector input that carries no browser min/max (scalars or 3-tuples)."""
    if isinstance(handle, viser.GuiButtonHandle):
        return None if value is True or value is False else "a button sends true or false"
    if isinstance(handle, viser.GuiUploadButtonHandle):
        return "files arrive as uploads, not as values"
    if isinstance(handle, _OPTION_HANDLES):
        options = tuple(handle.options)
        if not isinstance(value, str) or value not in options:
            return f"must be one of {_choices(options)}"
        return None
    if isinstance(handle, viser.GuiCheckboxHandle):
        return None if isinstance(value, bool) else "must be true or false"
    if isinstance(handle, _NUMBER_HANDLES):
        lo, hi = limits if limits is not None else (handle.min, handle.max)
        return _number_problem(value, lo, hi)
    if isinstance(handle, viser.GuiVector3Handle):
        if not isinstance(value, list | tuple) or len(value) != 3:
            return "must be three numbers"
        lo, hi = limits if limits is not None else (handle.min, handle.max)
        lo, hi = lo or (None, None, None), hi or (None, None, None)
        for i, v in enumerate(value):
            problem = _number_problem(v, lo[i], hi[i])
            if problem:
                return f"[{i}] {problem}"
        return None
    # Any other input (text, colour, ...): same kind as its current value.
    current = handle.value
    if isinstance(current, str):
        if not isinstance(value, str):
            return "must be text"
        return None if len(value) <= MAX_TEXT else f"must be at most {MAX_TEXT} characters"
    if isinstance(current, bool):
        return None if isinstance(value, bool) else "must be true or false"
    if isinstance(current, int | float):
        return _number_problem(value, getattr(handle, "min", None), getattr(handle, "max", None))
    if isinstance(current, tuple):
        if not isinstance(value, list | tuple) or len(value) != len(current):
            return f"must be {len(current)} values"
        pairs = zip(current, value, strict=True)
        if any(isinstance(c, int | float) and _number_problem(v, None, None) for c, v in pairs):
            return "must be finite numbers"
        return None
    return "this widget takes no values"


def install_guard(client, on_reject: Callable[[str, str], None], limits: dict[str, tuple] | None = None,
                  on_value: Callable[[str], None] | None = None) -> bool:
    """Check the client's GUI updates before viser applies them (see the module docstring).
    limits: widget uuid → (lo, hi) for inputs whose range the browser does not enforce (it may be
    filled after this call: it is read per message). on_value(uuid): a valid value of that widget
    is about to be applied (called on the event loop, as it arrives or once typing paused: it must
    not block; the tab times its gestures with it)."""
    limits = {} if limits is None else limits

    def report(client_id, field: str, text: str) -> None:
        try:
            on_reject(field, text)
        except Exception as exc:  # the tab may be closing
            log.warning("client %s: could not report a rejected value (%s: %s)", client_id, type(exc).__name__, exc)

    seq: dict[str, int] = {}  # messages seen per widget: a write-back or a commit is for the newest one only
    pending: set = set()  # the held commits (tasks), referenced until done

    def clear_note(handle) -> None:
        if getattr(handle, "quadsim_note", None) is not None:
            _REPORTER.submit(_set_note, handle, None)

    def make_guarded(updates):
        def write_back(handle, uuid: str, n: int) -> None:
            if seq.get(uuid) == n:
                updates.send_value(handle)  # skipped for a widget removed meanwhile

        async def commit_later(client_id, message, handle, n: int) -> None:
            await asyncio.sleep(TYPING_COMMIT_S)
            if seq.get(message.uuid) == n:  # no newer value arrived: typing paused
                await check_and_apply(client_id, message, handle)

        async def check_and_apply(client_id, message, handle) -> None:
            uuid = message.uuid
            upd = message.updates if isinstance(message.updates, dict) else {}
            if not upd:
                problem, shown = "empty update", short(message.updates)
            elif any(k != "value" for k in upd):
                problem, shown = f"cannot set {', '.join(short(k) for k in upd if k != 'value')}", short(upd)
            else:
                shown = short(upd["value"])
                problem = check_value(handle, upd["value"], limits.get(uuid))
            if problem is None:
                clear_note(handle)
                if on_value is not None:
                    try:
                        on_value(uuid)
                    except Exception:  # timing is advisory: never lose the value over it
                        log.exception("on_value failed")
                return await updates.apply(client_id, message)
            field = field_name(handle)
            log.warning("client %s: rejected %s = %s: %s", client_id, field, shown, problem)
            text = f"rejected {shown}: {problem}"
            if not isinstance(handle, viser.GuiButtonHandle | viser.GuiUploadButtonHandle):
                # The server still holds the last valid value. A number being typed keeps the user's
                # text (the note under it says why it is not used); anything else gets the value back.
                if typed_out_of_range(handle, upd.get("value")):
                    text += "; the run keeps the last valid value until you change it"
                else:
                    write_back(handle, uuid, seq[uuid])
                _REPORTER.submit(_set_note, handle, text)
            # The session takes its lock (held while a run is applied): report from a worker thread, so
            # the event loop never waits on it.
            _REPORTER.submit(report, client_id, field, text)

        async def guarded(client_id, message) -> None:
            uuid = message.uuid
            handle = updates.handle(uuid)
            if handle is None:
                if isinstance(uuid, str):
                    return await updates.apply(client_id, message)  # unknown or removed: viser ignores it
                log.warning("client %s: rejected a GUI update for widget id %s", client_id, short(uuid))
                return
            n = seq[uuid] = seq.get(uuid, 0) + 1
            upd = message.updates if isinstance(message.updates, dict) else {}
            if set(upd) == {"value"} and typed_value(handle, upd["value"]):
                task = asyncio.get_running_loop().create_task(commit_later(client_id, message, handle, n))
                pending.add(task)
                task.add_done_callback(pending.discard)
                return
            await check_and_apply(client_id, message, handle)

        return guarded

    try:
        intercept_gui_updates(client, make_guarded)
    except RuntimeError as exc:
        log.warning("GUI input guard not installed (%s)", exc)
        return False
    return True


def _choices(options, limit: int = 160) -> str:
    """The options, quoted and comma-separated, cut at about `limit` characters ("…, and N more"):
    a log line stays one short line however long the dropdown's labels are."""
    shown, length = [], 0
    for o in options:
        text = repr(o)
        if shown and length + len(text) > limit:
            return f"{', '.join(shown)}, and {len(options) - len(shown)} more"
        shown.append(text)
        length += len(text) + 2
    return ", ".join(shown)
