"""Helpers shared by the app tests (a real viser server, headless.HeadlessClient (tests/headless.py) tabs)."""

import contextlib
import re
import shutil
import tempfile
import time
from pathlib import Path

import pytest

# headless Chromium for the browser tests: Debian's package, software WebGL
CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--headless=new", "--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
                 "--disable-gpu-sandbox", "--no-first-run", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--disable-quic"]
VIEWPORT = {"width": 1400, "height": 850}
LOAD_TIMEOUT_S = 60.0
MSE_RE = re.compile(r"MSE (\S+) m²")
# the marks of a browser test module (`pytestmark = BROWSER`)
BROWSER = [pytest.mark.browser,
           pytest.mark.skipif(not Path(CHROMIUM).exists(), reason=f"{CHROMIUM} not installed (apt-get chromium)")]


def app_fixture(**options):
    """A module-scoped fixture of a real app server on a free loopback port (app.server.create_app
    with `options`, exports to a temporary directory), stopped after the module (`app = app_fixture()`)."""

    @pytest.fixture(scope="module")
    def app(tmp_path_factory):
        from quadsim_app.server import create_app

        a = create_app("127.0.0.1", 0, exports_dir=tmp_path_factory.mktemp("exports"), **options)
        yield a
        a.stop()

    return app


@contextlib.contextmanager
def chromium(viewport: dict | None = None):
    """A headless Chromium browser context (Playwright, CHROMIUM with CHROMIUM_ARGS) on a throw-away
    profile, at `viewport` (default VIEWPORT)."""
    from playwright.sync_api import sync_playwright

    user_data = tempfile.mkdtemp(prefix="quadsim-chromium-")
    try:
        with sync_playwright() as p:
            ctx = p.chromium.launch_persistent_context(user_data, executable_path=CHROMIUM, args=CHROMIUM_ARGS,
                                                       headless=True, viewport=viewport or VIEWPORT)
            try:
                yield ctx
            finally:
                ctx.close()
    finally:
        shutil.rmtree(user_data, ignore_errors=True)


def open_page(app, context, *, errors: list | None = None, console: list | None = None,
              run_timeout_s: float = 180.0, wait_mse: bool = True):
    """(page, session): a new page of `context` on the app, the session it made and its first run
    drawn (run_timeout_s: the first run may wait for a cold numba compile). With wait_mse the page
    shows its MSE too. JavaScript errors go into `errors`, console messages ((type, text)) into
    `console`, when given."""
    before = set(app.sessions)
    page = context.new_page()
    if errors is not None:
        page.on("pageerror", lambda e: errors.append(str(e)))
    if console is not None:
        page.on("console", lambda m: console.append((m.type, m.text)))
    page.goto(app.url, timeout=LOAD_TIMEOUT_S * 1000)
    (cid,) = wait_for(lambda: sorted(set(app.sessions) - before), LOAD_TIMEOUT_S, "the session")
    session = app.sessions[cid]
    assert session.worker.wait_idle(run_timeout_s)
    wait_for(lambda: session.shown is not None, LOAD_TIMEOUT_S, "the first run")
    if wait_mse:
        page.get_by_text(MSE_RE).first.wait_for(timeout=LOAD_TIMEOUT_S * 1000)
    return page, session


def new_session(app, before: set):
    """The session of a tab connected after `before` (a set of session ids), with its first result."""
    deadline = time.monotonic() + 30
    while not (set(app.sessions) - before):
        assert time.monotonic() < deadline, "session was not created"
        time.sleep(0.01)
    (cid,) = set(app.sessions) - before
    s = app.sessions[cid]
    assert s.worker.wait_idle(180)  # the first run may wait for a cold numba compile
    return s


def settle(session, timeout: float = 30.0) -> None:
    assert session.worker.wait_idle(timeout), "the worker did not become idle"


def wait_for(cond, timeout: float = 20.0, what: str = "condition"):
    """cond()'s first truthy value, polled every 10 ms; fails after timeout [s]."""
    deadline = time.monotonic() + timeout
    while True:
        value = cond()
        if value:
            return value
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.01)


def settled_box(locator, timeout: float = 30.0, quiet_s: float = 0.3) -> dict:
    """The bounding box of the element `locator` finds, once it is attached, scrolled into view
    and has kept the same box for quiet_s. A component the app re-renders (a plot whose data
    arrives) can be replaced between finding and measuring it: the locator is re-resolved then."""
    from playwright.sync_api import Error as PlaywrightError

    deadline = time.monotonic() + timeout
    last = None
    while True:
        assert time.monotonic() < deadline, f"{locator} never settled (last box {last})"
        try:
            locator.scroll_into_view_if_needed(timeout=max(1000.0, 1000.0 * (deadline - time.monotonic())))
            box = locator.bounding_box(timeout=5000)
        except PlaywrightError as exc:  # detached or replaced while we looked: find it again
            if "not attached" not in str(exc) and "Timeout" not in str(exc):
                raise
            box = None
        if box is not None and box == last:
            return box
        last = box
        time.sleep(quiet_s)


def wait_for_run_of_the_controls(session, check, timeout: float = 60.0, hold_s: float = 1.0) -> None:
    """Wait until the run on screen is the one the panel's controls describe and check(gains) holds,
    then make sure it still is hold_s later (nothing older applied after it). Callbacks still queued
    on viser's thread pool submit after an idle moment of the worker: this waits for the state,
    not for one idle moment."""

    def shown() -> bool:
        s = session
        return bool(s.worker.wait_idle(1) and s.shown is not None and s.shown.scenario == s.panel.scenario()
                    and check(s.shown.scenario.gains))

    wait_for(shown, timeout, "the run of the final values")
    time.sleep(hold_s)
    assert shown(), "an older run was applied after the run of the final values"
