"""The tuning app in-process: a real viser server on 127.0.0.1 (free port) and a minimal Python
websocket client standing in for a browser tab (headless.HeadlessClient (tests/headless.py): it reports a camera,
which makes viser run on_client_connect, and drains what the server sends). Widgets are driven from Python: assigning
`handle.value` runs the on_update callbacks synchronously, as a browser event would on the pool."""

from __future__ import annotations

import json
import math
import re
import signal
import subprocess
import sys
import threading
import time
import urllib.request

import numpy as np
import pytest
from apphelpers import new_session, settle, wait_for, wait_for_run_of_the_controls
from headless import REPO, HeadlessClient, app_env, start_app_process
from numerics import lqr_gain_tolerance

import quadsim
from quadsim.files import gains_from_toml, gains_to_toml
from quadsim_app.export import export_run
from quadsim_app.plots import MAX_POINTS, fmt_mse
from quadsim_app.viser_internals import widget_id


def shown_mse_text(session) -> str:
    m = re.search(r"\*\*MSE ([^ *]+) m²\*\*", session.readout.content)
    assert m, session.readout.content
    return m.group(1)


def http_ok(app) -> bool:
    with urllib.request.urlopen(app.url, timeout=10) as r:
        return r.status == 200 and b"<html" in r.read(4096).lower()


# ---- results follow the panel --------------------------------------------------------------------


def test_page_is_served_on_loopback(app):
    assert app.server.get_host() == "127.0.0.1"
    assert http_ok(app)


def test_initial_result_is_the_report_default(tab):
    _, s = tab
    sc = s.panel.scenario()
    assert sc == quadsim.Scenario()  # PD, Table 1, diamond helix, its own start/stop
    ref = quadsim.simulate(sc)
    assert s.shown.metrics.mse_m2 == ref.metrics.mse_m2
    assert shown_mse_text(s) == fmt_mse(ref.metrics.mse_m2)
    assert "reached goal" in s.readout.content
    assert s.error is None and not s.error_md.visible
    assert s.panel.controller["pd"].folder.visible and not s.panel.controller["lqr"].folder.visible


def test_slider_change_updates_result_plots_and_ghost(tab):
    _, s = tab
    first = s.shown
    s.panel.controller["pd"].sliders[("kp_pos", 0)].value = 8.0
    settle(s)
    sc = s.panel.scenario()
    assert sc.gains.kp_pos == (8.0, 9.0, 18.5)
    ref = quadsim.simulate(sc)
    assert s.shown.scenario == sc
    assert shown_mse_text(s) == fmt_mse(ref.metrics.mse_m2)
    # previous run: ghost path and its MSE beside the new one
    assert s.previous is first
    assert f"previous **{fmt_mse(first.metrics.mse_m2)}**" in s.readout.content
    assert s.scene.ghost.visible and s.scene.path.visible
    # plots carry the new run (decimated)
    t, ex = s.plots.error.series_data[0], s.plots.error.series_data[1]
    assert len(t) <= MAX_POINTS + 1 and t[-1] == pytest.approx(ref.t_s[-1])
    k = np.searchsorted(ref.t_s, t[len(t) // 2])
    assert ex[len(t) // 2] == pytest.approx(1e3 * ref.error_m[k, 0], abs=0.006)  # mm, 2 decimals
    lo, hi = ref.scenario.vehicle.rotor_thrust_limits_N
    thrust = s.plots.thrust.series_data
    assert thrust[-1][0] == pytest.approx(hi, abs=1e-5) and thrust[-2][0] == pytest.approx(lo, abs=1e-5)
    # the time cursor: three samples inserted at the playback time, a spike of the cursor series
    data = s.plots.error.handle.data
    assert len(data[0]) == len(t) + 3 and len(data) == 5
    (k,) = np.flatnonzero(data[-1] > 1.0)
    assert data[0][k - 1] == data[0][k] == data[0][k + 1] and t[0] <= data[0][k] <= t[-1]
    assert np.all(np.delete(data[-1], k) < 0.0) and np.all(np.diff(data[0]) >= 0.0)
    # flown path: one segment per drawn sample pair, coloured per segment
    assert s.scene.path.points.shape[1:] == (2, 3)
    assert s.scene.path.colors.shape == s.scene.path.points.shape
    assert s.playback.time_slider.max == pytest.approx(ref.t_s[-1])


def test_burst_latest_wins(tab):
    _, s = tab
    slider = s.panel.controller["pd"].sliders[("kd_pos", 1)]
    n0 = s.worker.n_computed
    values = [round(5.0 + 0.1 * i, 2) for i in range(20)]
    for v in values:
        slider.value = v
    settle(s)
    ran = s.worker.n_computed - n0
    last = s.panel.scenario()
    assert last.gains.kd_pos[1] == values[-1]
    assert s.shown.scenario == last
    assert s.shown.metrics.mse_m2 == quadsim.simulate(last).metrics.mse_m2
    assert shown_mse_text(s) == fmt_mse(s.shown.metrics.mse_m2)
    assert ran < 20, f"{ran} simulations for a burst of 20 changes"


def test_a_diverged_run_is_drawn_up_to_the_divergence_with_the_last_good_as_ghost(app, tab):
    _, s = tab
    good = s.shown
    with s.panel.muted():
        for i in range(3):
            s.panel.controller["pd"].sliders[("kd_att", i)].value = 0.0
    s.request_run()
    settle(s)
    sc = s.panel.scenario()
    r = s.shown
    assert r.status == "diverged" and r.scenario == sc  # the drawn run is the controls' run
    assert r.metrics.mse_m2 == quadsim.simulate(sc).metrics.mse_m2
    assert "DIVERGED" in s.readout.content and "up to the divergence" in s.readout.content
    assert shown_mse_text(s) == fmt_mse(r.metrics.mse_m2)
    assert r.reason.split(":")[0] in s.readout.content  # "diverged at t = …"
    assert s.previous is good and s.scene.ghost.visible  # the last good run is the ghost
    assert s.scene.diverge_marker.visible and np.allclose(s.scene.diverge_marker.position, r.pos_m[-1])
    t = s.plots.error.series_data[0]
    assert t[-1] == pytest.approx(r.t_s[-1]) and t[-1] < 9.0  # plots end at the divergence
    assert http_ok(app)
    s.panel.controller.set_gains(quadsim.PDGains())
    settle(s)
    assert s.shown.status == "reached_goal" and "DIVERGED" not in s.readout.content
    assert not s.scene.diverge_marker.visible


def test_controls_without_a_valid_run_draw_no_run(app, tab):
    _, s = tab
    good = s.shown
    s.panel.trajectory.duration.value = float("nan")  # from Python: past the guard, into the panel's checks
    settle(s)
    assert s.error and "trajectory.duration_s" in s.error
    assert s.error_md.visible and "trajectory.duration_s" in s.error_md.content
    assert s.shown is None and "No run" in s.readout.content  # nothing claims to be these controls' run
    assert not s.scene.path.visible and s.scene.ghost.visible  # the last run only as the grey ghost
    assert len(s.plots.error.series_data[0]) == 2 and not np.any(s.plots.error.series_data[1])
    assert s.previous is good
    s.panel.trajectory.duration.value = 8.0
    settle(s)
    assert s.error is None and not s.error_md.visible and s.shown.scenario == s.panel.scenario()
    # circle helix with a negative radius
    s.panel.trajectory.dropdown.value = "Circular helix"
    settle(s)
    assert s.shown.scenario.trajectory == quadsim.CircleHelix()
    s.panel.trajectory.input("radius_m", "circle").value = -1.0
    settle(s)
    assert "trajectory.radius_m" in s.error and s.shown is None
    s.panel.trajectory.input("radius_m", "circle").value = 1.0
    s.panel.trajectory.dropdown.value = "Diamond helix"
    settle(s)
    assert http_ok(app)


def test_app_limits_on_number_inputs(app, tab):
    _, s = tab
    p = s.panel
    # No browser min/max (the browser would clamp a typed value silently on blur): the limits are
    # the guard's, and scenario() checks them again.
    assert (p.trajectory.duration.min, p.trajectory.duration.max) == (None, None) and p.trajectory.start.min is None
    assert p.limits[widget_id(p.trajectory.duration)] == (0.5, 120.0)
    for h in (p.trajectory.input("radius_m", "circle"), p.trajectory.input("height_m", "circle"),
              p.trajectory.input("length_m", "diamond"), p.trajectory.input("corner_m", "diamond")):
        lo, hi = p.limits[widget_id(h)]
        assert hi == 20.0 and lo in (0.0, -20.0)
    assert p.limits[widget_id(p.trajectory.start)] == ((-50.0,) * 3, (50.0,) * 3)
    n_sim = s.worker.n_computed
    p.trajectory.duration.value = 1e6  # once took 8.3 GB and a 1.1 GB target line
    settle(s)
    assert s.error == "trajectory.duration_s: must be ≤ 120 s in the app, got 1e+06"
    assert s.error_md.visible and "trajectory.duration_s" in s.error_md.content
    assert s.shown is None and s.worker.n_computed == n_sim  # refused before simulating
    assert p.trajectory.duration.value == 1e6  # shown as typed, not clamped
    assert http_ok(app)
    p.trajectory.duration.value = 0.1
    settle(s)
    assert "trajectory.duration_s" in s.error and "≥ 0.5 s" in s.error
    p.trajectory.duration.value = 100.0  # large but allowed: the target line stays small
    settle(s)
    assert s.error is None and s.shown.scenario.trajectory.duration_s == 100.0
    pts = s.scene.target.points
    assert len(pts) + 1 <= 2001  # polyline vertices
    assert np.allclose(pts[-1, 1], s.shown.scenario.trajectory.end_m, atol=1e-6)
    p.trajectory.duration.value = 8.0
    p.trajectory.input("length_m").value = 25.0
    settle(s)
    assert "trajectory.length_m" in s.error and "±20 m" in s.error
    p.trajectory.input("length_m").value = 1.0
    p.trajectory.start_stop.value = "custom"
    p.trajectory.start.value = (0.0, 60.0, 0.0)
    settle(s)
    assert s.error.startswith("start_m[1]: must be within ±50 m in the app")
    # within the app's limits but beyond the divergence bound: said as such, not "diverged"
    p.trajectory.start.value = (20.0, 0.0, 0.0)
    settle(s)
    assert s.error.startswith("start_m:") and "20 m from the reference" in s.error and s.shown is None
    p.trajectory.start.value = (0.0, 0.0, 0.0)
    p.trajectory.start_stop.value = p.trajectory.start_stop.options[0]
    settle(s)
    assert s.error is None and s.shown.scenario == quadsim.Scenario()


def test_loaded_gains_beyond_slider_range_widen_the_slider(tab):
    client, s = tab
    p = s.panel
    text = "controller = 'pd'\n[pd]\nkp_att = [9000, 9000, 300]\n"
    client.upload(s.files.load_button, "stiff.toml", text.encode())
    wait_for(lambda: s.shown.scenario.gains.kp_att == (9000.0, 9000.0, 300.0))
    assert p.scenario().gains.kp_att == (9000.0, 9000.0, 300.0)
    pd = p.controller["pd"].sliders
    assert pd[("kp_att", 0)].max >= 9000.0 and pd[("kp_att", 1)].max >= 9000.0
    assert p.controller["pd"].sliders[("kp_att", 0)].value == 9000.0
    assert p.controller["pd"].sliders[("kp_att", 2)].max == 5000.0  # in range: unchanged
    # LQR weights outside the log range: the range is extended, the exact weight kept
    report = quadsim.LQRGains()
    g = quadsim.LQRGains(q_diag=(1e7,) + report.q_diag[1:], r_diag=(1e-9,) + report.r_diag[1:])
    p.load_gains(g)
    settle(s)
    assert s.shown.scenario.gains == g
    q0, r0 = p.controller["lqr"].handles("q_diag")[0], p.controller["lqr"].handles("r_diag")[0]
    assert q0.max >= 7.0 and q0.value == pytest.approx(7.0)
    assert r0.min <= -9.0 and r0.value == pytest.approx(-9.0)
    assert p.controller["lqr"].handles("q_diag")[1].max == 6.0  # in range: unchanged
    assert p.scenario().gains.q_diag[0] == 1e7  # a later read does not adopt a rounded slider value
    p.controller["pd"].preset.value = True  # "Reset to Table 1": Table 1, and no slider range changes
    settle(s)
    assert s.shown.scenario.gains == quadsim.PDGains()
    assert p.controller["pd"].sliders[("kp_att", 0)].max == 10000.0
    assert p.controller["pd"].sliders[("kp_att", 2)].max == 5000.0


def test_a_read_during_a_load_never_adopts_a_rounded_slider_value(tab):
    _, s = tab
    p = s.panel
    p.controller.dropdown.value = "LQR"
    settle(s)
    g = quadsim.LQRGains(q_diag=(1e7,) + quadsim.LQRGains().q_diag[1:])
    seen, readers = [], []

    def read_mid_load(_e):  # runs while set_gains writes slider 0: another callback thread reads
        t = threading.Thread(target=lambda: seen.append(p.controller.gains()))
        t.start()
        t.join(0.2)  # the panel lock makes the reader wait for the load to finish
        readers.append(t)

    p.controller["lqr"].handles("q_diag")[0].on_update(read_mid_load)
    p.load_gains(g)
    p.controller["lqr"].handles("q_diag")[0].remove_update_callback(read_mid_load)
    for t in readers:
        t.join(5.0)
    assert seen and all(x.q_diag[0] == 1e7 for x in seen), seen
    settle(s)
    assert s.shown.scenario.gains == g


def test_failed_session_build_closes_its_worker():
    from quadsim_app.session import Session

    class Broken:
        client_id = "broken-build"

        @property
        def gui(self):
            raise RuntimeError("no gui")

    with pytest.raises(RuntimeError, match="no gui"):
        Session(Broken(), playback=True)
    time.sleep(0.05)
    assert not [t for t in threading.enumerate() if t.name.endswith("broken-build") and t.is_alive()]


def test_start_stop_modes(tab):
    _, s = tab
    s.panel.trajectory.dropdown.value = "Circular helix"
    settle(s)
    assert s.shown.scenario.start == (1.0, 0.0, 0.0) and s.shown.scenario.stop == (1.0, 0.0, 0.5)
    s.panel.trajectory.start_stop.value = s.panel.trajectory.start_stop.options[1]  # the report's (0,0,0) -> (1,0,0)
    settle(s)
    assert s.shown.scenario.start == (0.0, 0.0, 0.0) and s.shown.scenario.stop == (1.0, 0.0, 0.0)
    assert s.shown.status == "timeout"  # report: PD circle, 600 iterations, 30 s
    assert np.allclose(s.scene.goal_marker.position, (1.0, 0.0, 0.0))


def test_lqr_weights_are_entered_as_weights(tab):
    _, s = tab
    p = s.panel
    p.controller.dropdown.value = "LQR"
    settle(s)
    assert p.controller["lqr"].folder.visible and not p.controller["pd"].folder.visible
    assert s.shown.scenario.gains == quadsim.LQRGains()  # report Table 2
    assert p.controller["lqr"].folder.label == "LQR weights: report (Table 2)"
    lqr = p.controller["lqr"]
    assert lqr.texts("q_diag")[0].value == "500" and lqr.texts("r_diag")[0].value == "1e-05"  # the weight itself
    p.controller["lqr"].preset.value = "tuned"
    settle(s)
    tuned = quadsim.LQRGains.preset("tuned")
    assert s.shown.scenario.gains == tuned and p.controller["lqr"].folder.label == "LQR weights: tuned"
    assert shown_mse_text(s) == fmt_mse(quadsim.simulate(s.shown.scenario).metrics.mse_m2)
    assert lqr.texts("q_diag")[0].value == "2000" and lqr.texts("r_diag")[1].value == "0.0001"
    # typing the weight: runs with exactly it, moves the log slider
    p.controller["lqr"].texts("q_diag")[0].value = "500"
    settle(s)
    assert s.shown.scenario.gains.q_diag[0] == 500.0
    assert p.controller["lqr"].handles("q_diag")[0].value == pytest.approx(math.log10(500))
    assert p.controller["lqr"].folder.label == "LQR weights: modified"
    p.controller["lqr"].texts("r_diag")[0].value = "2.5e-3"
    settle(s)
    assert s.shown.scenario.gains.r_diag[0] == 2.5e-3
    # dragging the log slider: 3 significant digits, shown in the box
    p.controller["lqr"].handles("q_diag")[0].value = 3.0
    settle(s)
    assert s.shown.scenario.gains.q_diag[0] == 1000.0 and p.controller["lqr"].texts("q_diag")[0].value == "1000"
    p.controller["lqr"].handles("r_diag")[0].value = -4.5
    settle(s)
    assert s.shown.scenario.gains.r_diag[0] == 3.16e-5 and p.controller["lqr"].texts("r_diag")[0].value == "3.16e-05"
    # a box holding no weight: refused with the field named, nothing reruns
    n = s.worker.n_submitted
    for bad in ("abc", "-1", "0", "inf", "1e"):
        p.controller["lqr"].texts("r_diag")[1].value = bad
        assert s.error is not None and s.error.startswith("R M1: rejected"), s.error
    assert s.worker.n_submitted == n and s.panel.scenario().gains.r_diag[1] == 1e-4
    p.controller["lqr"].preset.value = "report (Table 2)"
    settle(s)
    assert s.shown.scenario.gains == quadsim.LQRGains()
    p.controller.dropdown.value = "PD"
    settle(s)
    assert p.controller["pd"].folder.visible and not p.controller["lqr"].folder.visible


def test_switching_input_units_keeps_the_design(tab):
    _, s = tab
    p = s.panel
    p.controller.dropdown.value = "LQR"
    settle(s)
    veh = quadsim.Vehicle()
    before = s.shown.scenario.gains
    k_before = before.design(veh, 0.0).K
    p.controller["lqr"].handles("input_units")[0].value = "acceleration"
    settle(s)
    after = s.shown.scenario.gains
    assert after.input_units == "acceleration" and after.r_diag[0] == pytest.approx(before.r_diag[0] * veh.mass_kg**2)
    # the same design up to what the Riccati solver resolves for these weights (tests/numerics.py)
    tol = lqr_gain_tolerance(before, veh)
    assert np.abs(after.design(veh, 0.0).K - k_before).max() <= tol
    assert s.shown.metrics.mse_m2 == pytest.approx(quadsim.simulate(s.shown.scenario).metrics.mse_m2)
    p.controller["lqr"].handles("input_units")[0].value = "physical"
    settle(s)
    assert s.shown.scenario.gains == before  # switched back without an edit: exactly the weights from before
    assert p.controller["lqr"].folder.label == "LQR weights: report (Table 2)"



def test_gains_save_and_load(tab):
    client, s = tab
    sent = []
    s.client.send_file_download = lambda name, content, *a, **k: sent.append((name, content))
    s.panel.controller["pd"].sliders[("kp_att", 2)].value = 350.0
    settle(s)
    s.files.save_button.value = True  # a click
    (name, content), = sent
    assert name.endswith(".toml")
    assert gains_from_toml(content.decode()) == s.panel.controller.gains() == s.shown.scenario.gains
    tuned = quadsim.LQRGains.preset("tuned")
    client.upload(s.files.load_button, "tuned.toml", gains_to_toml(tuned).encode())
    wait_for(lambda: s.shown.scenario.gains == tuned)
    assert s.panel.controller.dropdown.value == "LQR" and s.panel.controller["lqr"].folder.visible
    client.upload(s.files.load_button, "bad.toml", b"controller = 'pd'\n[pd]\nkp_pos = [1, 2]\n")
    wait_for(lambda: s.error is not None and s.error_md.visible)
    assert "kp_pos" in s.error and "bad.toml" in s.error and s.error_md.visible
    assert s.shown.scenario.gains == tuned


def test_export_writes_files_without_a_browser(tab):
    _, s = tab
    sent = []
    s.client.send_file_download = lambda name, content, *a, **k: sent.append((name, content))
    res = s.files.export()
    assert res is not None
    names = {p.name for p in res.files}
    assert {"summary.json", "samples.csv", "gains.toml"} <= names
    assert any(n.endswith(".png") for n in names)  # plot PNGs
    assert "scene.png" not in names and any("3D view not captured" in w for w in res.warnings)
    summary = json.loads((res.folder / "summary.json").read_text())
    assert summary["mse_m2"] == s.shown.metrics.mse_m2
    assert (res.folder / "samples.csv").read_text().splitlines()[0].startswith("t,x,y,z,x_des,y_des,z_des")
    (name, content), = sent
    assert name.endswith(".zip") and content[:2] == b"PK"
    assert "3D view not captured" in s.files.export_md.content


def test_export_summary_is_strict_json_for_a_run_diverged_at_once(tmp_path):
    import dataclasses

    r = quadsim.simulate(quadsim.Scenario())
    nan = float("nan")  # what a run that diverges at its first sample has (no samples)
    r = dataclasses.replace(r, metrics=dataclasses.replace(r.metrics, mse_m2=nan, mse_axis_m2=(nan,) * 3,
                                                            final_error_m=20.0, status="diverged"))
    res = export_run(r, tmp_path / "x")

    def no_constants(name):
        raise AssertionError(f"non-standard JSON constant {name}")

    summary = json.loads((res.folder / "summary.json").read_text(), parse_constant=no_constants)
    assert summary["mse_m2"] is None and summary["mse_axis_m2"] == [None, None, None]
    assert summary["status"] == "diverged" and summary["final_error_m"] == 20.0


def test_two_tabs_are_independent_and_disconnect_frees_the_session(app, tab):
    _, s1 = tab
    c2 = HeadlessClient(app.port)
    s2 = None
    deadline = time.monotonic() + 30
    while s2 is None:
        assert time.monotonic() < deadline
        s2 = next((v for v in list(app.sessions.values()) if v is not s1), None)
        time.sleep(0.01)
    settle(s2)
    s2.panel.controller["pd"].sliders[("kp_pos", 2)].value = 25.0
    settle(s2)
    assert s2.shown.scenario.gains.kp_pos[2] == 25.0
    assert s1.panel.controller["pd"].sliders[("kp_pos", 2)].value == 18.5
    assert s1.shown.scenario.gains.kp_pos[2] == 18.5
    c2.close()
    deadline = time.monotonic() + 10
    while s2.client.client_id in app.sessions:
        assert time.monotonic() < deadline, "session not freed on disconnect"
        time.sleep(0.02)
    assert s2.closed and s2.worker.closed
    s2.playback.thread.join(2.0)
    assert not s2.playback.thread.is_alive()
    assert s1 in app.sessions.values() and not s1.closed


def test_playback_moves_the_vehicle(tab):
    _, s = tab
    p0 = np.array(s.scene.quad.position)
    time.sleep(0.4)
    assert not np.allclose(np.array(s.scene.quad.position), p0)
    s.playback.toggle()
    assert s.playback.play_button.label == "Play"
    p1 = np.array(s.scene.quad.position)
    time.sleep(0.2)
    assert np.allclose(np.array(s.scene.quad.position), p1)
    s.playback.toggle()
    s.playback.vehicle_scale.value = 2.0
    assert s.scene.body.scale == 2.0
    assert np.allclose(s.scene.rotors[0].position, s.scene.assets.hub_positions_m[0] * 2.0)


# ---- the command line ----------------------------------------------------------------------------


@pytest.mark.parametrize("args", [["--port", "abc"], ["--port", "70000"], ["--bogus"], ["--host", ""]])
def test_cli_bad_args_exit_2_with_one_line(args):
    r = subprocess.run([sys.executable, "-m", "quadsim_app", *args], capture_output=True, text=True, timeout=60,
                       cwd=REPO, env=app_env())
    assert r.returncode == 2
    assert len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert r.stderr.startswith("quadsim-app: error:")


def test_cli_serves_page_and_stops_on_ctrl_c(tmp_path):
    proc, url, t_served = start_app_process(tmp_path, timeout_s=60)
    try:
        assert re.fullmatch(r"http://127\.0\.0\.1:\d+", url), url  # loopback by default
        print(f"\nprocess start -> first HTTP 200: {t_served:.2f} s")
        proc.send_signal(signal.SIGINT)
        rest, _ = proc.communicate(timeout=30)
        assert proc.returncode == 0, rest
        assert "stopped" in rest and "Traceback" not in rest
    finally:
        if proc.poll() is None:
            proc.kill()


# ---- presets, resets, labels (the app tells the truth) ---------------------------------------------


def test_table1_is_always_table1_and_a_loaded_file_has_its_own_revert(tab):
    client, s = tab
    p = s.panel
    assert p.controller["pd"].folder.label == "PD gains: report Table 1" and not p.controller["pd"].revert.visible
    kd_z = p.controller["pd"].sliders[("kd_pos", 2)]
    ranges = {k: (h.min, h.max) for k, h in p.controller["pd"].sliders.items()}
    p.controller["pd"].sliders[("kp_pos", 0)].value = 8.0
    settle(s)
    assert p.controller["pd"].folder.label == "PD gains: modified"
    mine = quadsim.PDGains(kp_pos=(7.0, 9.0, 18.5), kd_pos=(6.9, 7.0, 33.0))
    client.upload(s.files.load_button, "mine.toml", gains_to_toml(mine).encode())
    wait_for(lambda: s.shown is not None and s.shown.scenario.gains == mine)
    assert p.controller["pd"].folder.label == "PD gains: loaded mine.toml" and p.controller["pd"].revert.visible
    assert "Loaded PD gains from mine.toml" in s.files.file_md.content and s.files.file_md.visible
    p.controller["pd"].preset.value = True  # "Reset to Table 1" after a load: Table 1, not the file
    settle(s)
    assert s.shown.scenario.gains == quadsim.PDGains() and p.controller["pd"].folder.label == "PD gains: report Table 1"
    sliders = p.controller["pd"].sliders
    assert {k: (h.min, h.max) for k, h in sliders.items()} == ranges  # no range changed (Kd z stays 40)
    assert kd_z.max == 40.0
    p.controller["pd"].revert.value = True
    settle(s)
    assert s.shown.scenario.gains == mine and p.controller["pd"].folder.label == "PD gains: loaded mine.toml"


def test_link_roll_and_pitch(tab):
    _, s = tab
    p = s.panel
    assert p.controller["pd"].links[0][0].value
    p.controller["pd"].sliders[("kp_att", 0)].value = 1500.0
    settle(s)
    assert s.shown.scenario.gains.kp_att[:2] == (1500.0, 1500.0)
    p.controller["pd"].sliders[("kd_att", 1)].value = 90.0
    settle(s)
    assert s.shown.scenario.gains.kd_att[:2] == (90.0, 90.0)
    p.controller["pd"].links[0][0].value = False
    p.controller["pd"].sliders[("kp_att", 1)].value = 1200.0
    settle(s)
    assert s.shown.scenario.gains.kp_att[:2] == (1500.0, 1200.0)
    p.controller["pd"].links[0][0].value = True  # linking copies roll onto pitch
    settle(s)
    assert s.shown.scenario.gains.kp_att[:2] == (1500.0, 1500.0)


def test_slider_steps_are_about_one_two_hundredth_of_the_range(tab):
    _, s = tab
    ctl = s.panel.controller
    for h in (*ctl["pd"].sliders.values(), *ctl["lqr"].handles("q_diag"), *ctl["lqr"].handles("r_diag")):
        assert 1 / 250 <= h.step / (h.max - h.min) <= 1 / 150, (h.label, h.step, h.min, h.max)


# ---- saying why a run looks broken ----------------------------------------------------------------


def test_rotor_limit_warning_and_a_goal_off_the_trajectory_are_said(tab):
    _, s = tab
    p = s.panel
    assert "⚠" not in s.readout.content
    p.controller.dropdown.value = "LQR"  # the report's Table 2: a relay, rotors at a limit all the time
    settle(s)
    assert s.shown.metrics.rotor_limit_fraction > 0.9
    assert "Rotors at a limit in 100 % of the samples" in s.readout.content
    p.controller.dropdown.value = "PD"
    p.trajectory.dropdown.value = "Circular helix"
    p.trajectory.start_stop.value = p.trajectory.start_stop.options[1]  # the report's (0,0,0) -> (1,0,0) on the circle
    settle(s)
    assert s.shown.status == "timeout"
    assert "is not where the trajectory ends" in s.readout.content and "times out by construction" in s.readout.content
    p.trajectory.start_stop.value = p.trajectory.start_stop.options[0]
    settle(s)
    assert "⚠" not in s.readout.content


def test_the_ghost_is_drawn_only_for_the_same_trajectory(tab):
    _, s = tab
    diamond = s.shown
    s.panel.trajectory.dropdown.value = "Circular helix"
    settle(s)
    assert s.previous is diamond
    assert not s.scene.ghost.visible  # a diamond over a circle would mix unlike runs
    assert "previous (diamond helix, not drawn)" in s.readout.content
    s.panel.controller["pd"].sliders[("kp_pos", 0)].value = 7.0
    settle(s)
    assert s.previous.scenario.trajectory == quadsim.CircleHelix() and s.scene.ghost.visible
    assert "not drawn" not in s.readout.content
    s.panel.trajectory.input("radius_m", "circle").value = 1.5  # the same kind, another course
    settle(s)
    assert not s.scene.ghost.visible
    assert "previous (another circular helix: its parameters differ, not drawn)" in s.readout.content


def test_result_box_shows_rmse_max_error_and_effort(tab):
    _, s = tab
    m = s.shown.metrics
    text = s.readout.content
    assert f"RMSE **{m.rmse_m:.4g} m**" in text and f"max error **{m.max_error_m:.4g} m**" in text
    assert f"control effort **{m.control_effort_N2s:.3g} N²·s**" in text


def test_save_gains_is_a_one_click_download(tab):
    _, s = tab
    sent = []
    s.client.send_file_download = lambda name, content, **kw: sent.append((name, kw))
    s.files.save_button.value = True
    ((name, kw),) = sent
    assert name.endswith(".toml") and kw.get("save_immediately") is True


def test_camera_reset_frames_the_reference_and_a_run_that_flew_far_off(tab):
    from quadsim_app.scene_geometry import framing_points

    ref = quadsim.DiamondHelix().evaluate(np.linspace(0, 8, 100)).pos_m
    far = np.vstack([ref, [[9.0, -9.0, 9.0]], [[np.nan, 0.0, 0.0]]])
    pts = framing_points(ref, far)  # the whole finite path: a diverged run must not run off-screen
    assert np.isfinite(pts).all() and [9.0, -9.0, 9.0] in pts.tolist() and len(pts) == 2 * len(ref) + 1
    assert framing_points(ref, None).shape == ref.shape


# ---- files that reproduce ---------------------------------------------------------------------------


def test_exported_summary_reproduces_the_run_in_the_cli_and_the_app(app, tab, tmp_path):
    client, s = tab
    p = s.panel
    p.trajectory.dropdown.value = "Circular helix"
    p.trajectory.input("radius_m", "circle").value = 1.5
    p.trajectory.start_stop.value = "custom"
    p.trajectory.start.value = (1.2, 0.1, 0.0)
    p.trajectory.stop.value = (1.5, 0.0, 0.5)
    p.controller.set_gains(quadsim.LQRGains.preset("tuned"))
    settle(s)
    p.controller["lqr"].texts("q_diag")[2].value = "1234.5"
    settle(s)
    r = s.shown
    assert r.scenario.gains.q_diag[2] == 1234.5 and r.scenario.trajectory.radius_m == 1.5
    res = s.files.export()
    summary = res.folder / "summary.json"
    doc = json.loads(summary.read_text())
    assert doc["scenario"]["trajectory"] == {"name": "circle", **{k: getattr(r.scenario.trajectory, k) for k in (
        "radius_m", "height_m", "duration_s", "turns", "yaw_rad", "yaw_mode")}}
    assert doc["quadsim_version"] and doc["scenario"]["start_m"] == [1.2, 0.1, 0.0]
    # the library and the CLI fly exactly that run
    assert quadsim.files.load_scenario(summary) == r.scenario
    out = subprocess.run([sys.executable, "-m", "quadsim", "run", "--scenario", str(summary), "--json"],
                         capture_output=True, text=True, timeout=120, cwd=REPO, env=app_env())
    assert out.returncode == 0, out.stderr
    cli = json.loads(out.stdout)
    for key in ("mse_m2", "max_error_m", "iterations", "flight_time_s", "status", "control_effort_N2s"):
        assert cli[key] == doc[key], key
    # and so does the app: a fresh tab loads the summary
    before = set(app.sessions)
    fresh = HeadlessClient(app.port)
    try:
        s2 = new_session(app, before)
        fresh.upload(s2.files.load_button, "summary.json", summary.read_bytes())
        wait_for(lambda: s2.shown is not None and s2.shown.scenario == r.scenario, 30)
        settle(s2)
        assert s2.shown.metrics == r.metrics
        assert s2.panel.trajectory.start_stop.value == "custom"
        assert s2.panel.trajectory.input("radius_m", "circle").value == 1.5
        assert "Loaded the run" in s2.files.file_md.content
    finally:
        fresh.close()


def test_loading_a_file_lists_every_error(tab):
    client, s = tab
    good = s.shown
    text = "controller = 'pd'\n[pd]\nkp_pos = [1, -2]\nkd_pos = [1, 2, -3]\nkp_att = 'stiff'\nwobble = 1\n"
    client.upload(s.files.load_button, "bad.toml", text.encode())
    wait_for(lambda: s.error is not None)
    assert s.error.startswith("could not load bad.toml: 4 errors")
    for field in ("gains.pd.kp_pos", "gains.pd.kd_pos[2]", "gains.pd.kp_att", "gains.pd.wobble"):
        assert field in s.error, (field, s.error)
    assert s.error_md.content.count("•") == 4
    assert s.shown is good  # nothing loaded, nothing changed


def test_plot_legend_values_never_show_negative_zero():
    from quadsim_app.plots import _clean

    y = _clean(np.array([-1e-12, -0.004, 0.004, -0.006]), 2)
    assert not np.any(np.signbit(y[:3])) and y[3] == -0.01


def test_interleaved_changes_from_the_browser_end_on_the_controls_run(app):
    """Two sliders changed in quick alternation over the websocket: viser runs their callbacks on
    a thread pool, where they overlap; the run left on screen must be the one of the final values."""
    before = set(app.sessions)
    client = HeadlessClient(app.port, record=True)
    try:
        s = new_session(app, before)
        kp_x, kd_y = s.panel.controller["pd"].sliders[("kp_pos", 0)], s.panel.controller["pd"].sliders[("kd_pos", 1)]
        for i in range(60):
            client.set_value(widget_id(kp_x), 5.0 + 0.25 * (i % 20))
            client.set_value(widget_id(kd_y), 6.0 + 0.2 * (i % 15))
        client.set_value(widget_id(kp_x), 7.75)
        client.set_value(widget_id(kd_y), 8.2)
        wait_for(lambda: kp_x.value == 7.75 and kd_y.value == 8.2, 30)
        wait_for_run_of_the_controls(s, lambda c: (c.kp_pos[0], c.kd_pos[1]) == (7.75, 8.2))
    finally:
        client.close()


def test_hundreds_of_updates_from_several_threads_end_on_the_last_values(app):
    """Four threads, one slider each, 150 values each as fast as the socket takes them: viser
    applies a tab's updates in arrival order and runs the callbacks on a thread pool, where they
    overlap; every slider ends on its thread's last value and the run on screen is the one of
    those values (the session reads and submits under one lock)."""
    before = set(app.sessions)
    client = HeadlessClient(app.port, record=True)
    try:
        s = new_session(app, before)
        keys = [("kp_pos", 0), ("kp_pos", 1), ("kd_pos", 2), ("kp_att", 2)]
        sliders = [s.panel.controller["pd"].sliders[k] for k in keys]
        ids = [widget_id(h) for h in sliders]
        finals = [7.75, 8.45, 21.0, 310.0]  # none of them a value the senders send on the way
        lows = [h.min for h in sliders]
        send_lock = threading.Lock()  # one websocket: whole frames, in some order between threads

        def sender(k: int) -> None:
            span = min(sliders[k].max - lows[k], 10.0)
            for i in range(150):
                with send_lock:
                    client.set_value(ids[k], lows[k] + span * ((i * 37 + 11 * k) % 100) / 100.0)
            with send_lock:
                client.set_value(ids[k], finals[k])

        threads = [threading.Thread(target=sender, args=(k,)) for k in range(len(keys))]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        wait_for(lambda: [h.value for h in sliders] == finals, 30, "the last values")
        wait_for_run_of_the_controls(s, lambda c: [getattr(c, f)[i] for f, i in keys] == finals)
    finally:
        client.close()


def test_a_gain_typed_beyond_its_slider_widens_the_slider(app):
    before = set(app.sessions)
    c = HeadlessClient(app.port, record=True)
    try:
        s = new_session(app, before)
        kp_x = s.panel.controller["pd"].sliders[("kp_pos", 0)]
        c.set_value(widget_id(kp_x), 100.0)  # what the number box beside the slider sends for a typed 100
        wait_for(lambda: kp_x.value == 100.0 and kp_x.max == 100.0, 20)
        # flown as typed, never clamped (the rerun is submitted from viser's callback thread)
        wait_for(lambda: s.shown is not None and s.shown.scenario.gains.kp_pos[0] == 100.0, 20)
        c.set_value(widget_id(kp_x), 2e6)  # beyond the app's limit: refused, named
        wait_for(lambda: s.error is not None and "Kp x" in s.error, 20)
        assert kp_x.value == 100.0
    finally:
        c.close()


# ---- disturbances and robustness -------------------------------------------------------------------


def settle_mc(session, timeout: float = 60.0) -> None:
    settle(session)
    assert session.montecarlo.wait_idle(timeout), "the Monte-Carlo bundle job did not finish"


def test_disturbances_default_to_calm_and_feed_the_scenario(tab):
    _, s = tab
    w = s.panel.world
    assert s.shown.scenario.disturbance == quadsim.Disturbance() and s.shown.scenario.controller_vehicle is None
    assert w.folder.label == "Disturbances: calm"
    assert "deterministic" in s.montecarlo.summary.content and s.montecarlo.bundle is None  # calm: nothing to sample
    w.preset.value = "indoor"
    settle(s)
    assert s.shown.scenario.disturbance == quadsim.Disturbance.preset("indoor")
    assert w.folder.label == "Disturbances: indoor"
    w.turbulence.value = "light"
    settle(s)
    assert s.shown.scenario.disturbance.turbulence == quadsim.Turbulence("light")
    assert w.folder.label == "Disturbances: modified"
    w.mass_error.value = 10.0
    settle(s)
    sc = s.shown.scenario
    assert sc.controller_vehicle == quadsim.Vehicle() and sc.vehicle == quadsim.Vehicle().with_errors(mass_pct=10.0)
    assert "plant ≠ model" in w.folder.label
    w.latency.value = 2.5
    settle(s)
    assert s.error is not None and "disturbance.latency_ms" in s.error and s.shown is None


def test_monte_carlo_bundle_follows_the_nominal_result(tab):
    _, s = tab
    s.montecarlo.runs.value = 12
    s.panel.world.preset.value = "indoor"
    settle_mc(s)
    b = s.montecarlo.bundle
    assert b is not None and b.scenario == s.shown.scenario and len(b.results) == 12
    ref = quadsim.montecarlo(s.shown.scenario, runs=12)
    np.testing.assert_array_equal(b.mse_m2, ref.mse_m2)  # run i is simulate(sc, run_index=i)
    assert s.scene.bundle.visible and s.montecarlo.envelope.visible and s.montecarlo.histogram.visible
    summary = s.montecarlo.summary.content
    assert f"MSE mean **{np.mean(ref.mse_m2):.4g}**" in summary and "12 runs" in summary
    t, med, p5, p95 = b.envelope()
    assert np.all(p5 <= med) and np.all(med <= p95) and t[0] == 0.0
    # latest wins: after a change the bundle on screen is the new scenario's, never the old one's
    s.panel.controller["pd"].sliders[("kp_pos", 0)].value = 7.0
    settle_mc(s)
    assert s.montecarlo.bundle.scenario == s.shown.scenario and s.montecarlo.bundle.scenario.gains.kp_pos[0] == 7.0
    s.montecarlo.enabled.value = False
    settle_mc(s)
    assert not s.scene.bundle.visible and not s.montecarlo.summary.visible


def test_a_thousand_runs_with_progress_and_cancel(tab):
    _, s = tab
    s.panel.world.preset.value = "indoor"
    settle_mc(s)
    s.montecarlo.big_button.value = True
    assert s.montecarlo.big_progress.visible and s.montecarlo.big_cancel.visible
    s.montecarlo.big_cancel.value = True
    wait_for(lambda: s.montecarlo.big_job is None, 30)
    assert "cancelled" in s.montecarlo.big_md.content and not s.montecarlo.big_progress.visible
    s.montecarlo.big_button.value = True
    wait_for(lambda: s.montecarlo.big_job is None, 120)
    scenario, metrics = s.montecarlo.big_result.scenario, s.montecarlo.big_result.metrics
    assert scenario == s.shown.scenario and len(metrics) == 1000
    assert "1000 runs" in s.montecarlo.big_md.content and s.montecarlo.histogram.visible
    assert metrics[7] == quadsim.simulate(scenario, run_index=7).metrics


def test_a_step_that_has_not_settled_by_the_end_of_its_run_says_so_and_why():
    from quadsim.simulation.metrics import step_response
    from quadsim_app.plots import readout_markdown

    r = quadsim.simulate(quadsim.Scenario(trajectory=quadsim.Step.along("x", 1.0)))
    step = step_response(r)
    off = abs(r.pos_m[-1, 0] - r.scenario.trajectory.to_m[0])
    assert off > 0.02 * 1.0  # independent truth: the last sample is outside the 2 % band
    assert r.status == "reached_goal" and off < r.scenario.config.goal_pos_tol_m  # the goal test ended it
    text = readout_markdown(r, step=step)
    assert f"**not settled by the end of the run** (t = {r.t_s[-1]:.2f} s: it stopped on reaching the goal" in text
    assert "settling (2 %) **—" not in text
    settled = quadsim.simulate(quadsim.Scenario(trajectory=quadsim.Step.along("y", 1.0)))  # settles within its run
    s2 = step_response(settled)
    assert math.isfinite(s2["settling_time_s"])
    assert f"settling (2 %) **{s2['settling_time_s']:.3g} s**" in readout_markdown(settled, step=s2)
