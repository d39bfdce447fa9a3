"""The plots' axes as rendered in headless Chromium at 1600×1000 (Playwright, /usr/bin/chromium):
every axis of the error plots, the Monte-Carlo histogram, the compare overlay and Bode has at least
three labelled ticks, no tick label outside its canvas (clipped), and the Bode frequency axis ticks
only decades. The ticks are read off the uPlot instances viser registers for tests
(window.__viserTestpoints.uplots: the axis' splits and rendered values, positions by valToPos,
label widths measured with the axis font)."""

from __future__ import annotations

import math
import time

import pytest
from apphelpers import BROWSER, app_fixture, chromium, open_page, wait_for

pytestmark = BROWSER

AXES_JS = """() => {
  const reg = (window.__viserTestpoints || {}).uplots || {};
  const ctx = document.createElement("canvas").getContext("2d");
  return Object.values(reg).map(({chart: u}) => {
    const ratio = u.ctx.canvas.width / u.width;
    return {
      title: (u.root.querySelector(".u-title") || {}).textContent || "",
      width: u.width, height: u.height, left: u.bbox.left / ratio, top: u.bbox.top / ratio,
      axes: u.axes.map(a => {
        const sc = u.scales[a.scale];
        ctx.font = a.font[0];
        const fontPx = a.font[1] / ratio;
        return {side: a.side, min: sc.min, max: sc.max, size: a._size, fontPx,
                ticks: (a._splits || []).map((v, k) => {
                  const text = a._values ? a._values[k] : null;
                  return {v, text: text == null ? "" : String(text), pos: u.valToPos(v, a.scale),
                          width: text == null ? 0 : ctx.measureText(String(text)).width / ratio};
                })};
      })};
  });
}"""


def labelled(axis) -> list[dict]:
    lo, hi = sorted((axis["min"], axis["max"]))
    eps = 1e-9 * max(abs(lo), abs(hi), 1e-300)
    return [t for t in axis["ticks"] if t["text"].strip() and lo - eps <= t["v"] <= hi + eps]


def clipped(plot, axis, tick) -> bool:
    """A tick label drawn (partly) outside the plot's canvas."""
    if axis["side"] in (0, 2):  # top / bottom: centred on its x
        x = plot["left"] + tick["pos"]
        return x - tick["width"] / 2 < 0 or x + tick["width"] / 2 > plot["width"] + 0.5
    y = plot["top"] + tick["pos"]  # left / right: centred on its y, right-aligned within the axis
    half = axis["fontPx"] / 2
    return y - half < -0.5 or y + half > plot["height"] + 0.5 or tick["width"] > axis["size"]


def check(plot) -> list[str]:
    problems = []
    for i, a in enumerate(plot["axes"]):
        ticks = labelled(a)
        if len(ticks) < 3:
            problems.append(f"{plot['title']!r} axis {i}: {len(ticks)} labelled ticks {[t['text'] for t in ticks]}")
        problems += [f"{plot['title']!r} axis {i}: tick {t['text']!r} clipped" for t in ticks if clipped(plot, a, t)]
        texts = [t["text"] for t in ticks]
        if len(set(texts)) != len(texts):
            problems.append(f"{plot['title']!r} axis {i}: repeated labels {texts}")
    return problems


app = app_fixture()


@pytest.mark.timeout(1500)  # on a cold cache the indoor world and the comparison compile kernel variants first
def test_every_plot_axis_has_three_labelled_unclipped_ticks_and_bode_ticks_decades(app):
    errors: list[str] = []
    with chromium({"width": 1600, "height": 1000}) as ctx:
        page, s = open_page(app, ctx, errors=errors, run_timeout_s=600)
        s.panel.world.preset.value = "indoor"  # a random world: the bundle's histogram
        wait_for(lambda: s.worker.wait_idle(1) and s.shown is not None
                 and s.shown.scenario.disturbance.random, 600, "the indoor run")
        assert s.montecarlo.wait_idle(600)
        page.get_by_role("tab", name="Compare", exact=True).click()  # its tab opens the folder
        page.get_by_role("button", name="Fly all controllers").click()
        wait_for(lambda: s.compare.wait_idle(1) and s.compare.fresh, 600, "the comparison")
        page.get_by_role("tab", name="Analysis", exact=True).click()
        wait_for(lambda: s.analysis.magnitude.title.startswith("Bode magnitude [dB]: "), 600, "the analysis")
        # the plots of the left panel always, and those of the tab on show: each tab in turn
        left = ("Position error", "Tracking error ‖p − p_des‖ [mm]: nominal")
        per_tab = {"World": ("MSE histogram",), "Compare": ("compared and pinned runs",),
                   "Analysis": ("Bode magnitude", "Bode phase", "Closed-loop poles")}
        found = {}
        for tab_name, in_tab in per_tab.items():
            page.get_by_role("tab", name=tab_name, exact=True).click()
            wanted = left + in_tab

            def plots(wanted=wanted):
                got = {pl["title"]: pl for pl in page.evaluate(AXES_JS)}
                hits = {w: next((pl for t, pl in got.items() if w in t), None) for w in wanted}
                return hits if all(pl is not None and pl["axes"][0]["ticks"] for pl in hits.values()) else None

            wait_for(plots, 60, f"the plots of the {tab_name} tab rendered")
            time.sleep(1.0)
            found.update(plots())
        problems = [msg for pl in found.values() for msg in check(pl)]
        assert not problems, "\n".join(problems)
        for w in ("Bode magnitude", "Bode phase"):  # only decades on ω, each labelled
            ticks = found[w]["axes"][0]["ticks"]
            assert all(abs(math.log10(t["v"]) - round(math.log10(t["v"]))) < 1e-9 for t in ticks)
            assert all(t["text"] for t in ticks)
        page.close()
    assert not errors, f"JavaScript errors in the page: {errors[:3]}"
