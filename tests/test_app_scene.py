"""The 3D view through a real viser server (headless tabs): labels of coincident markers merged, the
grid's scale, the camera framing of step tests and diverged runs, scene.png's title and legend,
auto-tune's undo of the link checkbox, and a malformed websocket frame logged on one line."""

import io
import logging
import math
import time

import numpy as np
import pytest
from apphelpers import settle, wait_for

import quadsim
from quadsim_app.export import TITLE_PX, compose_scene, png_bytes, render_pose, scene_legend, scene_title
from quadsim_app.scene_geometry import grid_spacing, project, run_points


def select(s, name: str) -> None:
    """Select trajectory `name` in the tab's Trajectory folder and wait for its run."""
    tr = s.panel.trajectory
    tr.dropdown.value = next(label for label, n in tr._by_label.items() if n == name)
    settle(s)
    wait_for(lambda: s.shown is not None and s.shown.scenario.trajectory.name == name, 60, f"a {name} run")
    settle(s)


def in_view(camera, points) -> tuple[np.ndarray, np.ndarray]:
    """The points' view coordinates and depths through the tab's camera as the server set it."""
    aspect = camera.image_width / camera.image_height
    return project(points, camera.position, camera.look_at, fov_rad=float(camera.fov), aspect=aspect)


# ---- labels and grid ------------------------------------------------------------------------------


def test_a_figure8s_start_and_goal_share_one_label(tab):
    _, s = tab
    select(s, "figure8")
    sc = s.shown.scenario
    assert np.allclose(sc.start, sc.stop)  # the figure-8 ends where it starts
    v = s.scene
    shown = [(n.text, tuple(n.position)) for n in (v.start_label, v.goal_label) if n.visible]
    assert shown == [("start = goal", (0.0, 0.0, 0.06))]  # one label, above the start marker
    # another trajectory: two markers apart, two labels
    select(s, "diamond")
    assert v.start_label.visible and v.goal_label.visible
    assert (v.start_label.text, v.goal_label.text) == ("start", "goal")


def test_waypoint_numbers_do_not_print_over_the_start_and_goal_labels(tab):
    _, s = tab
    select(s, "minsnap")
    v, sc = s.scene, s.shown.scenario
    wps = s.panel.trajectory.waypoints()
    assert len(v.waypoint_labels) == len(wps) >= 3
    visible = [(n.text, np.asarray(p)) for n, p in
               [(v.start_label, sc.start), (v.goal_label, sc.stop),
                *zip(v.waypoint_labels, wps, strict=True)] if n.visible]
    # no two visible labels at one point, and every marker's name is in a visible label there
    for i, (_, p) in enumerate(visible):
        for _, q in visible[i + 1:]:
            assert np.linalg.norm(p - q) > 0.08
    names = {"start": sc.start, "goal": sc.stop, **{f"waypoint {k + 1}": w for k, w in enumerate(wps)}}
    for name, p in names.items():
        here = [t for t, q in visible if np.linalg.norm(np.asarray(p) - q) <= 0.08]
        assert len(here) == 1, (name, here)
        assert name in here[0] or (name.startswith("waypoint") and here[0] == name.split()[1]), (name, here)
    first = next(t for t, q in visible if np.linalg.norm(np.asarray(sc.start) - q) <= 0.08)
    if np.linalg.norm(np.asarray(wps[0]) - np.asarray(sc.start)) <= 0.08:
        assert first == "start = waypoint 1"


def test_the_grid_says_its_spacing(tab):
    _, s = tab
    for name in ("diamond", "step"):
        select(s, name)
        g = s.scene.grid
        assert g.width / g.cell_size <= 32 and g.section_size in (4 * g.cell_size, 5 * g.cell_size)
        assert (g.cell_size, g.section_size) == grid_spacing(g.width)
        text = s.scene.grid_label.text
        assert text == f"grid: {g.cell_size:g} m squares, bold lines every {g.section_size:g} m"
        # the label sits on a bold line, on the grid, at or beyond the content's lower corner
        x, y, z = s.scene.grid_label.position
        lo = run_points(s.shown)[:, :2].min(axis=0)
        assert z == 0.0 and x <= lo[0] + 1e-9 and y <= lo[1] + 1e-9
        assert abs(x) <= g.width / 2 and abs(y) <= g.width / 2
        assert math.isclose(x / g.section_size, round(x / g.section_size), abs_tol=1e-9) or abs(x) == g.width / 2


# ---- camera framing ---------------------------------------------------------------------------------


def _check_framed(s, *, min_span: float) -> np.ndarray:
    cam = s.client.camera
    pts = run_points(s.shown)
    xy, depth = in_view(cam, pts)
    assert np.all(depth > 0.05), "a point behind the camera"
    assert np.all(np.abs(xy) <= 1.0), f"points outside the view: max |x|, |y| = {np.abs(xy).max(axis=0)}"
    span = xy.max(axis=0) - xy.min(axis=0)  # of the view's width 2
    assert span.max() >= min_span, f"the content is a thumbnail: spans {span / 2} of the view"
    return xy


def test_a_step_test_is_framed_with_room_not_a_close_up_of_spheres(tab):
    _, s = tab
    s.client.camera.position = (30.0, 30.0, 30.0)  # a view far off: the new course re-aims it
    select(s, "step")
    _check_framed(s, min_span=0.3)
    cam = s.client.camera
    # the start/goal spheres (radius 0.035 m) cover a small part of the view height
    d = np.linalg.norm(np.asarray(s.shown.scenario.stop) - cam.position)
    assert 0.035 / (d * math.tan(cam.fov / 2)) < 0.06


def test_a_diverged_run_is_in_view(tab):
    _, s = tab
    select(s, "diamond")
    with s.panel.muted():
        for i in range(3):
            s.panel.controller["pd"].sliders[("kd_att", i)].value = 0.0
    s.request_run()
    settle(s)
    r = s.shown
    assert r.status == "diverged"
    path = r.pos_m[np.isfinite(r.pos_m).all(axis=1)]
    ref = r.scenario.trajectory.evaluate(np.linspace(0, r.scenario.trajectory.duration_s, 100)).pos_m
    assert np.linalg.norm(path - path[0], axis=1).max() > 2.0  # a path that runs away from the reference
    _check_framed(s, min_span=0.3)
    xy, _ = in_view(s.client.camera, ref)
    assert (xy.max(axis=0) - xy.min(axis=0)).max() > 0.1  # the reference is no speck


def test_render_pose_frames_the_run_at_the_renders_aspect():
    from viser import transforms as tf

    r = quadsim.simulate(quadsim.Scenario(trajectory=quadsim.Step.along("x", 1.0)))
    w, h = 1920, 1080 - TITLE_PX
    pose = render_pose(r, None, w, h)
    # viser's camera: OpenCV axes (x right, y down, z forward), vertical fov
    R = tf.SO3(np.asarray(pose["wxyz"])).as_matrix()
    pc = (run_points(r) - pose["position"]) @ R
    assert np.all(pc[:, 2] > 0)
    t = math.tan(pose["fov"] / 2)
    u, v = pc[:, 0] / (pc[:, 2] * t * w / h), pc[:, 1] / (pc[:, 2] * t)
    assert np.abs(u).max() <= 1.0 and np.abs(v).max() <= 1.0
    assert max(u.max() - u.min(), v.max() - v.min()) / 2 > 0.35  # no thumbnail of a 1 m step


# ---- scene.png ---------------------------------------------------------------------------------------


def test_scene_png_has_a_title_band_and_a_legend():
    from PIL import Image

    r = quadsim.simulate(quadsim.Scenario())
    title, legend = scene_title(r), scene_legend(r, r)
    assert title == f"PD · diamond helix · MSE {r.metrics.mse_m2:.4g} m²"
    assert [t for t, _ in legend][:3] == ["reference", "flown path: error 0 → ≥ 20 cm", "previous run"]
    render = np.zeros((1080 - TITLE_PX, 1920, 4), np.uint8)  # transparent: white once composited
    render[500:520, 900:1000] = (40, 90, 220, 255)
    img = compose_scene(render, title, legend)
    assert img.shape == (1080, 1920, 3)
    band = img[:TITLE_PX]
    dark = band.min(axis=2) < 100
    assert dark.sum() > 500 and dark[:, :20].sum() == 0  # text, from the left margin on
    assert np.array_equal(img[TITLE_PX + 500, 950], (40, 90, 220))  # the render under the band, unscaled
    box = img[TITLE_PX + 20:TITLE_PX + 300, 20:600]
    blue = (np.abs(box.astype(int) - (40, 90, 220)).sum(axis=2) < 30).sum()
    assert blue > 100  # the reference's swatch in the legend box
    assert Image.open(io.BytesIO(png_bytes(img))).size == (1920, 1080)


# ---- auto-tune's link checkbox --------------------------------------------------------------------


def test_undo_after_auto_tune_restores_the_link_checkbox(tab):
    _, s = tab
    c = s.panel.controller
    p = s.panel.trajectory
    p.dropdown.value = next(label for label, n in p._by_label.items() if n == "hover")
    p.input("duration_s").value = 2.0
    p.start_stop.value = "custom"
    p.start.value = (0.3, -0.2, 0.8)
    settle(s)
    before, links = c.gains(), c.links("pd")
    assert links == {"Link roll & pitch": True}
    t = s.tune
    t.budget.value = "200"
    t.start()
    wait_for(lambda: t.job is None, 600, "the tuning to finish")
    tuned = t.last.best_gains
    assert c.gains() == before  # the preview: the sliders take the result on "Take tuned gains" only
    t.take()
    wait_for(lambda: c.gains() == tuned)
    # the link on: the tuner keeps roll = pitch (and x = y), so the checkbox stays on
    assert all(getattr(tuned, f)[0] == getattr(tuned, f)[1] for f in ("kp_att", "kd_att")) and tuned != before
    assert c.links("pd") == {"Link roll & pitch": True}
    assert "is off" not in t.status.content
    t.undo()
    wait_for(lambda: c.gains() == before)
    assert c.links("pd") == links  # exactly what was there
    wait_for(lambda: s.shown.scenario.gains == before)


# ---- a malformed websocket frame -------------------------------------------------------------------


def test_a_malformed_websocket_frame_is_one_log_line(app, caplog):
    from headless import HeadlessClient

    client = HeadlessClient(app.port)
    try:
        time.sleep(0.5)
        with caplog.at_level(logging.WARNING, logger="websockets.server"):
            client.ws.send(b"\x93not msgpack")
            rec = wait_for(lambda: [r for r in caplog.records if r.name == "websockets.server"], 20, "the log line")
    finally:
        client.close()
    assert len(rec) == 1
    (r,) = rec
    assert r.exc_info is None and r.exc_text is None and r.levelno == logging.WARNING
    text = r.getMessage()
    assert "\n" not in text and text.startswith("malformed websocket frame from a tab (DecodeError")
    assert "Traceback" not in caplog.text


@pytest.mark.parametrize("exc", [ValueError("not ours")])
def test_other_connection_failures_keep_their_traceback(exc):
    from quadsim_app.viser_internals import _BadFrameFilter

    try:
        raise exc
    except ValueError:
        import sys

        info = sys.exc_info()
    r = logging.LogRecord("websockets.server", logging.ERROR, __file__, 1, "connection handler failed", (), info)
    assert _BadFrameFilter().filter(r) and r.exc_info is info and r.levelno == logging.ERROR
