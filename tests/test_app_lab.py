"""The lab parts of the app in-process: minimum-snap waypoint
handles in 3D, pinned runs and the controller comparison, the analysis section, step metrics, gains
files with the trajectory. A real viser server on 127.0.0.1 and headless.HeadlessClient (tests/headless.py) as the
tab; a handle drag is sent as the browser sends it (drag start, pose update, drag end over the
websocket), so viser's own dispatch runs our callbacks."""

from __future__ import annotations

import threading
import urllib.request

import numpy as np
import pytest
from apphelpers import new_session, settle, wait_for
from headless import HeadlessClient

import quadsim
from quadsim.files import gains_file_from_toml
from quadsim.model.controllers import REGISTRY, label_of
from quadsim.model.trajectories import MinimumSnap, Step
from quadsim.simulation.metrics import step_response
from quadsim.studies.compare import scenarios as compare_scenarios
from quadsim_app.viser_internals import message

MINSNAP = "Minimum-snap"







def http_ok(app) -> bool:
    with urllib.request.urlopen(app.url, timeout=10) as r:
        return r.status == 200


def to_minsnap(s):
    s.panel.trajectory.dropdown.value = MINSNAP
    settle(s)
    assert isinstance(s.shown.scenario.trajectory, MinimumSnap)


def drag(client, s, i: int, position) -> None:
    """What the browser sends for a drag of handle i to `position`: start, pose update, end."""
    name = s.scene.waypoint_handles[i].name
    owner = str(s.client.client_id)  # the client-scoped scene's owner id, echoed by the browser
    client.send(message("TransformControlsDragStartMessage", name=name, owner=owner))
    client.send(message("TransformControlsUpdateMessage", name=name, wxyz=(1.0, 0.0, 0.0, 0.0),
                                                         position=tuple(position), owner=owner))
    client.send(message("TransformControlsDragEndMessage", name=name, owner=owner))


def handle_positions(s):
    return [tuple(float(c) for c in h.position) for h in s.scene.waypoint_handles]


# ---- waypoints in 3D -------------------------------------------------------------------------------


def test_waypoint_handles_appear_for_minsnap_and_vanish_otherwise(tab):
    _, s = tab
    assert s.scene.waypoint_handles == [] and not s.scene.knots.visible  # the diamond has no waypoints
    to_minsnap(s)
    pts = s.panel.trajectory.waypoints()
    assert len(s.scene.waypoint_handles) == len(pts) == 4
    assert np.allclose(handle_positions(s), pts)
    traj = s.shown.scenario.trajectory
    assert s.scene.knots.visible
    np.testing.assert_allclose(s.scene.knots.points, traj.evaluate(traj.knot_times_s).pos_m, atol=1e-6)
    assert "minimum-snap" in s.readout.content  # trajectory.title, not "… helix"
    # the waypoint list grows: one more handle
    s.panel.trajectory.set_waypoints((*pts, (0.0, 0.0, 1.0)))
    settle(s)
    assert len(s.scene.waypoint_handles) == 5 and len(s.shown.scenario.trajectory.waypoints) == 5
    s.panel.trajectory.dropdown.value = "Circular helix"
    settle(s)
    assert s.scene.waypoint_handles == [] and not s.scene.knots.visible
    assert "circular helix" in s.readout.content


def test_a_drag_release_reruns_the_dragged_minimum_snap(app, tab):
    client, s = tab
    to_minsnap(s)
    old = s.panel.trajectory.waypoints()
    moved = (1.25, 0.75, 0.4)
    drag(client, s, 1, moved)
    expected = (old[0], moved, *old[2:])
    wait_for(lambda: s.worker.wait_idle(1) and s.shown is not None
             and s.shown.scenario.trajectory.waypoints == expected, what="the run through the dragged waypoint")
    assert s.panel.trajectory.waypoints() == expected and s.shown.scenario == s.panel.scenario()
    assert s.shown.scenario.trajectory == MinimumSnap(waypoints=expected)
    assert s.shown.metrics.mse_m2 == quadsim.simulate(s.shown.scenario).metrics.mse_m2
    assert np.allclose(handle_positions(s), expected)
    assert s.error is None and not s.error_md.visible
    assert s.scene.dragging == set()
    # the knots follow the rerun
    np.testing.assert_allclose(s.scene.knots.points[1], moved, atol=1e-6)  # the path passes its waypoint
    assert http_ok(app)


def test_a_bad_drag_is_refused_and_the_handles_go_back(app, tab):
    client, s = tab
    to_minsnap(s)
    good = s.shown
    old = s.panel.trajectory.waypoints()
    n_sub = s.worker.n_submitted
    drag(client, s, 1, old[0])  # waypoint 2 on top of waypoint 1: no minimum-snap path through them
    wait_for(lambda: s.error is not None and s.error_md.visible, what="the refusal")
    assert "waypoint drag refused" in s.error and "coincide" in s.error
    assert "coincide" in s.error_md.content
    wait_for(lambda: np.allclose(handle_positions(s), old), what="the handles back at the last valid points")
    settle(s)
    assert s.panel.trajectory.waypoints() == old
    assert s.shown is not None and s.shown.scenario == good.scenario  # the last valid run stays
    assert s.shown.metrics == good.metrics
    assert s.worker.n_submitted - n_sub <= 1  # at most the rerun of the restored points
    assert s.error is not None  # still named after that rerun
    assert http_ok(app)
    # beyond the app's limits: refused too, naming the waypoint
    drag(client, s, 2, (80.0, 0.0, 0.0))
    wait_for(lambda: s.error is not None and "trajectory.waypoints[2]" in s.error, what="the limit refusal")
    wait_for(lambda: np.allclose(handle_positions(s), old), what="the handles back again")
    assert s.panel.trajectory.waypoints() == old
    # a good drag afterwards flies and clears the error
    drag(client, s, 2, (0.0, 1.5, 1.0))
    wait_for(lambda: s.worker.wait_idle(1) and s.shown is not None
             and s.shown.scenario.trajectory.waypoints[2] == (0.0, 1.5, 1.0), what="the good drag's run")
    wait_for(lambda: s.error is None, what="the error to clear")


# ---- compare controllers ---------------------------------------------------------------------------


def test_compare_flies_every_controller_and_a_change_marks_it_stale(tab):
    _, s = tab
    sc = s.panel.scenario()
    plan = compare_scenarios(sc, gains={n: s.panel.controller.gains_of(n) for n in REGISTRY})
    seq = s.compare.fly_all()
    assert seq > 0
    assert s.compare.wait_idle(60)
    c = s.compare.comparison
    flies = [n for n, spec in REGISTRY.items() if spec.flies(s.shown.scenario.vehicle)]  # not the Mellinger
    assert c is not None and list(c.results) == flies == ["pd", "lqr", "se3"] and s.compare.fresh
    md = s.compare.md.content
    for name, scn in plan.items():
        r = c.results[name]
        assert r.scenario == scn
        ref = quadsim.simulate(scn)
        assert r.metrics.mse_m2 == ref.metrics.mse_m2
        assert f"{ref.metrics.mse_m2:.3e}" in md, (name, md)
        assert f">{label_of(name)}</td>" in md  # its row of the table
    assert c.results["pd"] is s.shown  # the drawn controller's run is the drawn run, not flown again
    # 3D: one coloured path per controller, distinct colours; the overlay plot: one series each
    nodes = s.scene._run_nodes["compare"]
    assert len(nodes) == 3 and all(h.visible for _, _, h in nodes)
    assert len({rgb for _, rgb, _ in nodes}) == 3
    assert s.compare.overlay.labels == ("PD", "LQR", "SE(3)")
    t, *ys = s.compare.overlay.series_data
    assert len(ys) == 3 and len(t) <= 401
    k = len(t) // 3
    pd = c.results["pd"]
    assert ys[0][k] == pytest.approx(1e3 * np.interp(t[k], pd.t_s, np.linalg.norm(pd.error_m, axis=1)), abs=0.006)
    data = s.compare.overlay.plot.handle.data  # the playback cursor is there too
    assert len(data) == 5 and len(data[0]) == len(t) + 3
    assert s.compare.overlay.plot.handle.cursor == {"sync": {"key": "quadsim-time"}}
    # switching the drawn controller describes the same comparison: it stays
    s.panel.controller.dropdown.value = s.panel.controller.dropdown.options[1]
    settle(s)
    assert s.shown.scenario == plan["lqr"] and s.compare.fresh
    s.panel.controller.dropdown.value = s.panel.controller.dropdown.options[0]
    settle(s)
    # a change of the controls: the comparison is marked stale, its paths and series removed
    s.panel.controller["pd"].sliders[("kp_pos", 0)].value = 8.0
    settle(s)
    assert s.compare.stale and not s.compare.fresh
    assert "Stale" in s.compare.md.content and s.scene._run_nodes.get("compare") is None
    assert s.compare.overlay.plot is None
    # back to the compared gains: still stale (another controller's gains could have changed meanwhile)
    s.panel.controller["pd"].sliders[("kp_pos", 0)].value = plan["pd"].gains.kp_pos[0]
    settle(s)
    assert s.compare.stale
    s.compare.clear()
    assert s.compare.comparison is None and not s.compare.md.visible
    # a change in a controller folder that is not drawn: "Fly all" flew those gains too, so stale
    s.compare.fly_all()
    assert s.compare.wait_idle(60) and s.compare.fresh
    lqr_ff = s.panel.controller.controllers["lqr"].inputs["feedforward"]
    lqr_ff.handles[0].value = not lqr_ff.read()
    settle(s)
    wait_for(lambda: s.compare.stale, 10, "the comparison to go stale")


def test_a_comparison_overtaken_by_a_change_is_not_shown(tab):
    _, s = tab
    release = threading.Event()
    fly = s.compare.fly

    def slow(job, plan, known):
        assert release.wait(30)
        return fly(job, plan, known)

    s.compare.fly = slow
    try:
        s.compare.fly_all()
        assert "Flying 3 controllers" in s.compare.md.content
        s.panel.controller["pd"].sliders[("kd_pos", 2)].value = 20.0  # while the controllers fly
        settle(s)
    finally:
        release.set()
    assert s.compare.wait_idle(60)
    assert s.compare.comparison is None and s.scene._run_nodes.get("compare") is None
    assert "changed while the controllers flew" in s.compare.md.content
    # latest wins: of two requests only the newer is shown
    s.compare.fly = fly
    first = s.compare.fly_all()
    second = s.compare.fly_all()
    assert second > first
    assert s.compare.wait_idle(60)
    assert s.compare.fresh and s.compare.comparison.results["pd"].scenario == s.shown.scenario


def test_pinned_runs_stay_drawn_with_their_label(tab):
    _, s = tab
    first = s.shown
    assert s.compare.pin_current()
    assert s.compare.pins[0][0] == "pin 1: PD report Table 1" and s.compare.pins[0][2] is first
    assert s.compare.overlay.labels == ("drawn run (PD)", "pin 1: PD report Table 1")
    s.panel.controller["pd"].sliders[("kp_pos", 1)].value = 12.0
    settle(s)
    assert s.compare.pins[0][2] is first  # kept across changes
    (node,) = s.scene._run_nodes["pins"]
    assert node[2].visible
    t, now, pinned = s.compare.overlay.series_data
    k = len(t) // 2
    assert now[k] == pytest.approx(1e3 * np.interp(t[k], s.shown.t_s, np.linalg.norm(s.shown.error_m, axis=1)),
                                   abs=0.006)
    assert pinned[k] == pytest.approx(1e3 * np.interp(t[k], first.t_s, np.linalg.norm(first.error_m, axis=1)),
                                      abs=0.006)
    assert "Pinned runs" in s.compare.md.content and f"{first.metrics.mse_m2:.3e}" in s.compare.md.content
    assert s.compare.pin_current()
    assert [p[0] for p in s.compare.pins] == ["pin 1: PD report Table 1", "pin 2: PD modified"]
    assert s.compare.pins[0][1] != s.compare.pins[1][1]  # distinct colours
    s.compare.clear()
    assert s.compare.pins == [] and s.scene._run_nodes.get("pins") is None and s.compare.overlay.plot is None


# ---- analysis and step metrics ------------------------------------------------------------------------


def test_analysis_follows_the_drawn_run(tab):
    _, s = tab
    assert s.analysis.worker.wait_idle(30)
    a = s.analysis._analysis
    assert a is not None and a.controller == "pd"
    assert a.loops["z"].wc_rps == pytest.approx(22.0, abs=0.05)
    assert "| z |" in s.analysis.table.content and "22.02" in s.analysis.table.content
    assert not s.analysis.warning.visible and s.analysis.folder.label == "Analysis"
    # LQR report gains: the margins warning is in the panel (and its folder heading)
    s.panel.controller.dropdown.value = s.panel.controller.dropdown.options[1]
    settle(s)
    assert s.analysis.worker.wait_idle(30)
    a = s.analysis._analysis
    assert a.controller == "lqr" and a.warnings
    assert s.analysis.warning.visible and "margins below 30° / 6 dB" in s.analysis.warning.content
    assert s.analysis.folder.label.startswith("Analysis: ⚠")
    # an analysis that raises ValueError: said in the panel
    analyze = s.analysis.worker.compute

    def refuse(_sc):
        raise ValueError("analysis: no linear analysis for this one")

    s.analysis.worker.compute = refuse
    try:
        s.panel.controller.dropdown.value = s.panel.controller.dropdown.options[0]
        settle(s)
        assert s.analysis.worker.wait_idle(30)
        assert "no linear analysis for this one" in s.analysis.warning.content
    finally:
        s.analysis.worker.compute = analyze
    assert s.latencies_s  # the run itself never waited for it


def test_analysis_is_reused_while_what_it_reads_is_unchanged(tab):
    """A trajectory edit changes nothing the linear analysis reads (quadsim.analysis.depends_on):
    the drawn analysis is the same object; a gain change computes a new one."""
    _, s = tab
    assert s.analysis.worker.wait_idle(30)
    first = s.analysis._analysis
    s.panel.trajectory.input("duration_s").value = 9.0
    settle(s)
    wait_for(lambda: s.shown.scenario.trajectory.duration_s == 9.0 and s.analysis.worker.wait_idle(1), 30)
    assert s.analysis._analysis is first
    s.panel.controller["pd"].sliders[("kp_pos", 2)].value = 25.0
    settle(s)
    wait_for(lambda: s.analysis._analysis is not first and s.analysis.worker.wait_idle(1), 30)
    assert s.analysis._analysis.loops["z"].wc_rps != first.loops["z"].wc_rps


def test_margins_over_random_plants_on_request(tab):
    """The Monte-Carlo companion: off by default; switched on, the drawn run's margins over
    MC_PLANTS plants appear, equal to the library's (the same seed)."""
    from quadsim.analysis import margins_under_errors
    from quadsim_app.analysis import MC_PLANTS

    _, s = tab
    assert s.analysis.worker.wait_idle(30) and not s.analysis.mc_table.visible
    s.analysis.mc_on.value = True
    wait_for(lambda: s.analysis.mc_table.visible, 30, "the Monte-Carlo margins")
    em = margins_under_errors(s.shown.scenario, n=MC_PLANTS)
    z = em.loops["z"]
    assert f"| z | {z['pm_deg_min']:.1f} | {z['pm_deg_p5']:.1f} |" in s.analysis.mc_table.content
    s.analysis.mc_on.value = False
    dropdown = s.panel.controller.dropdown
    dropdown.value = dropdown.options[2]  # SE(3): a new run, no Monte-Carlo margins
    settle(s)
    assert s.analysis.worker.wait_idle(30)
    wait_for(lambda: s.analysis._analysis is not None and s.analysis._analysis.controller == "se3", 30)
    assert not s.analysis.mc_table.visible


def test_a_step_test_shows_its_step_metrics(tab):
    _, s = tab
    s.panel.trajectory.dropdown.value = "Step"
    settle(s)
    r = s.shown
    assert isinstance(r.scenario.trajectory, Step)
    m = step_response(r)
    assert m is not None and m["axis"] == "z"
    assert f"step z +{m['size']:g} m: rise **{m['rise_time_s']:.3g} s**" in s.readout.content
    assert f"overshoot **{m['overshoot_pct']:.3g} %**" in s.readout.content
    s.panel.trajectory.dropdown.value = "Diamond helix"
    settle(s)
    assert "step z" not in s.readout.content


# ---- gains files with the trajectory ------------------------------------------------------------------


def test_saved_gains_carry_the_minimum_snap_trajectory_and_load_it(app, tab):
    client, s = tab
    name, text = s.files.gains_file()
    assert "[trajectory]" not in text  # the diamond is no data the gains were tuned on
    to_minsnap(s)
    s.panel.trajectory.set_waypoints(((0.0, 0.0, 0.0), (1.0, 1.0, 0.5), (2.0, 0.0, 1.0)))
    settle(s)
    sent = []
    s.client.send_file_download = lambda fname, content, **kw: sent.append((fname, content))
    s.files.save_button.value = True  # a click
    ((fname, content),) = sent
    text = content.decode()
    assert fname == name and "[trajectory]" in text and 'name = "minsnap"' in text
    gf = gains_file_from_toml(text)
    assert gf.gains == s.panel.controller.gains()
    assert gf.trajectory == s.panel.trajectory.trajectory() == s.shown.scenario.trajectory
    # the export's gains.toml is the same file
    res = s.files.export()
    assert gains_file_from_toml((res.folder / "gains.toml").read_text()) == gf
    # a fresh tab (diamond) loads the file: the minimum-snap path, its handles and the gains
    before = set(app.sessions)
    fresh = HeadlessClient(app.port)
    try:
        s2 = new_session(app, before)
        fresh.upload(s2.files.load_button, "lab.toml", content)
        wait_for(lambda: s2.worker.wait_idle(1) and s2.shown is not None
                 and s2.shown.scenario.trajectory == gf.trajectory, 30, "the loaded trajectory")
        assert s2.panel.trajectory.name == "minsnap" and len(s2.scene.waypoint_handles) == 3
        assert "and the minimum-snap trajectory" in s2.files.file_md.content
    finally:
        fresh.close()


def test_a_run_with_an_initial_state_is_refused_by_name(tab):
    """The app starts level and at rest: an exported run with an initial attitude or velocity is
    refused with the field named (never loaded without it)."""
    from quadsim import files

    client, s = tab
    before = s.shown.scenario
    sc = quadsim.Scenario(gains=quadsim.SE3Gains(), initial_euler_rad=(0.5, 0.0, 0.0))
    client.upload(s.files.load_button, "tilted.json", files.dumps_json(files.scenario_to_dict(sc)).encode())
    wait_for(lambda: s.error is not None and "scenario.initial_euler_rad" in s.error, 30)
    assert s.panel.scenario() == before
