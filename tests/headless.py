"""Test and benchmark helper (tests/, not shipped): a viser websocket client without a browser.

It connects with viser's subprotocol, reports a camera (viser counts a client as connected, and
runs on_client_connect, once the first camera message arrives), drains everything the server sends
and can send what a browser sends for a file upload or a widget change, including values no
browser widget would send. With `record=True` it decodes the server's frames (zstd-compressed
msgpack, viser's wire format) and keeps what a tab would show: the GUI elements (`widgets`: uuid →
message type, label, props (a markdown's text is props["_markdown"]) and the latest value the
server sent) and the GLB meshes (`glbs`: scene node name → bytes). It never renders, so
`client.get_render` on its session times out."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import threading
import time
import urllib.request
from pathlib import Path

import msgspec
import viser
import zstandard
from websockets.sync.client import connect

from quadsim_app.viser_internals import decode_frame, encode_message, message, widget_id

REPO = Path(__file__).resolve().parents[1]


def app_env() -> dict:
    """The environment for a `python -m quadsim_app` subprocess that imports this checkout."""
    env = dict(os.environ)
    env["PYTHONPATH"] = str(REPO) + os.pathsep + env.get("PYTHONPATH", "")
    return env


def _default_sigint() -> None:
    """In the child before exec: SIGINT's default action (an ignored signal stays ignored across exec)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def start_app_process(exports: str | Path, *, timeout_s: float = 60.0, command: list[str] | None = None,
                      cwd: str | Path = REPO, env: dict | None = None,
                      log_path: str | Path | None = None) -> tuple[subprocess.Popen, str, float]:
    """Start the app (default: this interpreter's `python -m quadsim_app` on this checkout) with `--port 0
    --exports DIR` and wait for the first HTTP 200 of its page. Its output goes to a pipe
    (`proc.stdout`, read up to the URL line) or, with `log_path`, into that file, whole.
    Returns (process, the URL it printed, seconds from process start to that 200). The process
    gets the default SIGINT action, as from a terminal, even when this one ignores SIGINT (a
    background job of a non-interactive shell does, and the child would inherit it: Ctrl-C, i.e.
    `proc.send_signal(SIGINT)`, would then do nothing)."""
    t0 = time.monotonic()
    argv = [*(command or [sys.executable, "-m", "quadsim_app"]), "--port", "0", "--exports", str(exports)]
    env = app_env() if env is None else env
    if log_path is None:
        proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=cwd, env=env,
                                preexec_fn=_default_sigint)
        lines = iter(proc.stdout)
    else:
        with open(log_path, "wb") as out:
            proc = subprocess.Popen(argv, stdout=out, stderr=subprocess.STDOUT, cwd=cwd, env=env,
                                    preexec_fn=_default_sigint)
        lines = _follow(Path(log_path), proc, t0 + timeout_s)
    url = None
    for line in lines:
        m = re.search(r"serving (http://\S+)", line)
        if m:
            url = m.group(1)
            break
    if url is None:
        proc.kill()
        raise RuntimeError("the app printed no URL")
    while True:
        try:
            with urllib.request.urlopen(url, timeout=5) as r:
                if r.status == 200:
                    return proc, url, time.monotonic() - t0
        except OSError:
            if time.monotonic() - t0 > timeout_s:
                proc.kill()
                raise
            time.sleep(0.01)


def _follow(path: Path, proc: subprocess.Popen, deadline: float):
    """The lines of a growing log file until the process ends or the deadline passes."""
    seen = 0
    while time.monotonic() < deadline:
        text = path.read_text(encoding="utf-8", errors="replace")
        lines = text.splitlines(keepends=True)
        done = proc.poll() is not None
        for line in lines[seen:]:
            if line.endswith("\n") or done:
                seen += 1
                yield line
        if done:
            return
        time.sleep(0.02)


class HeadlessClient:
    def __init__(self, port: int, *, host: str = "127.0.0.1", width: int = 1280, height: int = 720,
                 record: bool = False):
        self.ws = connect(f"ws://{host}:{port}", subprotocols=[f"viser-v{viser.__version__}"], max_size=None,
                          open_timeout=10)
        self.send(message("ViewerCameraMessage",
            wxyz=(1.0, 0.0, 0.0, 0.0), position=(3.0, -3.0, 2.0), fov=0.9, near=0.01, far=1000.0,
            image_height=height, image_width=width, look_at=(0.0, 0.0, 0.0), up_direction=(0.0, 0.0, 1.0)))
        self.n_bytes = 0
        self.n_messages = 0
        self.record = record
        self.widgets: dict[str, dict] = {}
        self.glbs: dict[str, bytes] = {}
        self._zstd = zstandard.ZstdDecompressor()
        self._thread = threading.Thread(target=self._drain, name="headless-client", daemon=True)
        self._thread.start()

    def send(self, msg) -> None:
        """Send one of viser's messages (app.viser_internals.message) as the browser would."""
        self.ws.send(msgspec.msgpack.encode(encode_message(msg)))

    def upload(self, handle, filename: str, content: bytes) -> None:
        """What the browser sends when a file is chosen in the upload button `handle`."""
        tid = f"headless-{time.monotonic_ns()}"
        uuid = widget_id(handle)
        self.send(message("FileTransferStartUpload", source_component_uuid=uuid, transfer_uuid=tid, filename=filename,
                                                    mime_type="text/plain", part_count=1, size_bytes=len(content)))
        self.send(message("FileTransferPart", source_component_uuid=uuid, transfer_uuid=tid, part_index=0,
                                             content=content))

    def set_value(self, uuid: str, value) -> None:
        """What the browser sends when the widget `uuid` changes (any value: no checks here). Like a
        browser widget, the recorded widget now shows `value` until the server sends another."""
        if uuid in self.widgets:
            self.widgets[uuid]["value"] = value
        self.ws.send(msgspec.msgpack.encode({"type": "GuiUpdateMessage", "uuid": uuid, "updates": {"value": value}}))

    def _decode(self, frame: bytes) -> None:
        for m in decode_frame(frame, self._zstd):
            kind = m.get("type", "")
            if kind == "GlbMessage":
                self.glbs[m["name"]] = bytes(m["props"]["glb_data"])
            elif kind.startswith("Gui") and "uuid" in m and "props" in m:
                self.widgets[m["uuid"]] = {"type": kind, "label": m["props"].get("label"), "props": m["props"],
                                           "value": m.get("value")}
            elif kind == "GuiUpdateMessage" and m.get("uuid") in self.widgets:
                w = self.widgets[m["uuid"]]
                for k, v in m["updates"].items():
                    if k == "value":
                        w["value"] = v
                    else:
                        w["props"][k] = v
                        if k == "label":
                            w["label"] = v
            elif kind == "GuiRemoveMessage":
                self.widgets.pop(m.get("uuid"), None)

    def _drain(self) -> None:
        try:
            for msg in self.ws:
                self.n_bytes += len(msg)
                self.n_messages += 1
                if self.record and isinstance(msg, bytes):
                    self._decode(msg)
        except Exception:
            pass

    def close(self) -> None:
        self.ws.close()
        self._thread.join(2.0)
