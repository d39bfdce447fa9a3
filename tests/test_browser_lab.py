"""The lab parts of the app in headless Chromium (Playwright, Debian's /usr/bin/chromium, software
WebGL): the minimum-snap waypoint handles render, the controller comparison shows its table. The
server runs in-process (the test also looks at the session); every wait is explicit."""

from __future__ import annotations

import io
import re
import time

import numpy as np
from apphelpers import BROWSER, VIEWPORT, app_fixture, chromium, open_page, wait_for

import quadsim
from quadsim.model.controllers import label_of
from quadsim_app.viser_internals import widget_id

GIZMO_RED = np.array([255, 32, 96])  # drei PivotControls' x-axis colour (nothing else in the scene is near it)

pytestmark = BROWSER


def canvas_box(page) -> dict:
    boxes = [c.bounding_box() for c in page.locator("canvas").all()]
    boxes = [b for b in boxes if b and b["width"] > 0 and b["height"] > 0]
    return max(boxes, key=lambda b: b["width"] * b["height"])


def gizmo_pixels(page, box) -> int:
    """Pixels of the 3D view near a transform handle's x-axis colour."""
    from PIL import Image

    img = np.asarray(Image.open(io.BytesIO(page.screenshot(clip=box))).convert("RGB")).astype(int)
    return int((np.abs(img - GIZMO_RED).max(axis=2) < 25).sum())


app = app_fixture()


def test_minsnap_handles_render_and_the_comparison_shows_its_table(app):
    errors: list[str] = []
    with chromium(VIEWPORT) as ctx:
        page, s = open_page(app, ctx, errors=errors)
        box = canvas_box(page)
        time.sleep(1.0)
        n0 = gizmo_pixels(page, box)  # the diamond: no handles (a few path or propeller pixels)

        # switch to the minimum-snap trajectory: one handle per waypoint, drawn
        dropdown = page.locator(f'[id="{widget_id(s.panel.trajectory.dropdown)}"]')
        dropdown.scroll_into_view_if_needed()
        dropdown.click()
        page.get_by_role("option", name="Minimum-snap", exact=True).click()
        wait_for(lambda: s.worker.wait_idle(1) and s.shown is not None
                 and s.shown.scenario.trajectory.name == "minsnap", 30.0, "the minimum-snap run")
        assert len(s.scene.waypoint_handles) == 4
        page.get_by_text("minimum-snap", exact=False).first.wait_for(timeout=20000)
        wait_for(lambda: gizmo_pixels(page, box) > n0 + 250, 30.0, "the waypoint handles in the WebGL canvas")

        # fly all controllers: the side-by-side table appears
        page.get_by_role("tab", name="Compare", exact=True).click()  # its tab opens the folder
        button = page.get_by_role("button", name="Fly all controllers")
        button.scroll_into_view_if_needed()
        button.click()
        wait_for(lambda: s.compare.wait_idle(1) and s.compare.fresh, 60.0, "the comparison")
        page.get_by_text("Controllers compared").wait_for(timeout=30000)
        for name, r in s.compare.comparison.results.items():
            assert r.metrics.mse_m2 == quadsim.simulate(r.scenario).metrics.mse_m2
            cell = page.get_by_role("cell", name=f"{r.metrics.mse_m2:.3e}", exact=True)
            cell.first.wait_for(timeout=20000)
            assert page.get_by_role("cell", name=label_of(name), exact=True).first.is_visible()
        page.get_by_text(re.compile(r"Tracking error .* compared and pinned runs")).wait_for(timeout=20000)
        time.sleep(1.0)  # the overlay plot and the three coloured paths render
        page.close()
    assert not errors, f"JavaScript errors in the page: {errors[:3]}"
