"""The vehicles in headless Chromium (Playwright, Debian's /usr/bin/chromium, software WebGL): choose
an identified Crazyflie in World → Vehicle, see the Result's fragile-gains line, fly the Mellinger
on it and see its MSE, and fly the real-Crazyflies table. The server runs in-process (the test
also looks at the session); every wait is explicit."""

from __future__ import annotations

from apphelpers import BROWSER, VIEWPORT, app_fixture, chromium, open_page, wait_for

from quadsim import Vehicle
from quadsim_app.plots import fmt_mse
from quadsim_app.viser_internals import widget_id
from quadsim_app.world import vehicle_option

pytestmark = BROWSER


app = app_fixture()


def pick(page, handle, option: str) -> None:
    dropdown = page.locator(f'[id="{widget_id(handle)}"]')
    dropdown.scroll_into_view_if_needed()
    dropdown.click()
    page.get_by_role("option", name=option, exact=True).click()


def test_a_crazyflie_with_the_mellinger_and_the_real_crazyflies_table(app):
    errors: list[str] = []
    with chromium(VIEWPORT) as ctx:
        page, s = open_page(app, ctx, errors=errors)
        page.get_by_role("tab", name="World", exact=True).click()
        pick(page, s.panel.vehicle_folder.dropdown, vehicle_option("cf2x_L250"))
        wait_for(lambda: s.worker.wait_idle(1) and s.shown is not None
                 and s.shown.scenario.vehicle == Vehicle.preset("cf2x_L250"), 120.0, "the run on cf2x_L250")
        page.get_by_text("identified rotors: their own dynamics", exact=False).first.wait_for(timeout=20000)
        # the report's PD is fragile on it: the pinned Result says so
        page.get_by_text("⚠ on cf2x_L250: the closed loop is unstable", exact=False).first.wait_for(timeout=30000)

        page.get_by_role("tab", name="Tune", exact=True).click()
        pick(page, s.panel.controller.dropdown, "Mellinger")
        wait_for(lambda: s.worker.wait_idle(1) and s.shown is not None
                 and s.shown.scenario.gains.name == "mellinger", 120.0, "the Mellinger's run")
        assert s.shown.scenario.config.inner_rate_hz == 500
        page.get_by_text(f"MSE {fmt_mse(s.shown.metrics.mse_m2)} m²", exact=False).first.wait_for(timeout=20000)
        wait_for(lambda: s.analysis.worker.wait_idle(1) and not s.fragile_md.visible, 30.0, "no fragile line")

        page.get_by_role("tab", name="Compare", exact=True).click()
        button = page.get_by_role("button", name="Fly on the real Crazyflies")
        button.scroll_into_view_if_needed()
        button.click()
        wait_for(lambda: s.crazyflies.wait_idle(1) and s.crazyflies.rows is not None, 120.0, "the table")
        page.get_by_text("Mellinger on the real Crazyflies", exact=False).first.wait_for(timeout=20000)
        for r in s.crazyflies.rows:
            page.get_by_role("cell", name=r.vehicle, exact=True).first.wait_for(timeout=20000)
            if r.status != "refused":
                page.get_by_role("cell", name=f"{r.mse_m2:.3e}", exact=True).first.wait_for(timeout=20000)
        assert page.get_by_role("cell", name="refused", exact=True).first.is_visible()  # RotorPy's: no PWM range
        page.close()
    assert not errors, f"JavaScript errors in the page: {errors[:3]}"
