"""Tampered GUI values: what a client can send over viser's websocket but no browser widget sends.

The app runs as its own process (its whole log is a file we read); a headless websocket client
(headless.HeadlessClient (tests/headless.py), decoding what the server sends as a tab would) sends every value of
the corpus to every widget of its tab, then checks the server log (no traceback, one line per
rejected message), the widgets (back to their last valid value), the error line (names the field),
the same tab's next valid change and a fresh tab."""

from __future__ import annotations

import math
import re
import signal
import time

import pytest
from headless import HeadlessClient, start_app_process

from quadsim_app.guard import check_value, field_name, typed_out_of_range

NAN, INF = float("nan"), float("inf")
CORPUS = (NAN, INF, -INF, 1e308, -1e308, "abc", "", None, [], [1.0, 2.0], [NAN, 0.0, 0.0], {}, {"a": 1})
ERROR_PREFIX = "Error:"


def wait_for(predicate, timeout: float, what: str):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.02)
    raise AssertionError(f"timed out waiting for {what}")


def markdowns(client: HeadlessClient) -> list[str]:
    return [w["props"].get("_markdown", "") for w in list(client.widgets.values()) if w["type"] == "GuiMarkdownMessage"]


def readout(client: HeadlessClient) -> str | None:
    for text in markdowns(client):
        if re.search(r"MSE [^ ]+ m²", text):
            return text
    return None


def error_line(client: HeadlessClient) -> str | None:
    for w in list(client.widgets.values()):
        text = w["props"].get("_markdown", "")
        if w["type"] == "GuiMarkdownMessage" and ERROR_PREFIX in text and w["props"].get("visible", True):
            return text
    return None


def inputs(client: HeadlessClient) -> dict[str, dict]:
    """Every widget a browser can send a value for (buttons included; markdown and folders not)."""
    kinds = ("Slider", "Number", "Dropdown", "Vector3", "Checkbox", "Button", "ButtonGroup", "UploadButton", "Text")
    return {u: w for u, w in list(client.widgets.items())
            if w["type"] in {f"Gui{k}Message" for k in kinds}}


@pytest.fixture
def app_process(tmp_path):
    log = tmp_path / "server.log"
    proc, url, _ = start_app_process(tmp_path / "exports", timeout_s=60, log_path=log)
    yield proc, int(url.rsplit(":", 1)[1]), log
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(15)
        except Exception:
            proc.kill()


@pytest.mark.slow
def test_tampered_corpus_is_rejected_without_tracebacks(app_process):
    proc, port, log = app_process
    tab = HeadlessClient(port, record=True)
    try:
        first = wait_for(lambda: readout(tab), 180, "the first result")
        widgets = inputs(tab)
        assert len(widgets) >= 40, sorted(w["label"] for w in widgets.values())
        before = {u: w["value"] for u, w in widgets.items()}
        sent = 0
        for value in CORPUS:
            for uuid in widgets:
                tab.set_value(uuid, value)
                sent += 1
        assert sent == len(widgets) * len(CORPUS)
        # A value a browser sends while typing into a box (a finite number, three of them, a string) is
        # committed only once typing pauses: the corpus's later values overtake those, never checked.
        typed = {"GuiNumberMessage": lambda v: isinstance(v, float) and math.isfinite(v),
                 "GuiVector3Message": lambda v: isinstance(v, list) and len(v) == 3 and all(
                     isinstance(x, float) and math.isfinite(x) for x in v),
                 "GuiTextMessage": lambda v: isinstance(v, str)}
        overtaken = sum(1 for w in widgets.values() if w["type"] in typed for v in CORPUS if typed[w["type"]](v))
        assert overtaken > 0
        sent -= overtaken

        def rejected() -> int:
            return log.read_text(encoding="utf-8", errors="replace").count(": rejected ")

        wait_for(lambda: rejected() >= sent, 60, f"{sent} rejection log lines (have {rejected()})")
        time.sleep(0.5)  # anything else the server would log
        text = log.read_text(encoding="utf-8", errors="replace")
        assert "Traceback" not in text, text[-3000:]
        assert rejected() == sent, "one log line per rejected message"
        lines = [ln for ln in text.splitlines() if ": rejected " in ln]
        assert all(len(ln) < 300 for ln in lines), max(lines, key=len)
        assert any("Kp x = nan: must be a finite number" in ln for ln in lines), lines[:5]
        assert any("Trajectory = 'abc': must be one of 'Diamond helix', 'Circular helix'" in ln for ln in lines)
        assert proc.poll() is None

        # The widgets went back to their last valid values, the result on screen did not change,
        # and the error line names the field of the last rejected message.
        held = {u for u, w in widgets.items()  # buttons hold no value; playback moves the time slider
                if w["type"] not in ("GuiButtonMessage", "GuiUploadButtonMessage") and w["label"] != "Time [s]"}

        def not_back() -> list:
            return [(w["label"], w["value"], before[u]) for u, w in inputs(tab).items()
                    if u in held and not _same(w["value"], before[u])]

        try:
            wait_for(lambda: not not_back(), 10, "every widget back at its last valid value")
        except AssertionError:
            raise AssertionError(f"not back at the last valid value: {not_back()}") from None
        time_slider = next(w for w in inputs(tab).values() if w["label"] == "Time [s]")
        assert isinstance(time_slider["value"], float) and math.isfinite(time_slider["value"])
        assert readout(tab) == first
        last_label = field_name_of(widgets[list(widgets)[-1]])
        err = wait_for(lambda: error_line(tab), 10, "the error line")
        wait_for(lambda: last_label in (error_line(tab) or ""), 10, f"the error line naming {last_label!r}")
        assert "rejected" in err, err
        print(err)

        # The same tab's next valid change runs and clears the error line.
        kp_x = next(u for u, w in widgets.items() if w["label"] == "Kp x")
        tab.set_value(kp_x, 7.5)
        wait_for(lambda: readout(tab) != first, 30, "a new result after a valid change")
        wait_for(lambda: error_line(tab) is None, 10, "the error line to go")
        assert inputs(tab)[kp_x]["value"] == 7.5

        # A fresh tab gets its own first result.
        fresh = HeadlessClient(port, record=True)
        try:
            assert wait_for(lambda: readout(fresh), 60, "a fresh tab's first result")
        finally:
            fresh.close()
        assert "Traceback" not in log.read_text(encoding="utf-8", errors="replace")
    finally:
        tab.close()


def field_name_of(widget: dict) -> str:
    return str(widget["label"]).split(" = ", 1)[0]


def _same(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, float):
        return a == b or (math.isnan(a) and math.isnan(b))
    if isinstance(a, list | tuple) and isinstance(b, list | tuple):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    return a == b


# ---- the checks themselves, on real viser handles ----------------------------------------------


@pytest.fixture(scope="module")
def server():
    import viser

    s = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    yield s
    s.stop()


def test_check_value_per_widget_kind(server):
    g = server.gui
    slider = g.add_slider("Kp x", 0.0, 60.0, 0.3, 6.19)
    number = g.add_number("Duration [s]", 8.0, min=0.5, max=120.0)
    dropdown = g.add_dropdown("Trajectory", ("Diamond helix", "Circle helix"))
    vec = g.add_vector3("Start [m]", (0.0, 0.0, 0.0), min=(-50.0,) * 3, max=(50.0,) * 3)
    box = g.add_checkbox("Feedforward", False)
    button = g.add_button("Save gains")
    group = g.add_button_group("Preset", ("report", "tuned"))
    log_slider = g.add_slider("Q x = 2000", -3.0, 6.0, 0.01, 3.3)
    assert field_name(log_slider) == "Q x"

    for h, ok in ((slider, 59.5), (slider, 3), (number, 0.5), (dropdown, "Circle helix"), (vec, [1.0, -2, 3.5]),
                  (box, True), (button, True), (group, "tuned"), (log_slider, -3.0)):
        assert check_value(h, ok) is None, (h.label, ok)
    bad = [(slider, NAN, "finite"), (slider, INF, "finite"), (slider, 60.5, "within [0, 60]"),
           (slider, True, "number"), (slider, "5", "number"), (slider, None, "number"), (slider, [1.0], "number"),
           (number, 0.4, "within [0.5, 120]"), (number, 1e308, "within"), (dropdown, "abc", "one of"),
           (dropdown, 1, "one of"), (vec, [1.0, 2.0], "three"), (vec, [0.0, NAN, 0.0], "[1]"),
           (vec, [0.0, 0.0, 51.0], "[2]"), (vec, "abc", "three"), (box, 1, "true or false"),
           (button, "abc", "true or false"), (group, "nope", "one of"), (log_slider, 1e308, "within")]
    for h, value, words in bad:
        problem = check_value(h, value)
        assert problem is not None and words in problem, (h.label, value, problem)

    # Finite numbers out of range are what a browser sends while the user types: refused, but not
    # written back over the typing; anything else is written back.
    assert typed_out_of_range(slider, 61.0) and typed_out_of_range(number, 0.0)
    assert typed_out_of_range(vec, [0.0, 0.0, 99.0])
    assert not typed_out_of_range(slider, NAN) and not typed_out_of_range(slider, "5")
    assert not typed_out_of_range(vec, [0.0, INF, 0.0]) and not typed_out_of_range(dropdown, "abc")
