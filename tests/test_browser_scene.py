"""The 3D view in headless Chromium at 1600×1000 (Playwright, Debian's /usr/bin/chromium, software
WebGL): scene.png framed to the run with its title and legend; an auto-tune leaves no
"non-existent component" error in the console."""

from __future__ import annotations

import time

import numpy as np
import pytest
from apphelpers import BROWSER, app_fixture, chromium, open_page, wait_for

from quadsim_app.export import TITLE_PX

pytestmark = BROWSER


app = app_fixture(render_timeout_s=60.0)


@pytest.fixture(scope="module")
def context():
    with chromium({"width": 1600, "height": 1000}) as ctx:
        yield ctx


@pytest.fixture
def tab(app, context):
    """(page, session, console messages [(type, text)]) of a page showing its first result."""
    console: list[tuple[str, str]] = []
    page, session = open_page(app, context, console=console, wait_mse=False)
    yield page, session, console
    page.close()


def test_scene_png_is_framed_to_the_run_with_title_and_legend(tab):
    from PIL import Image

    page, s, _ = tab
    time.sleep(1.0)  # let the GLB meshes decode (get_render does not wait for asset loads)
    res = s.files.export()
    png = res.folder / "scene.png"
    assert png in res.files, res.warnings
    img = np.asarray(Image.open(png).convert("RGB")).astype(int)
    assert img.shape[:2] == (1080, 1920)
    # the title band: dark text on white
    band = img[:TITLE_PX]
    assert (band.min(axis=2) < 100).sum() > 500
    # the content: saturated pixels (the blue reference, the green→red path, the markers) outside
    # the legend box; its bounding box fills most of the render
    body = img[TITLE_PX:]
    sat = body.max(axis=2) - body.min(axis=2) > 70
    legend = sat[:320, :620].copy()
    assert legend.sum() > 200  # the legend's colour swatches
    sat[:320, :620] = False
    ys, xs = np.nonzero(sat)
    assert len(xs) > 2000, "no coloured content in the render"
    w = (np.percentile(xs, 99.5) - np.percentile(xs, 0.5)) / body.shape[1]
    h = (np.percentile(ys, 99.5) - np.percentile(ys, 0.5)) / body.shape[0]
    assert max(w, h) > 0.6 and w * h > 0.25, f"the run fills {w:.0%} × {h:.0%} of the render"
    blue = (np.abs(body - (40, 90, 220)).sum(axis=2) < 90)
    blue[:320, :620] = False
    assert blue.sum() > 500  # the reference line is drawn


def test_no_non_existent_component_error_after_an_auto_tune(tab):
    page, s, console = tab
    p = s.panel.trajectory
    p.dropdown.value = next(label for label, n in p._by_label.items() if n == "hover")
    p.input("duration_s").value = 2.0  # a short mission: the tuning's 200 candidates fly quickly
    assert s.worker.wait_idle(60)
    s.tune.budget.value = "200"
    page.get_by_role("tab", name="Auto-tune", exact=True).click()
    page.get_by_role("button", name="Auto-tune").click()
    wait_for(lambda: s.tune.job is not None or s.tune.last is not None, 30, "the tuning to start")
    wait_for(lambda: s.tune.job is None, 600, "the tuning to finish")
    page.get_by_text("Tuned vs current gains").wait_for(timeout=30000)  # the preview; the sliders wait
    page.get_by_role("button", name="Take tuned gains").click()
    page.get_by_text("Undo goes back").wait_for(timeout=30000)
    page.get_by_role("button", name="Undo auto-tune").click()
    page.get_by_text("restored").wait_for(timeout=30000)
    time.sleep(2.0)  # any update still on its way has arrived
    bad = [text for kind, text in console if "non-existent component" in text]
    assert not bad, bad[:3]
    assert not [text for kind, text in console if kind == "error"], console[-5:]
