"""Test and benchmark helper: a viser websocket client without a browser.

It connects with viser's subprotocol, reports a camera (viser counts a client as connected, and
runs on_client_connect, once the first camera message arrives), drains everything the server sends
and can send what a browser sends for a file upload. It never renders, so `client.get_render` on
its session times out."""

from __future__ import annotations

import os
import re
import subprocess
import sys
import threading
import time
import urllib.request
from pathlib import Path

import msgspec
import viser
from viser import _messages
from websockets.sync.client import connect

REPO = Path(__file__).resolve().parents[1]


def app_env() -> dict:
    """The environment for a `python -m app` subprocess that imports this checkout."""
    env = dict(os.environ)
    env["PYTHONPATH"] = str(REPO) + os.pathsep + env.get("PYTHONPATH", "")
    return env


def start_app_process(exports: str | Path, *, timeout_s: float = 60.0) -> tuple[subprocess.Popen, str, float]:
    """Start `python -m app --port 0 --exports DIR` and wait for the first HTTP 200 of its page.
    Returns (process, the URL it printed, seconds from process start to that 200)."""
    t0 = time.monotonic()
    proc = subprocess.Popen([sys.executable, "-m", "app", "--port", "0", "--exports", str(exports)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=REPO, env=app_env())
    url = None
    for line in proc.stdout:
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


class HeadlessClient:
    def __init__(self, port: int, *, host: str = "127.0.0.1", width: int = 1280, height: int = 720):
        self.ws = connect(f"ws://{host}:{port}", subprotocols=[f"viser-v{viser.__version__}"], max_size=None,
                          open_timeout=10)
        self.send(_messages.ViewerCameraMessage(
            wxyz=(1.0, 0.0, 0.0, 0.0), position=(3.0, -3.0, 2.0), fov=0.9, near=0.01, far=1000.0,
            image_height=height, image_width=width, look_at=(0.0, 0.0, 0.0), up_direction=(0.0, 0.0, 1.0)))
        self.n_bytes = 0
        self.n_messages = 0
        self._thread = threading.Thread(target=self._drain, name="headless-client", daemon=True)
        self._thread.start()

    def send(self, msg: _messages.Message) -> None:
        self.ws.send(msgspec.msgpack.encode(msg.as_serializable_dict()))

    def upload(self, handle, filename: str, content: bytes) -> None:
        """What the browser sends when a file is chosen in the upload button `handle`."""
        tid = f"headless-{time.monotonic_ns()}"
        uuid = handle._impl.uuid
        self.send(_messages.FileTransferStartUpload(source_component_uuid=uuid, transfer_uuid=tid, filename=filename,
                                                    mime_type="text/plain", part_count=1, size_bytes=len(content)))
        self.send(_messages.FileTransferPart(source_component_uuid=uuid, transfer_uuid=tid, part_index=0,
                                             content=content))

    def _drain(self) -> None:
        try:
            for msg in self.ws:
                self.n_bytes += len(msg)
                self.n_messages += 1
        except Exception:
            pass

    def close(self) -> None:
        self.ws.close()
        self._thread.join(2.0)
