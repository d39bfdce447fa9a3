"""The right panel in headless Chromium at 1600×1000: the result pinned above the tabs,
typed numbers committed once typing pauses, number boxes showing the digits of their value, and
"previous" after a slider drag being the run from before the drag (the drag one history entry).

The server runs in-process, so a test can wrap the tab's simulate and see every run it flew."""

from __future__ import annotations

import re
import threading
import time

import pytest
from apphelpers import BROWSER, app_fixture, chromium, open_page, settle, wait_for

from quadsim.model.disturbance import PRESETS
from quadsim_app.guard import TYPING_COMMIT_S
from quadsim_app.plots import fmt_mse
from quadsim_app.viser_internals import widget_id

pytestmark = BROWSER

VIEWPORT = {"width": 1600, "height": 1000}


app = app_fixture()


@pytest.fixture(scope="module")
def context():
    with chromium(VIEWPORT) as ctx:
        yield ctx


class Flown:
    """Wraps a session's simulate: every scenario it flew and its result, in order."""

    def __init__(self, session):
        self.runs: list = []
        self._lock = threading.Lock()
        inner = session._simulate

        def simulate(scenario):
            result = inner(scenario)
            with self._lock:
                self.runs.append((scenario, result))
            return result

        session._simulate = simulate

    def durations(self) -> list[float]:
        with self._lock:
            return [sc.trajectory.duration_s for sc, _ in self.runs]


@pytest.fixture
def tab(app, context):
    errors = []
    page, session = open_page(app, context, errors=errors)
    yield page, session
    page.close()
    assert not errors, f"JavaScript errors in the page: {errors[:3]}"


def in_viewport(page, locator) -> bool:
    box = locator.bounding_box()
    return box is not None and box["y"] >= 0 and box["y"] + box["height"] <= VIEWPORT["height"] and box["height"] > 0


def box_of(page, handle):
    return page.locator(f"[id='{widget_id(handle)}']")


def test_the_result_stays_in_view_while_a_world_value_is_edited(tab):
    page, s = tab
    page.get_by_role("tab", name="World", exact=True).click()
    s.panel.world.gust_on.value = True  # three more fields (the Robustness folder is open): the World
    assert s.worker.wait_idle(300)  # tab is taller than the window (a disturbed world may compile first)
    page.wait_for_timeout(500)
    last = s.panel.world.inertia_error  # the World tab's last field: the panel scrolls to reach it
    field = box_of(page, last)
    field.wait_for(timeout=20000)
    page.evaluate("() => document.querySelectorAll('.mantine-ScrollArea-viewport')"
                  ".forEach(v => { if (v.textContent.includes('Inertia error')) v.scrollTop = 1e6; })")
    field.scroll_into_view_if_needed()
    field.click()
    field.press("Control+a")
    field.press_sequentially("10", delay=50)
    wait_for(lambda: s.shown is not None and s.shown.scenario.vehicle.inertia_kgm2[0]
             != s.panel.vehicle.inertia_kgm2[0] and s.worker.wait_idle(1), 30, "the run with the inertia error")
    want = f"MSE {fmt_mse(s.shown.metrics.mse_m2)} m²"
    mse = page.get_by_text(want).first
    mse.wait_for(timeout=60000)  # the run and its redraw: slow on a loaded 2-core machine
    assert in_viewport(page, field), field.bounding_box()
    assert in_viewport(page, mse), mse.bounding_box()
    # The pin itself: the Tune tab is taller than the window; scrolled to its end, the MSE stays in view.
    page.get_by_role("tab", name="Tune", exact=True).click()
    page.wait_for_timeout(300)
    scrolled = page.evaluate("() => Math.max(...[...document.querySelectorAll('.mantine-ScrollArea-viewport')]"
                             ".filter(v => v.textContent.includes('Kp x')).map(v => (v.scrollTop = 1e6, v.scrollTop)))")
    assert scrolled > 0, "the Tune tab did not scroll: the test shows nothing"
    page.wait_for_timeout(300)
    assert in_viewport(page, mse), mse.bounding_box()


def _typed_quickly(field, text: str) -> bool:
    """Type text into field key by key, 25 ms apart; False when the browser took longer than the
    app's typing pause for it (a stalled renderer on a loaded machine: what it sent then is a
    user's pause, and committing a half-typed value is right)."""
    t0 = time.monotonic()
    field.press_sequentially(text, delay=25)
    return time.monotonic() - t0 < TYPING_COMMIT_S


def test_typing_a_duration_character_by_character_flies_only_the_final_value(tab):
    page, s = tab
    flown = Flown(s)
    duration = s.panel.trajectory.inputs["diamond"]["duration_s"]
    field = box_of(page, duration)
    field.scroll_into_view_if_needed()
    for _attempt in range(3):  # a typing the browser stalled in proves nothing: type it again
        flown.runs.clear()
        field.click()
        field.press("Control+a")
        quick = _typed_quickly(field, "12")  # "1" is a valid 1 s diamond of its own
        wait_for(lambda: duration.value == 12.0 and s.worker.wait_idle(1) and s.shown is not None
                 and s.shown.scenario.trajectory.duration_s == 12.0, 30, "the 12 s run")
        time.sleep(1.0)
        if not quick:
            continue
        assert set(flown.durations()) <= {12.0}, "a half-typed duration was flown"
        flown.runs.clear()
        field.press("Control+a")
        if _typed_quickly(field, "500"):  # 5 and 50 are valid; 500 is beyond the app's 120 s
            break
        time.sleep(1.0)
        settle(s)
    else:
        pytest.fail("the browser stalled in each of 3 typings: the test shows nothing")
    note = page.get_by_text(re.compile(r"rejected 500\.?0?: must be within \[0\.5, 120\]"))
    note.first.wait_for(timeout=20000)
    time.sleep(1.0)
    settle(s)
    assert flown.durations() == [], "a half-typed duration was flown"
    assert field.input_value() == "500", "the refused text must stay visible"
    assert duration.value == 12.0 and s.shown.scenario.trajectory.duration_s == 12.0
    assert in_viewport(page, note.first)  # under the field (the pinned error line says it too)


def test_indoor_noise_boxes_show_the_values_they_hold(tab):
    page, s = tab
    page.get_by_role("tab", name="World", exact=True).click()
    s.panel.world.preset.value = "indoor"
    assert s.worker.wait_idle(300)
    indoor = PRESETS["indoor"]
    pos, att = s.panel.world.noise["noise_pos_m"], s.panel.world.noise["noise_att_rad"]
    wait_for(lambda: box_of(page, pos).input_value() not in ("", "0"), 20, "the preset in the boxes")
    assert box_of(page, pos).input_value() == "0.0005"
    shown = box_of(page, att).input_value()
    assert shown.startswith("0.00349") and abs(float(shown) - indoor.noise_att_rad) < 1e-8, shown


def test_previous_after_a_slider_drag_is_the_run_before_the_drag(tab):
    page, s = tab
    # The gesture's window, widened for this tab: under SwiftShader on a loaded 2-core machine the
    # values of one Playwright drag reached the server 0.6-3.7 s apart (measured), so the drag would
    # really pause for longer than the default 0.6 s between its values. Timing against the default
    # window is tested headlessly (tests/test_app_history.py); here the drag ends with Undo.
    s.ghost_settle_s = 60.0
    settle(s)
    wait_for(lambda: s.history.current is not None and s.history.current.result is s.shown, 10, "the run committed")
    before = s.shown.metrics.mse_m2
    n_entries = len(s.history.entries)
    flown = Flown(s)
    slider = page.get_by_role("slider").first  # the thumb of Kp x, the Tune tab's first slider
    slider.scroll_into_view_if_needed()
    box = slider.bounding_box()
    x, y = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
    page.mouse.move(x, y)
    page.mouse.down()
    for i in range(1, 9):  # each in-between value is flown and on screen for a moment
        page.mouse.move(x + 12 * i, y, steps=2)
        time.sleep(0.25)
    page.mouse.up()
    wait_for(lambda: len(flown.runs) >= 3 and s.worker.wait_idle(1), 30, "the runs of the drag")
    time.sleep(1.0)
    settle(s)
    mses = [r.metrics.mse_m2 for _, r in flown.runs]
    assert len(set(fmt_mse(m) for m in mses[:-1]) - {fmt_mse(before)}) >= 1, mses  # in-between values flown
    assert s.previous is not None and s.previous.metrics.mse_m2 == before
    readout = s.readout.content
    assert f"previous **{fmt_mse(before)}**" in readout, readout
    page.get_by_text(f"previous {fmt_mse(before)}").first.wait_for(timeout=20000)  # what the page shows
    # Undo ends the drag (one history entry: its final run) and goes back to the run before it
    dragged = s.shown
    assert dragged is flown.runs[-1][1] and len(s.history.entries) == n_entries
    page.get_by_role("tab", name="History", exact=True).click()
    page.get_by_role("button", name="Undo", exact=True).click()
    wait_for(lambda: s.worker.wait_idle(1) and s.shown is not None and s.shown.metrics.mse_m2 == before, 60,
             "the run before the drag, restored")
    assert len(s.history.entries) == n_entries + 1 and s.history.entries[-1].result is dragged
    assert s.history.current is s.history.entries[-2]
