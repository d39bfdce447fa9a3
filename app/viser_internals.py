"""The one module that touches viser's private API.

The app needs four things viser has no public API for:

- a widget's id (`widget_id`): the key of the per-widget limits the input guard checks, and the id
  of the widget's element in the page (browser tests find widgets by it);
- the client's stream of GUI updates, to check each value before viser applies it
  (`intercept_gui_updates`), and to send one widget's value back to the tab (`send_value`);
- whether a tab's connection is gone before viser's disconnect callback runs (`connection_closed`);
- a websocket frame viser cannot decode ends its connection with the whole traceback logged by
  websockets (viser decodes inbound frames in its private `_message_consumer`):
  `quiet_bad_frames()` makes that one log line;
- for the headless test client only: viser's message classes and its wire format
  (`message`, `decode_frame`).

Everything else in `app` uses viser's public API. `check()` lists what is missing of the private
parts used here, and tests/test_viser_internals.py fails loudly, naming them, when a viser release
moves them; pyproject.toml bounds viser to the minor release this was checked against.
"""

from __future__ import annotations

import logging
from collections.abc import Awaitable, Callable
from typing import Any

import viser
from viser import _messages


def widget_id(handle) -> str:
    """The id viser gives a GUI widget (also its element id in the page)."""
    return handle._impl.uuid


def widget_removed(handle) -> bool:
    """True once the widget was removed from the panel."""
    return bool(handle._impl.removed)


class GuiUpdates:
    """A client's GUI-update stream, taken over from viser (see `intercept_gui_updates`)."""

    def __init__(self, conn, handles: dict, viser_handler: Callable[[Any, Any], Awaitable[None]]):
        self._conn = conn
        self._handles = handles
        self.apply = viser_handler  #: viser's own handler: `await updates.apply(client_id, message)`

    def handle(self, uuid) -> Any:
        """The input widget with this id, or None (unknown, removed, or not a string)."""
        return self._handles.get(uuid) if isinstance(uuid, str) else None

    def send_value(self, handle) -> None:
        """Send the widget's current server-side value to the tab (a write-back)."""
        if not widget_removed(handle):
            self._conn.queue_message(_messages.GuiUpdateMessage(widget_id(handle), {"value": handle.value}))


def intercept_gui_updates(client, make_handler: Callable[[GuiUpdates], Callable[[Any, Any], Awaitable[None]]]
                          ) -> GuiUpdates:
    """Put `make_handler(updates)` in front of viser's handler of the client's GUI updates.

    The handler is awaited on viser's event loop for every `GuiUpdateMessage` the tab sends, in
    arrival order; it decides whether to pass the message on (`await updates.apply(...)`). Each
    message has `.uuid` and `.updates` (a dict, normally {"value": ...}). Raises RuntimeError
    naming what is missing when viser's internals changed."""
    gui = client.gui
    try:
        conn = gui._websock_interface
        handles = gui._gui_input_handle_from_uuid
        viser_handler = gui._handle_gui_updates
        conn.unregister_handler(_messages.GuiUpdateMessage, viser_handler)
    except (AttributeError, AssertionError, ValueError, KeyError) as exc:
        raise RuntimeError(f"viser {viser.__version__}: cannot take over the GUI updates ({exc})") from None
    updates = GuiUpdates(conn, handles, viser_handler)
    conn.register_handler(_messages.GuiUpdateMessage, make_handler(updates))
    return updates


def connection_closed(client) -> bool:
    """True once the client's websocket is gone (viser closes it a moment before its disconnect
    callback runs). False when that cannot be told."""
    try:
        return bool(client._websock_connection.get_message_buffer().done)
    except Exception:
        return False


WEBSOCKETS_LOGGER = "websockets.server"  # where websockets logs a connection handler's exception
_DECODER = "_message_consumer"  # viser's function that decodes a tab's inbound frames


class _BadFrameFilter(logging.Filter):
    """A connection handler's failure raised while viser decoded a frame: one line, no traceback."""

    def filter(self, record: logging.LogRecord) -> bool:
        exc = record.exc_info[1] if record.exc_info else None
        if exc is None:
            return True
        tb = exc.__traceback__
        while tb is not None and tb.tb_frame.f_code.co_name != _DECODER:
            tb = tb.tb_next
        if tb is None:
            return True
        text = " ".join(str(exc).split())[:200]
        record.msg, record.args = "malformed websocket frame from a tab (%s: %s): connection closed", (
            type(exc).__name__, text)
        record.exc_info = record.exc_text = None
        record.levelno, record.levelname = logging.WARNING, "WARNING"
        return True


def quiet_bad_frames() -> None:
    """Log a tab's undecodable websocket frame as one warning line instead of the traceback (once
    per process; other connection failures keep theirs)."""
    logger = logging.getLogger(WEBSOCKETS_LOGGER)
    if not any(isinstance(f, _BadFrameFilter) for f in logger.filters):
        logger.addFilter(_BadFrameFilter())


def message(kind: str, **fields) -> Any:
    """One of viser's messages by class name, e.g. message("ViewerCameraMessage", wxyz=..., ...)."""
    return getattr(_messages, kind)(**fields)


def encode_message(msg) -> dict:
    """A message as the dict viser's client sends (msgpack-encode it to send)."""
    return msg.as_serializable_dict()


def decode_frame(frame: bytes, zstd_decompressor) -> list[dict]:
    """The messages in one frame the server sends: an 8-byte uncompressed size, an 8-byte
    compressed length (little-endian), then zstd-compressed msgpack of {"messages": [...]}."""
    import msgspec

    size = int.from_bytes(frame[:8], "little")
    clen = int.from_bytes(frame[8:16], "little")
    payload = msgspec.msgpack.decode(zstd_decompressor.decompress(frame[16:16 + clen], max_output_size=size))
    return payload["messages"]


# What this module reads, checked by `check()`: (object path, attribute).
_USED = (
    ("viser._messages", "GuiUpdateMessage"),
    ("viser._messages", "ViewerCameraMessage"),
    ("viser._messages", "FileTransferStartUpload"),
    ("viser._messages", "FileTransferPart"),
    ("viser._messages", "TransformControlsDragStartMessage"),
    ("viser._messages", "TransformControlsUpdateMessage"),
    ("viser._messages", "TransformControlsDragEndMessage"),
    ("viser.infra._infra", _DECODER),
    ("ClientHandle", "_websock_connection"),
    ("GuiApi", "_websock_interface"),
    ("GuiApi", "_gui_input_handle_from_uuid"),
    ("GuiApi", "_handle_gui_updates"),
    ("handle._impl", "uuid"),
    ("handle._impl", "removed"),
    ("handle._impl", "value"),
)


def check(client=None) -> list[str]:
    """What is missing of the private API used here ([] when all is there). With a connected
    `client` (and any widget on its panel) the per-client and per-widget parts are checked too."""
    missing = []
    for owner, attr in _USED:
        if owner == "viser._messages":
            if not hasattr(_messages, attr):
                missing.append(f"{owner}.{attr}")
        elif owner == "viser.infra._infra":
            from viser.infra import _infra

            if not hasattr(_infra, attr):
                missing.append(f"{owner}.{attr}")
        elif owner == "ClientHandle" and client is not None:
            if not hasattr(client, attr):
                missing.append(f"{owner}.{attr}")
        elif owner == "GuiApi" and client is not None:
            if not hasattr(client.gui, attr):
                missing.append(f"{owner}.{attr}")
    if client is not None:
        probe = client.gui.add_checkbox("viser-internals probe", False, visible=False)
        try:
            impl = getattr(probe, "_impl", None)
            for _, attr in (u for u in _USED if u[0] == "handle._impl"):
                if impl is None or not hasattr(impl, attr):
                    missing.append(f"handle._impl.{attr}")
        finally:
            probe.remove()
    return missing
