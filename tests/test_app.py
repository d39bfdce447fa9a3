"""The tuning app in-process: a real viser server on 127.0.0.1 (free port) and a minimal Python
websocket client standing in for a browser tab (app.testing.HeadlessClient: it reports a camera,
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

import quadsim
from app.export import export_run
from app.panel import fmt_weight
from app.plots import MAX_POINTS, fmt_mse
from app.server import create_app
from app.testing import REPO, HeadlessClient, app_env, start_app_process
from quadsim.io import gains_from_toml, gains_to_toml


@pytest.fixture(scope="module")
def app(tmp_path_factory):
    a = create_app("127.0.0.1", 0, exports_dir=tmp_path_factory.mktemp("exports"), render_timeout_s=0.5,
                   ghost_settle_s=0.0)
    yield a
    a.stop()


@pytest.fixture
def tab(app):
    """A connected tab: (client, session) with its first result applied."""
    before = set(app.sessions)
    client = HeadlessClient(app.port)
    deadline = time.monotonic() + 30
    while not (set(app.sessions) - before):
        assert time.monotonic() < deadline, "session was not created"
        time.sleep(0.01)
    (cid,) = set(app.sessions) - before
    session = app.sessions[cid]
    assert session.runner.wait_idle(180)  # the first run may wait for a cold numba compile
    yield client, session
    client.close()


def settle(session, timeout: float = 20.0) -> None:
    assert session.runner.wait_idle(timeout), "runner did not become idle"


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
    assert s.panel.pd_folder.visible and not s.panel.lqr_folder.visible


def test_slider_change_updates_result_plots_and_ghost(tab):
    _, s = tab
    first = s.shown
    s.panel.pd_sliders[("kp_pos", 0)].value = 8.0
    settle(s)
    sc = s.panel.scenario()
    assert sc.controller.kp_pos == (8.0, 9.0, 18.5)
    ref = quadsim.simulate(sc)
    assert s.shown.scenario == sc
    assert shown_mse_text(s) == fmt_mse(ref.metrics.mse_m2)
    # previous run: ghost path and its MSE beside the new one
    assert s.previous is first
    assert f"previous **{fmt_mse(first.metrics.mse_m2)}**" in s.readout.content
    assert s.scene.ghost.visible and s.scene.path.visible
    # plots carry the new run (decimated)
    t, ex = s.plots.error.data[0], s.plots.error.data[1]
    assert len(t) <= MAX_POINTS + 1 and t[-1] == pytest.approx(ref.t_s[-1])
    k = np.searchsorted(ref.t_s, t[len(t) // 2])
    assert ex[len(t) // 2] == pytest.approx(ref.error_m[k, 0])
    lo, hi = ref.scenario.vehicle.rotor_thrust_limits_N
    assert s.plots.thrust.data[-1][0] == pytest.approx(hi) and s.plots.thrust.data[-2][0] == pytest.approx(lo)
    # flown path: one segment per drawn sample pair, coloured per segment
    assert s.scene.path.points.shape[1:] == (2, 3)
    assert s.scene.path.colors.shape == s.scene.path.points.shape
    assert s.time_slider.max == pytest.approx(ref.t_s[-1])


def test_burst_latest_wins(tab):
    _, s = tab
    slider = s.panel.pd_sliders[("kd_pos", 1)]
    n0 = s.runner.n_simulated
    values = [round(5.0 + 0.1 * i, 2) for i in range(20)]
    for v in values:
        slider.value = v
    settle(s)
    ran = s.runner.n_simulated - n0
    last = s.panel.scenario()
    assert last.controller.kd_pos[1] == values[-1]
    assert s.shown.scenario == last
    assert s.shown.metrics.mse_m2 == quadsim.simulate(last).metrics.mse_m2
    assert shown_mse_text(s) == fmt_mse(s.shown.metrics.mse_m2)
    assert ran < 20, f"{ran} simulations for a burst of 20 changes"


def test_diverging_gains_show_reason_and_keep_last_good(app, tab):
    _, s = tab
    good = s.shown
    with s.panel.muted():
        for i in range(3):
            s.panel.pd_sliders[("kd_att", i)].value = 0.0
    s.request_run()
    settle(s)
    assert s.latest.status == "diverged"
    assert "diverged" in s.readout.content and "diverged at t =" in s.readout.content
    assert s.shown is good  # the last good result stays on screen
    assert shown_mse_text(s) == fmt_mse(good.metrics.mse_m2)
    assert http_ok(app)
    s.panel.set_gains(quadsim.PDGains())
    settle(s)
    assert s.shown.status == "reached_goal" and "DIVERGED" not in s.readout.content


def test_bad_values_show_error_and_keep_last_good(app, tab):
    _, s = tab
    good = s.shown
    s.panel.duration.value = float("nan")
    settle(s)
    assert s.error and "trajectory.duration_s" in s.error
    assert s.error_md.visible and "trajectory.duration_s" in s.error_md.content
    assert s.shown is good
    s.panel.duration.value = 8.0
    settle(s)
    assert s.error is None and not s.error_md.visible
    # circle helix with a negative radius
    s.panel.trajectory.value = "Circle helix"
    settle(s)
    assert s.shown.scenario.trajectory == quadsim.CircleHelix()
    circle = s.shown
    s.panel.radius.value = -1.0
    settle(s)
    assert "trajectory.radius_m" in s.error and s.shown is circle
    s.panel.radius.value = 1.0
    s.panel.trajectory.value = "Diamond helix"
    settle(s)
    assert http_ok(app)


def test_app_limits_on_number_inputs(app, tab):
    _, s = tab
    p = s.panel
    assert (p.duration.min, p.duration.max) == (0.5, 120.0)
    for h in (p.radius, p.height, p.length, p.corner):
        assert h.max == 20.0 and h.min in (0.0, -20.0)
    assert tuple(p.start.min) == (-50.0,) * 3 and tuple(p.stop.max) == (50.0,) * 3
    good = s.shown
    n_sim = s.runner.n_simulated
    p.duration.value = 1e6  # once took 8.3 GB and a 1.1 GB target line
    settle(s)
    assert s.error == "trajectory.duration_s: must be ≤ 120 s in the app, got 1e+06"
    assert s.error_md.visible and "trajectory.duration_s" in s.error_md.content
    assert s.shown is good and s.runner.n_simulated == n_sim  # refused before simulating
    assert p.duration.value == 1e6  # shown as typed, not clamped
    assert http_ok(app)
    p.duration.value = 0.1
    settle(s)
    assert "trajectory.duration_s" in s.error and "≥ 0.5 s" in s.error
    p.duration.value = 100.0  # large but allowed: the target line stays small
    settle(s)
    assert s.error is None and s.shown.scenario.trajectory.duration_s == 100.0
    pts = s.scene.target.points
    assert len(pts) + 1 <= 2001  # polyline vertices
    assert np.allclose(pts[-1, 1], s.shown.scenario.trajectory.end_m, atol=1e-6)
    p.duration.value = 8.0
    p.length.value = 25.0
    settle(s)
    assert "trajectory.length_m" in s.error and "±20 m" in s.error
    p.length.value = 1.0
    p.start_stop.value = "custom"
    p.start.value = (0.0, 60.0, 0.0)
    settle(s)
    assert s.error.startswith("start_m[1]: must be within ±50 m in the app")
    p.start.value = (0.0, 0.0, 0.0)
    p.start_stop.value = p.start_stop.options[0]
    settle(s)
    assert s.error is None and s.shown.scenario == quadsim.Scenario()


def test_loaded_gains_beyond_slider_range_widen_the_slider(tab):
    client, s = tab
    p = s.panel
    text = "controller = 'pd'\n[pd]\nkp_att = [9000, 9000, 300]\n"
    client.upload(s.load_button, "stiff.toml", text.encode())
    wait_for(lambda: s.shown.scenario.controller.kp_att == (9000.0, 9000.0, 300.0))
    assert p.scenario().controller.kp_att == (9000.0, 9000.0, 300.0)
    assert p.pd_sliders[("kp_att", 0)].max >= 9000.0 and p.pd_sliders[("kp_att", 1)].max >= 9000.0
    assert p.pd_sliders[("kp_att", 0)].value == 9000.0
    assert p.pd_sliders[("kp_att", 2)].max == 5000.0  # in range: unchanged
    # LQR weights outside the log range: the range is extended, the exact weight kept
    report = quadsim.LQRGains()
    g = quadsim.LQRGains(q_diag=(1e7,) + report.q_diag[1:], r_diag=(1e-9,) + report.r_diag[1:])
    p.load_gains(g)
    settle(s)
    assert s.shown.scenario.controller == g
    assert p.q_sliders[0].max >= 7.0 and p.q_sliders[0].value == pytest.approx(7.0)
    assert p.r_sliders[0].min <= -9.0 and p.r_sliders[0].value == pytest.approx(-9.0)
    assert p.q_sliders[1].max == 6.0  # in range: unchanged
    assert p.scenario().controller.q_diag[0] == 1e7  # a later read does not adopt a rounded slider value
    p.set_gains(quadsim.PDGains())
    settle(s)
    assert p.pd_sliders[("kp_att", 0)].max == 5000.0 and s.shown.scenario.controller == quadsim.PDGains()


def test_a_read_during_a_load_never_adopts_a_rounded_slider_value(tab):
    _, s = tab
    p = s.panel
    p.controller.value = "LQR"
    settle(s)
    g = quadsim.LQRGains(q_diag=(1e7,) + quadsim.LQRGains().q_diag[1:])
    seen, readers = [], []

    def read_mid_load(_e):  # runs while set_gains writes slider 0: another callback thread reads
        t = threading.Thread(target=lambda: seen.append(p.gains()))
        t.start()
        t.join(0.2)  # the panel lock makes the reader wait for the load to finish
        readers.append(t)

    p.q_sliders[0].on_update(read_mid_load)
    p.load_gains(g)
    p.q_sliders[0].remove_update_callback(read_mid_load)
    for t in readers:
        t.join(5.0)
    assert seen and all(x.q_diag[0] == 1e7 for x in seen), seen
    settle(s)
    assert s.shown.scenario.controller == g


def test_failed_session_build_closes_its_runner():
    from app.session import Session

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
    s.panel.trajectory.value = "Circle helix"
    settle(s)
    assert s.shown.scenario.start == (1.0, 0.0, 0.0) and s.shown.scenario.stop == (1.0, 0.0, 0.5)
    s.panel.start_stop.value = s.panel.start_stop.options[1]  # the report's (0,0,0) -> (1,0,0)
    settle(s)
    assert s.shown.scenario.start == (0.0, 0.0, 0.0) and s.shown.scenario.stop == (1.0, 0.0, 0.0)
    assert s.shown.status == "timeout"  # report: PD circle, 600 iterations, 30 s
    assert np.allclose(s.scene.goal_marker.position, (1.0, 0.0, 0.0))


def test_lqr_folder_presets_and_log_sliders(tab):
    _, s = tab
    p = s.panel
    p.controller.value = "LQR"
    settle(s)
    assert p.lqr_folder.visible and not p.pd_folder.visible
    assert s.shown.scenario.controller == quadsim.LQRGains()  # report Table 2
    p.lqr_preset.value = "tuned"
    settle(s)
    tuned = quadsim.LQRGains.preset("tuned")
    assert s.shown.scenario.controller == tuned
    assert shown_mse_text(s) == fmt_mse(quadsim.simulate(s.shown.scenario).metrics.mse_m2)
    assert p.q_sliders[0].label == f"Q x = {fmt_weight(tuned.q_diag[0])}"
    assert p.r_sliders[1].label == f"R M1 = {fmt_weight(tuned.r_diag[1])}"
    p.q_sliders[0].value = 3.0  # log10 slider -> weight 1000
    settle(s)
    assert s.shown.scenario.controller.q_diag[0] == 1000.0
    assert p.q_sliders[0].label == "Q x = 1000"
    p.r_sliders[0].value = -4.5  # -> 10^-4.5, kept to 3 significant digits
    settle(s)
    assert s.shown.scenario.controller.r_diag[0] == 3.16e-5
    assert p.r_sliders[0].label == "R F = 3.16e-5"
    p.lqr_preset.value = "reset"  # back to the last preset
    settle(s)
    assert s.shown.scenario.controller == tuned
    p.controller.value = "PD"
    settle(s)
    assert p.pd_folder.visible and not p.lqr_folder.visible


def wait_for(cond, timeout: float = 10.0) -> None:
    deadline = time.monotonic() + timeout
    while not cond():
        assert time.monotonic() < deadline, "condition not met in time"
        time.sleep(0.01)


def test_gains_save_and_load(tab):
    client, s = tab
    sent = []
    s.client.send_file_download = lambda name, content, *a, **k: sent.append((name, content))
    s.panel.pd_sliders[("kp_att", 2)].value = 350.0
    settle(s)
    s.save_button.value = True  # a click
    (name, content), = sent
    assert name.endswith(".toml")
    assert gains_from_toml(content.decode()) == s.panel.gains() == s.shown.scenario.controller
    tuned = quadsim.LQRGains.preset("tuned")
    client.upload(s.load_button, "tuned.toml", gains_to_toml(tuned).encode())
    wait_for(lambda: s.shown.scenario.controller == tuned)
    assert s.panel.controller.value == "LQR" and s.panel.lqr_folder.visible
    client.upload(s.load_button, "bad.toml", b"controller = 'pd'\n[pd]\nkp_pos = [1, 2]\n")
    wait_for(lambda: s.error is not None)
    assert "kp_pos" in s.error and "bad.toml" in s.error and s.error_md.visible
    assert s.shown.scenario.controller == tuned


def test_export_writes_files_without_a_browser(tab):
    _, s = tab
    sent = []
    s.client.send_file_download = lambda name, content, *a, **k: sent.append((name, content))
    res = s._export()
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
    assert "3D view not captured" in s.export_md.content


def test_export_summary_is_strict_json_for_a_run_diverged_at_once(tmp_path):
    r = quadsim.simulate(quadsim.Scenario(start_m=(20.0, 0.0, 0.0)))  # 20 m off the target: diverged at t = 0
    assert r.status == "diverged" and math.isnan(r.metrics.mse_m2)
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
    s2.panel.pd_sliders[("kp_pos", 2)].value = 25.0
    settle(s2)
    assert s2.shown.scenario.controller.kp_pos[2] == 25.0
    assert s1.panel.pd_sliders[("kp_pos", 2)].value == 18.5
    assert s1.shown.scenario.controller.kp_pos[2] == 18.5
    c2.close()
    deadline = time.monotonic() + 10
    while s2.client.client_id in app.sessions:
        assert time.monotonic() < deadline, "session not freed on disconnect"
        time.sleep(0.02)
    assert s2.closed and s2.runner.closed
    s2._player.join(2.0)
    assert not s2._player.is_alive()
    assert s1 in app.sessions.values() and not s1.closed


def test_playback_moves_the_vehicle(tab):
    _, s = tab
    p0 = np.array(s.scene.quad.position)
    time.sleep(0.4)
    assert not np.allclose(np.array(s.scene.quad.position), p0)
    s._toggle_play()
    assert s.play_button.label == "Play"
    p1 = np.array(s.scene.quad.position)
    time.sleep(0.2)
    assert np.allclose(np.array(s.scene.quad.position), p1)
    s._toggle_play()
    s.vehicle_scale.value = 2.0
    assert s.scene.body.scale == 2.0
    assert np.allclose(s.scene.rotors[0].position, s.scene.assets.hub_positions_m[0] * 2.0)


# ---- the command line ----------------------------------------------------------------------------


@pytest.mark.parametrize("args", [["--port", "abc"], ["--port", "70000"], ["--bogus"], ["--host", ""]])
def test_cli_bad_args_exit_2_with_one_line(args):
    r = subprocess.run([sys.executable, "-m", "app", *args], capture_output=True, text=True, timeout=60,
                       cwd=REPO, env=app_env())
    assert r.returncode == 2
    assert len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert r.stderr.startswith("quadsim-app: error:")


def test_cli_serves_page_and_stops_on_ctrl_c(tmp_path):
    proc, url, t_served = start_app_process(tmp_path, timeout_s=30)
    try:
        assert re.fullmatch(r"http://127\.0\.0\.1:\d+", url), url  # loopback by default
        print(f"\nprocess start -> first HTTP 200: {t_served:.2f} s")
        proc.send_signal(signal.SIGINT)
        rest, _ = proc.communicate(timeout=15)
        assert proc.returncode == 0, rest
        assert "stopped" in rest and "Traceback" not in rest
    finally:
        if proc.poll() is None:
            proc.kill()
