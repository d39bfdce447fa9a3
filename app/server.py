"""`quadsim-app`: the viser server, one `Session` per browser tab, one job `Scheduler` for all.

    quadsim-app [--host 127.0.0.1] [--port 8080] [--exports DIR]

Binds loopback unless told otherwise, prints the URL, warms the simulator's compiled kernels in the
background while the page is served, and stops cleanly on Ctrl-C / SIGTERM. In-process use (tests,
scripts): `app = create_app("127.0.0.1", 0)`; `app.url`; `app.sessions`; `app.scheduler`; `app.stop()`.
"""

from __future__ import annotations

import argparse
import logging
import signal
import socket
import sys
import threading
import time
from pathlib import Path

import numpy as np
import viser

import quadsim
from quadsim.runtime import limit_blas_threads
from quadsim.simulation.warmup import warm_up_in_background
from quadsim_app.jobs import Scheduler
from quadsim_app.scene_geometry import bbox_camera
from quadsim_app.session import Session
from quadsim_app.viser_internals import quiet_bad_frames

log = logging.getLogger(__name__)


class App:
    """A running server: `.server` (viser), `.sessions` (client id → Session), `.scheduler` (the
    background jobs of every tab: a pool sized to the cores), `.url`, `.stop()`."""

    def __init__(self, server: viser.ViserServer, *, exports_root: Path, session_kwargs: dict,
                 workers: int | None = None):
        self.server = server
        self.exports_root = exports_root
        self.scheduler = Scheduler(workers)
        self.sessions: dict[int, Session] = {}
        self.warmup_thread: threading.Thread | None = None  # the background kernel warm-up, if any
        self._session_kwargs = session_kwargs
        self._lock = threading.Lock()
        self._stopped = False
        server.on_client_connect(self._connect)
        server.on_client_disconnect(self._disconnect)

    @property
    def port(self) -> int:
        return self.server.get_port()

    @property
    def url(self) -> str:
        host = self.server.get_host()
        if host in ("0.0.0.0", "::", ""):
            host = "localhost"
        elif ":" in host:
            host = f"[{host}]"
        return f"http://{host}:{self.port}"

    def _connect(self, client: viser.ClientHandle) -> None:
        try:
            session = Session(client, scheduler=self.scheduler, exports_root=self.exports_root,
                              **self._session_kwargs)
        except Exception:
            log.exception("could not create a session for client %s", client.client_id)
            return
        with self._lock:
            gone = self._stopped or client.client_id not in self.server.get_clients()
            if not gone:
                self.sessions[client.client_id] = session
        if gone:  # the tab closed while its session was being built
            session.close()

    def _disconnect(self, client: viser.ClientHandle) -> None:
        with self._lock:
            session = self.sessions.pop(client.client_id, None)
        if session is not None:
            session.close()

    def wait_for_sessions(self, n: int, timeout: float = 10.0) -> list[Session]:
        """Block until at least n sessions exist; returns them (oldest first)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self._lock:
                if len(self.sessions) >= n:
                    return [self.sessions[k] for k in sorted(self.sessions)]
            time.sleep(0.01)
        raise TimeoutError(f"{n} session(s) did not connect within {timeout} s (have {len(self.sessions)})")

    def stop(self) -> None:
        with self._lock:
            self._stopped = True
            sessions, self.sessions = list(self.sessions.values()), {}
        for s in sessions:
            s.close()
        self.scheduler.close()
        self.server.stop()


def create_app(host: str = "127.0.0.1", port: int = 8080, *, exports_dir: str | Path | None = None,
               warm_up: bool = True, verbose: bool = False, workers: int | None = None, **session_kwargs) -> App:
    """Start the server (port 0: any free port) and return the App. Sessions appear as tabs connect.
    workers: the job pool's threads (default: one per core)."""
    # the batch kernel (jobs: Run 1000, auto-tune) loads on the first job that needs it, not at start-up
    warm = warm_up_in_background(batch=False) if warm_up else None
    server = viser.ViserServer(host=host, port=port, label="quadsim", verbose=verbose)
    quiet_bad_frames()  # a malformed websocket frame: one log line, not viser's traceback
    # Server-wide (replayed to each new tab before its session exists): cheap lighting (no HDRI
    # environment map: seconds of load under software WebGL), no share button, an initial camera
    # framing the default trajectory (each session re-aims at its own).
    server.scene.configure_environment_map(None)
    server.scene.configure_default_lights(True, cast_shadow=False)
    server.gui.configure_theme(show_share_button=False, control_width="large")
    default = quadsim.DiamondHelix()
    position, look_at = bbox_camera(default.evaluate(np.linspace(0.0, default.duration_s, 200)).pos_m)
    server.initial_camera.position = tuple(position)
    server.initial_camera.look_at = tuple(look_at)
    server.initial_camera.up = (0.0, 0.0, 1.0)
    root = Path(exports_dir) if exports_dir is not None else Path.cwd() / "exports"
    app = App(server, exports_root=root, session_kwargs=session_kwargs, workers=workers)
    app.warmup_thread = warm
    return app


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit code 2 (docs/internals.md §3.5)
        print(f"{self.prog}: error: {message}", file=sys.stderr)
        raise SystemExit(2)


def _port(text: str) -> int:
    try:
        p = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer 0-65535, got {text!r}") from None
    if not 0 <= p <= 65535:
        raise argparse.ArgumentTypeError(f"expected an integer 0-65535, got {p}")
    return p


def _parse(argv) -> argparse.Namespace:
    ap = _Parser(prog="quadsim-app", description="quadsim browser tuning app (viser)")
    ap.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1: this machine only)")
    ap.add_argument("--port", type=_port, default=8080, help="port (default 8080; 0 = any free port)")
    ap.add_argument("--exports", metavar="DIR", default=None,
                    help="folder for exported runs (default ./exports/<timestamp>/)")
    ns = ap.parse_args(argv)
    if not ns.host:
        ap.error("argument --host: must not be empty")
    try:
        socket.getaddrinfo(ns.host, None)
    except (socket.gaierror, UnicodeError) as exc:
        ap.error(f"argument --host: cannot use {ns.host!r} ({exc})")
    if ns.exports is not None:
        p = Path(ns.exports)
        if p.exists() and not p.is_dir():
            ap.error(f"argument --exports: {ns.exports!r} is not a folder")
    return ns


def main(argv=None) -> int:
    ns = _parse(argv)
    limit_blas_threads()
    logging.basicConfig(level=logging.WARNING, format="quadsim-app: %(levelname)s %(name)s: %(message)s")
    try:
        app = create_app(ns.host, ns.port, exports_dir=ns.exports)
    except OSError as exc:
        print(f"quadsim-app: error: cannot serve on {ns.host}:{ns.port}: {exc}", file=sys.stderr)
        return 1
    if ns.port and app.port != ns.port:
        print(f"quadsim-app: port {ns.port} is busy; using {app.port}", file=sys.stderr)
    print(f"quadsim-app: serving {app.url}  (Ctrl-C to stop)", flush=True)

    stop = threading.Event()
    try:
        signal.signal(signal.SIGTERM, lambda *_: stop.set())
    except ValueError:  # not the main thread
        pass
    try:
        while not stop.wait(0.5):
            pass
    except KeyboardInterrupt:
        pass
    finally:
        app.stop()
    print("quadsim-app: stopped", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
