"""The run history of a tab, driven headlessly (headless.HeadlessClient (tests/headless.py) tabs on an in-process
server): committed runs, undo / redo / restore (every control back, the MSE bit for bit), the pair
pinned for the compare, and "previous" being the run before a gesture.

The module's default server commits every run at once (conftest: ghost_settle_s=0); the gesture
tests run a server of their own with a settle window."""

from __future__ import annotations

import html
import re
import time

import pytest
from apphelpers import new_session, wait_for
from headless import HeadlessClient

import quadsim
from quadsim_app.history import MAX_ENTRIES
from quadsim_app.plots import fmt_mse, readout_markdown, reason_text
from quadsim_app.server import create_app
from quadsim_app.viser_internals import widget_id


def settle(s) -> None:
    assert s.worker.wait_idle(600), "the worker did not become idle"  # a new world may compile its kernel first


def kp(s, i: int = 0):
    return s.panel.controller["pd"].sliders[("kp_pos", i)]


def fly(s, slider, value: float) -> quadsim.Result:
    slider.value = value
    settle(s)
    return s.shown


def shown_mse_text(s) -> str:
    m = re.search(r"\*\*MSE ([^ *]+) m²\*\*", s.readout.content)
    assert m, s.readout.content
    return m.group(1)


def test_every_committed_run_is_an_entry_most_recent_first(tab):
    _, s = tab
    first = s.shown
    runs = [fly(s, kp(s), v) for v in (7.0, 8.0, 9.0)]
    h = s.history
    assert [e.result for e in h.entries] == [first, *runs] and h.current is h.entries[-1]
    assert [e.n for e in h.entries] == [1, 2, 3, 4]
    table = s.history_folder.md.content
    assert table.index("#4") < table.index("#3") < table.index("#1")  # most recent first
    for e in h.entries:
        assert fmt_mse(e.mse) in table
    assert s.history_folder.dropdown.options[0].startswith("#4 · PD")
    assert not s.history_folder.undo_button.disabled and s.history_folder.redo_button.disabled
    e = h.entries[-1]
    assert e.controls.scenario == e.result.scenario and e.controls.world == "calm"


def test_undo_redo_move_through_the_history_and_a_new_edit_drops_the_redo_tail(tab):
    _, s = tab
    runs = [fly(s, kp(s), v) for v in (7.0, 8.0, 9.0)]  # entries 2, 3, 4
    assert s.undo()
    settle(s)
    assert s.panel.scenario() == runs[1].scenario and s.shown.scenario == runs[1].scenario
    assert s.shown.metrics.mse_m2 == runs[1].metrics.mse_m2  # bit for bit
    assert shown_mse_text(s) == fmt_mse(runs[1].metrics.mse_m2)
    assert len(s.history.entries) == 4 and s.history.current.result is runs[1]  # no new entry
    assert s.previous is runs[2]  # the run on screen before the undo
    assert s.undo()
    settle(s)
    assert kp(s).value == 7.0 and s.history.current.result is runs[0]
    assert s.redo()
    settle(s)
    assert kp(s).value == 8.0 and s.history.current.result is runs[1]
    assert not s.history_folder.redo_button.disabled
    new = fly(s, kp(s), 10.0)  # a new edit after an undo: entry 4 (kp 9) goes
    assert [e.result.scenario.gains.kp_pos[0] for e in s.history.entries] == [6.19, 7.0, 8.0, 10.0]
    assert s.history.current.result is new and not s.redo() and s.history_folder.redo_button.disabled


def test_restore_sets_every_control_back_exactly(tab):
    _, s = tab
    p = s.panel
    # an entry with much set: LQR with a typed weight, the PD folder unlinked and edited, a circle
    # of its own radius, start / stop of its own, the indoor preset with an edited seed, a plant error
    with p.muted():
        p.controller["pd"].links[0][0].value = False
        kp(s, 1).value = 11.5
    p.controller.dropdown.value = "LQR"
    settle(s)
    p.controller["lqr"].texts("q_diag")[0].value = "1234.5"
    settle(s)
    p.trajectory.dropdown.value = "Circular helix"
    settle(s)
    p.trajectory.input("radius_m", "circle").value = 1.3
    p.world.preset.value = "indoor"
    p.world.seed.value = 7
    p.world.mass_error.value = 10.0
    settle(s)
    target = s.history.current
    want = p.read()[1]
    assert target.result.scenario.gains.name == "lqr" and target.controls == want
    assert target.result.scenario.gains.q_diag[0] == 1234.5
    # everything changes
    p.controller.set_gains(quadsim.PDGains())
    settle(s)
    p.controller["pd"].links[0][0].value = True
    p.trajectory.dropdown.value = "Figure-8"
    p.world.preset.value = "calm"
    p.world.mass_error.value = 0.0
    settle(s)
    assert p.scenario() != target.result.scenario
    n = len(s.history.entries)
    assert s.restore(target.n)
    settle(s)
    assert p.read()[1] == want  # every control: gains of both folders, links, world preset, errors
    assert not p.controller["pd"].links[0][0].value and kp(s, 1).value == 11.5
    assert p.world.preset.value == "indoor" and p.world.seed.value == 7
    assert s.shown.scenario == target.result.scenario
    assert s.shown.metrics.mse_m2 == target.mse
    assert len(s.history.entries) == n and s.history.current is target
    assert "as recorded" in s.history_folder.note.content


def test_diverged_runs_are_recorded_and_invalid_controls_are_not(tab):
    _, s = tab
    with s.panel.muted():
        for i in range(3):
            s.panel.controller["pd"].sliders[("kd_att", i)].value = 0.0
    s.request_run()
    settle(s)
    assert s.shown.status == "diverged" and s.history.current.result is s.shown
    assert "DIVERGED" in s.history.current.label() and "diverged" in s.history_folder.md.content
    n = len(s.history.entries)
    s.panel.trajectory.duration.value = float("nan")  # no valid run: nothing to record
    settle(s)
    assert s.shown is None and len(s.history.entries) == n


def test_the_history_keeps_the_last_entries(tab):
    _, s = tab
    for i in range(MAX_ENTRIES + 3):
        fly(s, kp(s), 5.0 + 0.1 * i)
    h = s.history
    assert len(h.entries) == MAX_ENTRIES and h.entries[-1].n == MAX_ENTRIES + 4
    assert len(s.history_folder.dropdown.options) == MAX_ENTRIES


def test_pinning_two_entries_compares_them_side_by_side(tab):
    _, s = tab
    a = fly(s, kp(s), 7.0)
    b = fly(s, kp(s), 9.0)
    ea, eb = s.history.entries[-2], s.history.entries[-1]
    assert s.pin("A", ea.n) and s.pin("B", eb.n)
    md = s.compare.md.content
    assert "History pair: A vs B" in md
    assert f"A #{ea.n}" in md and f"B #{eb.n}" in md
    assert f"{a.metrics.mse_m2:.3e}" in md and f"{b.metrics.mse_m2:.3e}" in md
    assert f"{b.metrics.mse_m2 - a.metrics.mse_m2:+.3e}" in md
    assert [k for k, _, _ in s.scene._run_nodes["pair"]] == [f"A: {ea.label()}", f"B: {eb.label()}"]
    assert s.compare.overlay.labels[-2:] == (f"A #{ea.n}", f"B #{eb.n}")
    table = s.history_folder.md.content
    assert table.index(f">A</td><td style=\"white-space:nowrap;padding:1px 4px\">#{ea.n}") > 0
    s.compare.clear()
    assert not s.pair and "pair" not in s.scene._run_nodes and "History pair" not in s.compare.md.content


def test_the_buttons_of_the_history_folder(tab):
    client, s = tab
    fly(s, kp(s), 7.0)
    fly(s, kp(s), 8.0)
    f = s.history_folder
    client.set_value(widget_id(f.undo_button), True)  # what a click sends
    wait_for(lambda: s.history.cursor == 1 and s.worker.wait_idle(1) and s.shown.scenario.gains.kp_pos[0] == 7.0,
             20, "the undo")
    first = s.history.entries[0]
    client.set_value(widget_id(f.dropdown), first.label())
    wait_for(lambda: f.selected() == first.n, 10, "the pick")
    client.set_value(widget_id(f.restore_button), True)
    wait_for(lambda: s.history.current is first and s.worker.wait_idle(1)
             and s.shown.scenario == first.result.scenario, 20, "the restore")
    assert s.shown.metrics.mse_m2 == first.mse


def test_the_diverged_text_gives_angles_in_degrees():
    reason = ("diverged at t = 1.23 s: growing oscillation (roll peaks 0.0524 → 1.05 rad, period ≈ 0.31 s); "
              "the tracking error then passed the 5 m bound")
    text = reason_text(reason)
    assert "roll peaks 3° → 60.2°" in text and " rad" not in text
    assert reason_text("growing oscillation (x error peaks 0.1 → 0.9 m, period ≈ 1 s)").endswith("0.9 m, period ≈ 1 s)")
    r = quadsim.simulate(quadsim.Scenario(gains=quadsim.PDGains(kd_att=(0.0, 0.0, 0.0))))
    assert r.status == "diverged"
    assert re.search(r"roll peaks \S+ → \S+ rad", r.reason), r.reason  # the library's text: radians
    md = readout_markdown(r)
    assert html.escape(reason_text(r.reason)) in md
    line = md.split("DIVERGED")[1].split("</span>")[0]
    assert re.search(r"roll peaks [\d.]+° → [\d.]+°", line) and " rad" not in line, line


# ---- gestures: a server with a settle window ----------------------------------------------------

SETTLE_S = 0.5


@pytest.fixture(scope="module")
def slow_app(tmp_path_factory):
    a = create_app("127.0.0.1", 0, exports_dir=tmp_path_factory.mktemp("exports"), render_timeout_s=0.5,
                   ghost_settle_s=SETTLE_S)
    yield a
    a.stop()


@pytest.fixture
def slow_tab(slow_app):
    before = set(slow_app.sessions)
    client = HeadlessClient(slow_app.port, record=True)
    s = new_session(slow_app, before)
    wait_for(lambda: s.history.entries, 10, "the first run committed")
    yield client, s
    client.close()


def test_previous_after_a_fast_sequence_of_browser_values_is_the_run_before_it(slow_tab):
    client, s = slow_tab
    before = s.shown
    uuid = widget_id(kp(s))
    for v in (6.5, 7.0, 7.5, 8.0, 8.5):  # a drag: values 0.1 s apart, each flown
        client.set_value(uuid, v)
        time.sleep(0.1)
    wait_for(lambda: s.worker.wait_idle(1) and s.shown.scenario.gains.kp_pos[0] == 8.5, 20, "the last value")
    assert s.previous is before
    assert f"previous **{fmt_mse(before.metrics.mse_m2)}**" in s.readout.content
    wait_for(lambda: len(s.history.entries) == 2, 10, "the drag committed")
    assert s.history.entries[-1].result is s.shown  # one entry for the drag: its last value
    # the next gesture: "previous" is the drag's final run
    dragged = s.shown
    client.set_value(uuid, 9.0)
    wait_for(lambda: s.worker.wait_idle(1) and s.shown.scenario.gains.kp_pos[0] == 9.0, 20, "the next value")
    assert s.previous is dragged


def test_changes_made_on_the_server_are_timed_by_their_requests(slow_tab):
    _, s = slow_tab
    before = s.shown
    for v in (6.5, 7.0, 7.5):  # quicker than the settle window: one gesture
        kp(s).value = v
        time.sleep(0.05)
    settle(s)
    assert s.previous is before
    wait_for(lambda: len(s.history.entries) == 2, 10, "the gesture committed")
    assert s.history.entries[-1].result.scenario.gains.kp_pos[0] == 7.5


def test_undo_right_after_a_change_commits_it_first(slow_tab):
    _, s = slow_tab
    first = s.shown
    kp(s).value = 7.0
    settle(s)
    assert len(s.history.entries) == 1  # still within the settle window: not committed yet
    assert not s.history_folder.undo_button.disabled and s.history_folder.redo_button.disabled
    assert s.undo()  # the change ends its gesture: committed, then undone
    settle(s)
    assert [e.result.scenario.gains.kp_pos[0] for e in s.history.entries] == [6.19, 7.0]
    assert s.history.current.result is first and s.shown.metrics.mse_m2 == first.metrics.mse_m2
    assert s.redo()
    settle(s)
    assert s.shown.scenario.gains.kp_pos[0] == 7.0 and len(s.history.entries) == 2
