"""Helpers shared by the app tests (a real viser server, app.testing.HeadlessClient tabs)."""

import time

# headless Chromium for the browser tests: Debian's package, software WebGL
CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--headless=new", "--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
                 "--disable-gpu-sandbox", "--no-first-run", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--disable-quic"]
VIEWPORT = {"width": 1400, "height": 850}
LOAD_TIMEOUT_S = 60.0


def new_session(app, before: set):
    """The session of a tab connected after `before` (a set of session ids), with its first result."""
    deadline = time.monotonic() + 30
    while not (set(app.sessions) - before):
        assert time.monotonic() < deadline, "session was not created"
        time.sleep(0.01)
    (cid,) = set(app.sessions) - before
    s = app.sessions[cid]
    assert s.runner.wait_idle(180)  # the first run may wait for a cold numba compile
    return s


def settle(session, timeout: float = 30.0) -> None:
    assert session.runner.wait_idle(timeout), "runner did not become idle"


def wait_for(cond, timeout: float = 20.0, what: str = "condition"):
    """cond()'s first truthy value, polled every 10 ms; fails after timeout [s]."""
    deadline = time.monotonic() + timeout
    while True:
        value = cond()
        if value:
            return value
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.01)
