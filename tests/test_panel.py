"""The panel's generated widgets: every registered controller and every trajectory, from their
metadata (app/panel.py and its folders app/controller.py, app/trajectory.py). A real viser server
on 127.0.0.1 (free port) with headless tabs (headless.HeadlessClient (tests/headless.py)), as in tests/test_app.py;
a few checks use a bare Panel on a server's gui (no session), to see its callbacks."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
import pytest
from apphelpers import new_session, settle
from headless import HeadlessClient

import quadsim
from quadsim.files import gains_file_from_toml, gains_to_toml
from quadsim.model.controllers import REGISTRY, ControllerSpec, PDGains, SE3Gains, gain_fields, register
from quadsim.model.controllers.registry import gain
from quadsim.model.trajectories import CircleHelix, DiamondHelix, FigureEight, Hover, MinimumSnap, Step
from quadsim_app.gain_widgets import controller_label
from quadsim_app.limits import POINT_MAX_M
from quadsim_app.panel import Panel
from quadsim_app.trajectory import OPTIONAL
from quadsim_app.viser_internals import widget_id


@pytest.fixture(scope="module")
def server():
    import viser

    s = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    yield s
    s.stop()


@pytest.fixture
def bare(server):
    """A Panel without a session: (panel, events), events a list of "change" / "shape"."""
    events: list[str] = []
    p = Panel(server.gui, on_change=lambda: events.append("change"), on_shape=lambda: events.append("shape"))
    return p, events


# ---- controllers -----------------------------------------------------------------------------------


def test_every_registered_controller_gets_widgets_and_flies(tab):
    _, s = tab
    p = s.panel
    assert p.controller.dropdown.options == tuple(controller_label(spec) for spec in REGISTRY.values())
    assert "SE(3)" in p.controller.dropdown.options
    for name, spec in REGISTRY.items():
        cw = p.controller.controllers[name]
        assert set(cw.inputs) == {f.name for f in gain_fields(spec.gains)}
        p.controller.dropdown.value = cw.label
        settle(s)
        assert cw.folder.visible and all(not c.folder.visible for n, c in p.controller.controllers.items() if n != name)
        if not spec.flies(quadsim.Vehicle()):  # a law for other vehicles: refused on the report's, saying why
            assert s.error is not None and s.error.startswith("vehicle: ") and spec.label in s.error
            continue
        sc = s.shown.scenario
        assert sc.gains == spec.preset() and p.controller.gains_of(name) == spec.preset()
        assert s.shown.metrics.mse_m2 == quadsim.simulate(sc).metrics.mse_m2
    # SE(3) picked in the dropdown: the scenario flies its preset
    p.controller.dropdown.value = "SE(3)"
    settle(s)
    assert s.shown.scenario.gains == SE3Gains.preset("crazyflie")
    assert s.shown.status == "reached_goal"
    assert p.controller.controllers["se3"].folder.label == "SE(3) gains: crazyflie"


def test_a_generated_slider_moves_its_gains_field_and_links_work(tab):
    _, s = tab
    p = s.panel
    p.controller.dropdown.value = "SE(3)"
    cw = p.controller.controllers["se3"]
    sliders = cw.sliders
    assert sliders[("kv", 2)].label == "Kv z" and sliders[("kr", 0)].label == "Kr roll"
    sliders[("kv", 2)].value = 10.0
    settle(s)
    assert s.shown.scenario.gains.kv == (8.0, 8.0, 10.0)
    assert cw.folder.label == "SE(3) gains: modified"
    (link, pairs), = cw.links
    assert link.label == "Link roll & pitch" and link.value and {n for n, _, _ in pairs} == {"kr", "kw"}
    sliders[("kr", 1)].value = 500.0  # pitch moves roll too
    settle(s)
    assert s.shown.scenario.gains.kr == (500.0, 500.0, 100.0)
    cw.inputs["drag_compensation"].handles[0].value = False
    settle(s)
    assert s.shown.scenario.gains.drag_compensation is False
    # typed beyond the slider's range: the slider widens, the gain flies as typed
    sliders[("kx", 0)].value = 75.0
    settle(s)
    assert sliders[("kx", 0)].max == 100.0 and s.shown.scenario.gains.kx[0] == 75.0
    cw.preset.value = True  # "Reset to crazyflie"
    settle(s)
    assert s.shown.scenario.gains == SE3Gains.preset() and cw.folder.label == "SE(3) gains: crazyflie"


def test_every_generated_slider_steps_by_about_one_two_hundredth_and_has_app_limits(tab):
    _, s = tab
    p = s.panel
    for cw in p.controller.controllers.values():
        for gi in cw.inputs.values():
            for h in gi.handles:
                if gi.kind in ("vector", "scalar", "log"):
                    assert 1 / 250 <= h.step / (h.max - h.min) <= 1 / 150, (h.label, h.step, h.min, h.max)
                    assert widget_id(h) in p.limits
    for name, inputs in p.trajectory.inputs.items():
        for key, h in inputs.items():
            if type(h).__name__ in ("GuiNumberHandle", "GuiVector3Handle"):
                assert widget_id(h) in p.limits, (name, key)
                assert (h.min is None or h.min == (None,) * 3) and (h.max is None or h.max == (None,) * 3)


def test_gains_of_holds_each_controllers_gains(tab):
    _, s = tab
    p = s.panel
    tuned = quadsim.LQRGains.preset("tuned")
    p.controller.set_gains(tuned)
    settle(s)
    p.controller.dropdown.value = "PD"
    settle(s)
    assert p.controller.gains_of("lqr") == tuned and p.controller.gains_of("pd") == PDGains()
    assert p.controller.gains_of("se3") == SE3Gains.preset()
    with pytest.raises(ValueError, match="controller"):
        p.controller.gains_of("nope")


@dataclass(frozen=True)
class FakeGains(PDGains):
    """A controller registered by a test: PD's law (its ctrl_id and packed) plus a switch."""

    boost: bool = gain(False, unit="", help="a switch of the fake controller")

    name = "fake"

    @classmethod
    def preset(cls, name: str = "soft"):
        return cls() if name == "soft" else cls(kp_pos=(12.0, 12.0, 20.0), kd_pos=(8.0, 8.0, 22.0))


def test_a_newly_registered_controller_gets_widgets_without_a_panel_change(app):
    register(ControllerSpec("fake", "Fake PD", FakeGains, ("soft", "stiff"), link=(("kd_pos", (0, 1)),)))
    client = None
    try:
        before = set(app.sessions)
        client = HeadlessClient(app.port)
        s = new_session(app, before)
        p = s.panel
        assert "Fake PD" in p.controller.dropdown.options
        cw = p.controller.controllers["fake"]
        assert cw.folder.label == "Fake PD gains: soft" and cw.preset.options == ("soft", "stiff")
        link = cw.links[0][0]
        assert link.label == "Link x & y" and cw.inputs["boost"].handles[0].label == "Boost"
        assert not link.value  # the default preset's Kd x and Kd y differ (6.9, 7): not linked
        p.controller.dropdown.value = "Fake PD"
        settle(s)
        assert s.shown.scenario.gains == FakeGains() and s.shown.status == "reached_goal"
        cw.preset.value = "stiff"
        settle(s)
        assert s.shown.scenario.gains == FakeGains.preset("stiff") and cw.folder.label == "Fake PD gains: stiff"
        link.value = True
        cw.sliders[("kd_pos", 0)].value = 9.0  # linked: y follows
        settle(s)
        assert s.shown.scenario.gains.kd_pos == (9.0, 9.0, 22.0)
        assert s.shown.metrics.mse_m2 == quadsim.simulate(s.shown.scenario).metrics.mse_m2
    finally:
        if "fake" in REGISTRY:
            REGISTRY.unregister("fake")
        if client is not None:
            client.close()


# ---- trajectories ----------------------------------------------------------------------------------


def test_trajectory_dropdown_lists_every_trajectory_by_title(tab):
    _, s = tab
    p = s.panel
    assert p.trajectory.dropdown.options == ("Diamond helix", "Circular helix", "Figure-8", "Minimum-snap", "Hover",
                                             "Step")
    assert p.trajectory.name == "diamond" and s.shown.scenario.trajectory == DiamondHelix()
    p.trajectory.dropdown.value = "Hover"
    settle(s)
    assert p.trajectory.name == "hover" and s.shown.scenario.trajectory == Hover()
    p.trajectory.input("position_m").value = (0.5, 0.0, 1.0)
    settle(s)
    assert s.shown.scenario.trajectory == Hover(position_m=(0.5, 0.0, 1.0))


def test_figure8_is_selectable_and_its_parameters_change_the_scenario(tab):
    _, s = tab
    p = s.panel
    p.trajectory.dropdown.value = "Figure-8"
    settle(s)
    assert s.shown.scenario.trajectory == FigureEight()
    assert p.trajectory.duration is None  # its duration is laps × period_s
    p.trajectory.input("laps").value = 2.0
    p.trajectory.input("size_m").value = 0.8
    settle(s)
    assert s.shown.scenario.trajectory == FigureEight(laps=2.0, size_m=0.8)
    assert s.shown.scenario.trajectory.duration_s == 12.0
    p.trajectory.input("period_s").value = 80.0  # 2 × 80 s: beyond the app's duration limit, named
    settle(s)
    assert s.error is not None and s.error.startswith("trajectory.duration_s (derived") and "≤ 120 s" in s.error
    assert s.shown is None
    p.trajectory.input("period_s").value = 6.0
    p.trajectory.input("yaw_mode").value = "velocity"
    settle(s)
    assert s.error is None and s.shown.scenario.trajectory == FigureEight(laps=2.0, size_m=0.8, yaw_mode="velocity")


def test_minsnap_is_selectable_and_its_parameters_change_the_scenario(tab):
    _, s = tab
    p = s.panel
    p.trajectory.dropdown.value = "Minimum-snap"
    settle(s)
    assert s.shown.scenario.trajectory == MinimumSnap()
    add, remove = p.trajectory.input("waypoints.add"), p.trajectory.input("waypoints.remove")
    assert p.trajectory._groups["minsnap"].visible and add.label == "Add waypoint" and remove.label == "Remove waypoint"
    speed, on = p.trajectory.input("speed_mps"), p.trajectory.input("speed_mps" + OPTIONAL)
    assert not on.value and not speed.visible
    on.value = True
    settle(s)
    assert speed.visible and s.shown.scenario.trajectory == MinimumSnap(speed_mps=speed.value)
    speed.value = 0.5
    settle(s)
    assert s.shown.scenario.trajectory.speed_mps == 0.5
    on.value = False
    p.trajectory.input("duration_s").value = 10.0
    p.trajectory.input("end_velocity_mps").value = (0.2, 0.0, 0.0)
    settle(s)
    assert s.shown.scenario.trajectory == MinimumSnap(duration_s=10.0, end_velocity_mps=(0.2, 0.0, 0.0))
    p.trajectory.dropdown.value = "Diamond helix"
    assert not p.trajectory._groups["minsnap"].visible  # the waypoint buttons go with it


def test_set_waypoints_reruns_with_the_new_minimum_snap(tab):
    _, s = tab
    p = s.panel
    assert p.trajectory.waypoints() == MinimumSnap().waypoints
    p.trajectory.dropdown.value = "Minimum-snap"
    settle(s)
    pts = ((0.0, 0.0, 0.0), (1.0, 1.0, 0.5), (2.0, 0.0, 1.0))
    n = s.worker.n_submitted
    p.trajectory.set_waypoints(pts)
    settle(s)
    assert s.worker.n_submitted == n + 1  # one rerun
    assert p.trajectory.waypoints() == pts and s.shown.scenario.trajectory == MinimumSnap(waypoints=pts)
    assert "2: (1, 1, 0.5)" in p.trajectory._points_md["minsnap"].content
    p.trajectory.set_waypoints(np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]), notify=False)
    assert s.worker.n_submitted == n + 1 and p.trajectory.waypoints() == ((0.0, 0.0, 0.0), (1.0, 0.0, 0.0))


@pytest.mark.parametrize("points, where", [
    ([(0.0, 0.0, 0.0)], "trajectory.waypoints: needs at least 2"),
    ([(0.0, 0.0, 0.0), (math.nan, 0.0, 0.0)], "trajectory.waypoints[1]: must be finite"),
    ([(0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (0.0, POINT_MAX_M + 10, 0.0)], "trajectory.waypoints[2]: must be within ±50"),
    ([(0.0, 0.0, 0.0), (1.0, 2.0)], "trajectory.waypoints[1]: expected 3 numbers"),
    ([(0.0, 0.0, 0.0), "abc"], "trajectory.waypoints[1]: expected 3 numbers"),
    (5, "trajectory.waypoints: expected a list"),
])
def test_bad_waypoints_are_refused_with_the_field_named(bare, points, where):
    p, events = bare
    before = p.trajectory.waypoints()
    with pytest.raises(ValueError) as exc:
        p.trajectory.set_waypoints(points)
    assert str(exc.value).startswith(where), str(exc.value)
    assert p.trajectory.waypoints() == before and events == []


def test_add_and_remove_waypoint_buttons_and_on_shape(bare):
    p, events = bare
    pts = MinimumSnap().waypoints
    p.trajectory.dropdown.value = "Minimum-snap"
    assert events == ["shape", "change"]
    events.clear()
    p.trajectory.input("waypoints.add").value = True  # a click
    last, prev = np.array(pts[-1]), np.array(pts[-2])
    expected = last + 0.5 * (last - prev) / np.linalg.norm(last - prev)
    assert len(p.trajectory.waypoints()) == 5 and np.allclose(p.trajectory.waypoints()[-1], expected)
    assert events == ["shape", "change"]
    assert p.scenario().trajectory.waypoints == p.trajectory.waypoints()
    events.clear()
    for _ in range(5):
        p.trajectory.input("waypoints.remove").value = True
    assert p.trajectory.waypoints() == pts[:2] and p.trajectory.input("waypoints.remove").disabled  # never below 2
    assert events.count("shape") == 3
    events.clear()
    p.trajectory.set_waypoints(pts, shape=False)  # e.g. a dragged handle: it already shows them
    assert events == ["change"]
    p.trajectory.input("duration_s").value = 9.0  # a parameter: no shape change
    assert events == ["change", "change"]
    # Add along +x when the last two points coincide
    p.trajectory.set_waypoints(((0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (1.0, 0.0, 0.0)), notify=False)
    p.trajectory.input("waypoints.add").value = True
    assert p.trajectory.waypoints()[-1] == (1.5, 0.0, 0.0)


def test_a_step_test_along_z_builds_step_along(tab):
    _, s = tab
    p = s.panel
    p.trajectory.dropdown.value = "Step"
    w = p.trajectory.inputs["step"]
    assert w["axis"].options == ("x", "y", "z", "yaw")
    w["axis"].value = "z"
    w["size"].value = 0.3
    settle(s)
    assert s.shown.scenario.trajectory == Step.along("z", 0.3)
    assert s.shown.scenario.trajectory.step_axis == ("z", pytest.approx(0.3))
    w["axis"].value = "yaw"
    w["size"].value = 0.5
    w["at"].value = (0.0, 0.0, 0.5)
    w["step_time_s"].value = 0.5
    w["duration_s"].value = 4.0
    settle(s)
    assert s.shown.scenario.trajectory == Step.along("yaw", 0.5, at=(0.0, 0.0, 0.5), step_time_s=0.5, duration_s=4.0)
    w["size"].value = 7.0  # beyond the app's ±2π for a yaw step
    settle(s)
    assert s.error.startswith("trajectory.size: must be within ±6.28319 rad") and s.shown is None
    w["axis"].value = "x"
    w["size"].value = 25.0
    settle(s)
    assert s.error.startswith("trajectory.size: must be within ±20 m")
    w["size"].value = 0.5
    w["step_time_s"].value = 6.0  # after the end: quadsim names it
    settle(s)
    assert "trajectory.step_time_s" in s.error
    w["step_time_s"].value = 1.0
    settle(s)
    assert s.error is None and s.shown.scenario.trajectory == Step.along("x", 0.5, at=(0.0, 0.0, 0.5), duration_s=4.0)


def test_the_guard_refuses_a_generated_input_beyond_its_app_limit(app):
    before = set(app.sessions)
    c = HeadlessClient(app.port, record=True)
    try:
        s = new_session(app, before)
        laps = s.panel.trajectory.input("laps", "figure8")
        assert s.panel.limits[widget_id(laps)] == (0.0, 100.0)
        c.set_value(widget_id(laps), 500.0)
        deadline = time.monotonic() + 20
        while not (s.error and "Laps" in s.error):
            assert time.monotonic() < deadline, s.error
            time.sleep(0.02)
        assert laps.value == 1.0 and "rejected" in s.error
        c.set_value(widget_id(laps), 3.0)  # within the limit: taken as typed
        deadline = time.monotonic() + 20
        while laps.value != 3.0:
            assert time.monotonic() < deadline
            time.sleep(0.02)
    finally:
        c.close()


# ---- loading ---------------------------------------------------------------------------------------


def test_a_gains_file_with_a_trajectory_table_shows_that_trajectory(tab):
    _, s = tab
    p = s.panel
    mine = SE3Gains(kx=(10.0, 10.0, 16.0))
    text = gains_to_toml(mine, trajectory=FigureEight(laps=2.0, height_m=1.5))
    gf = gains_file_from_toml(text)
    assert gf.trajectory == FigureEight(laps=2.0, height_m=1.5)
    p.load_gains(gf.gains, "fig8.toml", trajectory=gf.trajectory)
    settle(s)
    sc = s.shown.scenario
    assert sc.trajectory == FigureEight(laps=2.0, height_m=1.5) and sc.gains == mine
    assert p.trajectory.dropdown.value == "Figure-8" and p.controller.dropdown.value == "SE(3)"
    se3 = p.controller.controllers["se3"]
    assert se3.folder.label == "SE(3) gains: loaded fig8.toml" and se3.revert.visible
    # a trajectory the panel cannot show: refused, named, nothing changes
    for bad, words in ((Step(), "scenario.trajectory: the app shows one-axis step tests"),
                       (CircleHelix(radius_m=30.0), "scenario.trajectory.radius_m: must be ≤ 20 m")):
        with pytest.raises(ValueError) as exc:
            p.load_gains(PDGains(), "bad.toml", trajectory=bad)
        assert str(exc.value).startswith(words), str(exc.value)
    assert p.scenario() == sc and "pd" not in p.controller.loaded


@pytest.mark.parametrize("traj", [
    CircleHelix(radius_m=1.5, turns=2.0), DiamondHelix(corner_m=1.0, yaw_rad=0.3), FigureEight(laps=2.0),
    MinimumSnap(waypoints=((0.0, 0.0, 0.0), (1.0, 0.0, 0.5), (1.0, 1.0, 1.0)), speed_mps=0.8),
    Hover(position_m=(0.0, 1.0, 1.0)), Step.along("yaw", 0.5, at=(0.0, 0.0, 0.5)), Step.along("z", 0.3),
])
def test_load_scenario_shows_every_trajectory_type(bare, traj):
    p, events = bare
    sc = quadsim.Scenario(trajectory=traj, gains=SE3Gains.preset())
    p.load_scenario(sc, "run.json")
    assert p.scenario() == sc and events[-1] == "change" and events.count("change") == 1
    assert ("shape" in events) == (traj.name != "diamond")  # the diamond was already selected
    assert p.controller.preset_name("se3") == "crazyflie"
