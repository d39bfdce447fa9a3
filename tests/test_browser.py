"""The tuning app in headless Chromium (Playwright, Debian's /usr/bin/chromium, software WebGL).

The server runs in-process on 127.0.0.1 (free port) so the tests can also look at the session the
page created. Page load under SwiftShader takes several seconds: every wait is explicit, with a
timeout."""

from __future__ import annotations

import io
import re
import time

import numpy as np
import pytest
from apphelpers import BROWSER, MSE_RE, VIEWPORT, app_fixture, chromium, open_page, settled_box, wait_for

import quadsim
from quadsim_app.plots import fmt_mse
from quadsim_app.viser_internals import widget_id

pytestmark = BROWSER



app = app_fixture()


@pytest.fixture(scope="module")
def context():
    with chromium(VIEWPORT) as ctx:
        yield ctx


@pytest.fixture
def tab(app, context):
    """(page, session): a page showing its first result."""
    errors = []  # e.g. a uPlot option the client cannot use
    page, session = open_page(app, context, errors=errors)
    yield page, session
    page.close()
    assert not errors, f"JavaScript errors in the page: {errors[:3]}"


def mse_text(page) -> str:
    return MSE_RE.search(page.get_by_text(MSE_RE).first.inner_text()).group(0)


def canvas_box(page) -> dict:
    """Bounding box of the 3D canvas (the largest canvas; the plots are canvases too)."""
    boxes = [c.bounding_box() for c in page.locator("canvas").all()]
    boxes = [b for b in boxes if b and b["width"] > 0 and b["height"] > 0]
    return max(boxes, key=lambda b: b["width"] * b["height"])


def screenshot_rgb(page, clip: dict) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(page.screenshot(clip=clip))).convert("RGB"))


def test_page_loads_and_webgl_canvas_renders(tab):
    page, session = tab
    box = canvas_box(page)
    assert box["width"] > 400 and box["height"] > 400

    def rendered():  # the scene's own content: the blue target line must be drawn
        img = screenshot_rgb(page, box).astype(int)
        blue = (img[..., 2] > 150) & (img[..., 0] < 110) & (img[..., 1] < 150)
        return [img] if blue.sum() > 200 else None
    (img,) = wait_for(rendered, 30.0, "the target line in the WebGL canvas")
    assert len(np.unique(img.reshape(-1, 3), axis=0)) > 50  # not blank, not a flat fill
    assert img.std() > 5.0


def test_moving_a_pd_slider_changes_the_mse_readout(tab):
    page, session = tab
    before = mse_text(page)
    assert before == f"MSE {fmt_mse(session.shown.metrics.mse_m2)} m²"
    slider = session.panel.controller["pd"].sliders[("kp_pos", 0)]  # Kp x, 0..60, report 6.19
    root = page.locator(f'[id="{widget_id(slider)}"]')
    thumb = root.locator('[role="slider"]')
    thumb.scroll_into_view_if_needed()
    track = root.bounding_box()
    tb = thumb.bounding_box()
    # drag the thumb to ~20 % of the track (Kp x ≈ 12)
    page.mouse.move(tb["x"] + tb["width"] / 2, tb["y"] + tb["height"] / 2)
    page.mouse.down()
    page.mouse.move(track["x"] + 0.2 * track["width"], tb["y"] + tb["height"] / 2, steps=8)
    page.mouse.up()
    wait_for(lambda: session.shown.scenario.gains.kp_pos[0] > 9.0, 30.0, "the dragged gain on the server")
    session.worker.wait_idle(10)
    dragged = session.shown.scenario.gains.kp_pos[0]
    # keyboard arrows on the focused thumb also work
    thumb.focus()
    for _ in range(5):
        page.keyboard.press("ArrowRight")

    def synced():  # the thumb's value has reached the server and been simulated
        shown = round(float(thumb.get_attribute("aria-valuenow")), 2)
        return session.worker.wait_idle(1) and session.shown.scenario.gains.kp_pos[0] == shown

    wait_for(synced, 30.0, "the arrow-key value on the server")
    assert session.shown.scenario.gains.kp_pos[0] > dragged
    expected = f"MSE {fmt_mse(quadsim.simulate(session.panel.scenario()).metrics.mse_m2)} m²"
    wait_for(lambda: mse_text(page) == expected, 30.0, f"the readout to show {expected}")
    assert expected != before


def test_switching_to_lqr_shows_weights_typed_as_weights(tab):
    page, session = tab
    assert page.get_by_text("Kp x", exact=True).is_visible()
    assert not page.get_by_text("log₁₀ Q x", exact=True).is_visible()
    page.locator(f'[id="{widget_id(session.panel.controller.dropdown)}"]').click()
    page.get_by_role("option", name="LQR", exact=True).click()
    page.get_by_text("log₁₀ Q x", exact=True).wait_for(state="visible", timeout=30000)
    page.get_by_text("Kp x", exact=True).wait_for(state="hidden", timeout=30000)
    wait_for(lambda: session.worker.wait_idle(1) and isinstance(session.shown.scenario.gains,
                                                                quadsim.LQRGains), 30.0, "an LQR result")
    # viser's text input has no id: the <input> in the row of its label
    box = page.locator("xpath=//*[normalize-space(text())='Q x']/ancestor::*[.//input][1]//input").first
    assert box.input_value() == "500"  # the weight itself, not its log10
    box.fill("2000")  # typed as a weight
    wait_for(lambda: session.worker.wait_idle(1) and session.shown is not None
             and session.shown.scenario.gains.q_diag[0] == 2000.0, 30.0, "Q x = 2000 on the server")
    q0 = session.panel.controller["lqr"].handles("q_diag")[0]
    slider = page.locator(f'[id="{widget_id(q0)}"]').locator('[role="slider"]')
    wait_for(lambda: abs(float(slider.get_attribute("aria-valuenow")) - 3.30103) < 0.01, 10.0, "the log slider")
    expected = f"MSE {fmt_mse(session.shown.metrics.mse_m2)} m²"
    wait_for(lambda: mse_text(page) == expected, 30.0, "the LQR MSE in the readout")
    page.get_by_text("LQR weights: modified").wait_for(timeout=10000)


def test_export_saves_a_png_of_the_scene(tab):
    from PIL import Image

    page, session = tab
    wait_for(lambda: session.shown is not None, 30.0, "a result")
    time.sleep(1.0)  # let the GLB meshes decode (get_render does not wait for asset loads)
    page.get_by_role("tab", name="Files", exact=True).click()  # the Export folder lives in the Files tab
    page.get_by_role("button", name="Export run").click()
    res = wait_for(lambda: session.files.last_export, 60.0, "the export")
    png = res.folder / "scene.png"
    assert png in res.files, res.warnings
    data = png.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    assert len(data) > 10_000
    img = np.asarray(Image.open(png).convert("RGB"))
    assert img.shape[:2] == (1080, 1920)  # the stated size, not the browser's canvas size
    assert len(np.unique(img.reshape(-1, 3), axis=0)) > 50  # not a single colour
    assert {"summary.json", "samples.csv"} <= {p.name for p in res.files}
    page.get_by_text("Saved to").wait_for(timeout=30000)


def test_a_diverging_change_draws_the_partial_run_and_the_readout_matches_the_panel(tab):
    page, session = tab
    p = session.panel
    for key in (("kd_att", 0), ("kd_att", 2)):  # Kd roll (pitch follows: linked) and Kd yaw to 0
        slider = page.locator(f'[id="{widget_id(p.controller["pd"].sliders[key])}"]')
        box = slider.locator("xpath=..").locator("input[type=text]")
        box.fill("0")
        box.press("Tab")
    wait_for(lambda: session.worker.wait_idle(1) and session.shown is not None
             and session.shown.scenario.gains.kd_att == (0.0, 0.0, 0.0), 30.0, "the diverging gains")
    r = session.shown
    assert r.status == "diverged" and r.scenario == p.scenario()  # the drawn run is the panel's
    page.get_by_text(re.compile("DIVERGED")).first.wait_for(timeout=30000)
    expected = f"MSE {fmt_mse(r.metrics.mse_m2)} m²"
    wait_for(lambda: mse_text(page) == expected, 30.0, f"the readout to show {expected}")
    assert page.get_by_text("PD gains: modified").is_visible()
    t = session.plots.error.series_data[0]
    assert t[-1] == r.t_s[-1] < 9.0 and session.scene.diverge_marker.visible
    page.get_by_role("tab", name="Tune", exact=True).click()  # the button's tab, whatever was open
    page.get_by_role("button", name="Reset to Table 1").click(timeout=60000)
    wait_for(lambda: session.worker.wait_idle(1) and session.shown is not None
             and session.shown.scenario.gains == quadsim.PDGains(), 30.0, "Table 1 again")
    page.get_by_text("PD gains: report Table 1").wait_for(timeout=10000)
    page.get_by_text(re.compile("DIVERGED")).first.wait_for(state="hidden", timeout=30000)


def test_arrow_keys_on_a_focused_slider_leave_the_camera_still(tab):
    page, session = tab
    slider = session.panel.controller["pd"].sliders[("kp_pos", 1)]  # Kp y
    thumb = page.locator(f'[id="{widget_id(slider)}"]').locator('[role="slider"]')
    thumb.scroll_into_view_if_needed()
    time.sleep(1.0)
    cam = session.client.camera
    before = (tuple(np.round(cam.position, 6)), tuple(np.round(cam.wxyz, 6)))
    v0 = slider.value
    thumb.focus()
    for key in ("ArrowRight", "ArrowRight", "ArrowUp", "ArrowLeft", "ArrowRight"):
        page.keyboard.down(key)
        time.sleep(0.15)  # held: the camera would turn ~7° per press
        page.keyboard.up(key)
    wait_for(lambda: slider.value == v0 + 3 * slider.step, 30.0, "the slider to move 3 steps")
    time.sleep(1.0)  # any camera message the keys caused has arrived by now
    after = (tuple(np.round(cam.position, 6)), tuple(np.round(cam.wxyz, 6)))
    assert after == before


def test_the_plots_follow_a_change(tab):
    page, session = tab
    plot = page.get_by_text("Position error p − p_des [mm]").locator("xpath=ancestor::*[.//canvas][1]")
    box = settled_box(plot)
    before = screenshot_rgb(page, box).astype(int)
    session.panel.controller["pd"].sliders[("kp_pos", 1)].value = 40.0  # ey shrinks from ~200 mm to a few tens
    wait_for(lambda: session.worker.wait_idle(1) and session.shown.scenario.gains.kp_pos[1] == 40.0, 30.0,
             "the new run")

    def changed():
        after = screenshot_rgb(page, box).astype(int)
        return np.abs(after - before).sum(axis=2).astype(bool).mean() > 0.01
    wait_for(changed, 20.0, "the error plot to redraw")


def test_a_disturbance_preset_brings_the_monte_carlo_bundle(tab):
    page, session = tab
    page.get_by_role("tab", name="World", exact=True).click()  # the World tab opens its folders
    dropdown = page.locator(f'[id="{widget_id(session.panel.world.preset)}"]')
    dropdown.scroll_into_view_if_needed()
    dropdown.click()
    page.get_by_role("option", name="indoor", exact=True).click()
    wait_for(lambda: session.worker.wait_idle(1) and session.shown is not None
             and session.shown.scenario.disturbance == quadsim.Disturbance.preset("indoor"), 30.0, "the indoor run")
    assert session.montecarlo.wait_idle(60)
    page.get_by_text("Disturbances: indoor").wait_for(timeout=10000)
    page.get_by_text(re.compile(r"Monte-Carlo, 50 runs")).wait_for(timeout=30000)
    b = session.montecarlo.bundle
    assert b is not None and b.scenario == session.shown.scenario and len(b.results) == 50
    page.get_by_text("Tracking error ‖p − p_des‖ [mm]: nominal, Monte-Carlo median and p5–p95").wait_for(
        timeout=10000)


def test_restoring_a_history_entry_flies_its_mse_exactly(tab):
    page, s = tab
    slider = s.panel.controller["pd"].sliders[("kd_pos", 0)]
    for v in (3.0, 4.5, 6.0):  # three committed runs: each value still for longer than the settle window
        slider.value = v
        wait_for(lambda v=v: s.worker.wait_idle(1) and s.history.current is not None
                 and s.history.current.result.scenario.gains.kd_pos[0] == v, 30, f"the run of {v} committed")
    entry = next(e for e in s.history.entries if e.result.scenario.gains.kd_pos[0] == 4.5)
    n_entries = len(s.history.entries)
    page.get_by_role("tab", name="History", exact=True).click()
    dropdown = page.locator(f'[id="{widget_id(s.history_folder.dropdown)}"]')
    dropdown.click()
    page.get_by_role("option", name=entry.label(), exact=True).click()
    wait_for(lambda: s.history_folder.selected() == entry.n, 20, "the entry picked")
    page.get_by_role("button", name="Restore", exact=True).click()
    wait_for(lambda: s.worker.wait_idle(1) and s.history.current is entry and s.shown is not None
             and s.shown.scenario == entry.result.scenario, 30, "the restored run")
    assert s.shown.metrics.mse_m2 == entry.result.metrics.mse_m2  # bit for bit
    assert slider.value == 4.5 and len(s.history.entries) == n_entries  # no new entry
    want = f"MSE {fmt_mse(entry.mse)} m²"
    wait_for(lambda: mse_text(page) == want, 20, "the restored MSE on the page")
    # Undo and Redo from the page: back to the entry before, forward again
    page.get_by_role("button", name="Undo", exact=True).click()
    before = s.history.entries[s.history.entries.index(entry) - 1]
    wait_for(lambda: s.worker.wait_idle(1) and s.shown is not None and s.shown.scenario == before.result.scenario,
             30, "the undo")
    wait_for(lambda: mse_text(page) == f"MSE {fmt_mse(before.mse)} m²", 20, "the undone MSE on the page")
    page.get_by_role("button", name="Redo", exact=True).click()
    wait_for(lambda: s.worker.wait_idle(1) and s.shown is not None and s.shown.scenario == entry.result.scenario,
             30, "the redo")
    assert s.shown.metrics.mse_m2 == entry.mse and s.history.current is entry


def test_the_plot_legends_show_no_playback_cursor_value(tab):
    page, s = tab
    canvas = page.locator(".u-over").first  # the position error plot: hover it, its legend shows values
    canvas.scroll_into_view_if_needed()
    box = canvas.bounding_box()
    page.mouse.move(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)
    page.wait_for_timeout(300)
    rows = page.evaluate("() => [...document.querySelectorAll('.u-legend tr')]"
                         ".filter(r => r.offsetParent !== null).map(r => r.textContent)")
    assert any(r.startswith("ex") for r in rows), rows  # the legend is there, with values
    assert not [r for r in rows if "playback" in r], rows
    assert page.locator(".u-legend .quadsim-time-cursor").count() > 0  # hidden, not missing
