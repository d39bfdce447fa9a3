"""3D scene of one tab: an adapter that owns its scene handles and updates them in place
(`handle.position = …`, `handle.points = …`); nodes are added once, in `__init__`.

Frames: world W is z-up (viser's up direction is +z). quadsim quaternions are (w, x, y, z), the
same order as viser's wxyz, so they pass through unchanged.

Vehicle: body mesh + four propeller frames at the hub positions of assets/quadrotor_layout.json,
each spinning about its own +z with the rotor speed (drawn slowed down: SPIN_VISUAL_SCALE) in the
layout's spin direction. The 12 cm vehicle is drawn enlarged (vehicle scale) so it is visible next
to a metre-sized trajectory.

Lab nodes, added and removed as they come: one transform-control handle per minimum-snap waypoint
(`show_waypoints`; translation only, numbered), the knot points of a drawn minimum-snap target
(`/knots`), and uniformly coloured paths of pinned and compared runs (`show_runs`, one group each).
"""

from __future__ import annotations

import functools
import importlib.resources
import json
import logging
import math
from dataclasses import dataclass
from importlib.abc import Traversable
from pathlib import Path

import numpy as np

import quadsim
from quadsim_app.scene_geometry import (
    LABEL_MERGE_M,
    PATH_STRIDE,
    TARGET_MAX_T_S,
    bbox_camera,
    error_colors,
    finite_path,
    grid_spacing,
    grid_text,
    hex_rgb,
    merge_labels,
    project,
    run_points,
    segments,
)

log = logging.getLogger(__name__)

SPIN_VISUAL_SCALE = 0.1  # propellers drawn at 1/10 of the rotor speed (the true ~1100 rpm strobes at 30 fps)
TARGET_DT_S = 0.02  # target line sampling, coarsened when that would exceed TARGET_MAX_POINTS
TARGET_MAX_POINTS = 2000
HANDLE_SCALE_PX = 70.0  # waypoint handles: a fixed on-screen size (drei PivotControls `fixed`: scale in pixels)
KNOT_COLOR = (20, 30, 120)
KNOT_SIZE_M = 0.045


@dataclass(frozen=True)
class Assets:
    """Mesh bytes and the layout (hub positions [m] (4, 3) in b, spin directions (4,))."""

    body_glb: bytes | None
    prop_glbs: tuple[bytes | None, ...]
    hub_positions_m: np.ndarray
    spin_directions: np.ndarray


def assets_dir() -> Traversable:
    """Where the meshes are: the package data of `quadsim_app.assets` (the repository's top-level assets/
    folder, installed by pyproject.toml's package-dir mapping), or, in a checkout that was never
    installed, the assets/ folder beside app/."""
    try:
        return importlib.resources.files("quadsim_app.assets")
    except ModuleNotFoundError:
        return Path(__file__).resolve().parents[1] / "assets"


@functools.lru_cache(maxsize=4)
def load_assets(folder: Traversable | Path | None = None) -> Assets:
    """GLB bytes (passed as bytes to add_glb: a trimesh round trip drops the vertex colours) from
    `folder` (default: `assets_dir()`). Falls back to primitive shapes (None meshes), with a warning
    in the log, when the meshes cannot be read."""
    where = folder if folder is not None else assets_dir()
    try:
        layout = json.loads((where / "quadrotor_layout.json").read_text(encoding="utf-8"))
        body = (where / layout["body_mesh"]).read_bytes()
        cache: dict[str, bytes] = {}
        props = []
        for name in layout["propeller_meshes"]:
            if name not in cache:
                cache[name] = (where / name).read_bytes()
            props.append(cache[name])
        return Assets(body, tuple(props), np.asarray(layout["hub_positions"], dtype=float),
                      np.asarray(layout["spin_directions"], dtype=float))
    except (OSError, KeyError, ValueError) as exc:
        log.warning("quadrotor assets not found in %s (%s): drawing a simple stand-in", where, exc)
        L = quadsim.Vehicle().arm_length_m
        hubs = np.array([[L, 0, 0.01], [0, L, 0.01], [-L, 0, 0.01], [0, -L, 0.01]])
        return Assets(None, (None,) * 4, hubs, np.array([-1.0, 1.0, -1.0, 1.0]))


class SceneView:
    """Scene handles of one client; `show_result` updates the paths, `set_pose` the vehicle."""

    def __init__(self, scene, *, assets: Assets | None = None, vehicle_scale: float = 4.0):
        self._scene = scene
        self.assets = assets or load_assets()
        self.vehicle_scale = float(vehicle_scale)
        self._rotor_angle = np.zeros(4)
        # Cheap lighting: no environment map (the default HDRI costs seconds under software WebGL),
        # the default directional lights without shadows, plus an ambient fill.
        scene.configure_environment_map(None)
        scene.configure_default_lights(True, cast_shadow=False)
        scene.add_light_ambient("/lights/ambient", intensity=1.2)
        cell, section = grid_spacing(6.0)
        self.grid = scene.add_grid("/ground", width=6.0, height=6.0, cell_size=cell, section_size=section,
                                   plane="xy", shadow_opacity=0.0)
        # The grid's scale, at the corner of the drawn content (on a bold line).
        self.grid_label = scene.add_label("/ground_scale", grid_text(cell, section), position=(-1.0, -1.0, 0.0))
        seg = segments(np.zeros((2, 3)))
        self.target = scene.add_line_segments("/target", seg, (40, 90, 220), thickness=3.0,
                                              thickness_units="screen")
        self.ghost = scene.add_line_segments("/ghost", seg, (190, 190, 190), thickness=2.0,
                                             thickness_units="screen", visible=False)
        self.bundle = scene.add_line_segments("/bundle", seg, (150, 170, 225), thickness=1.0,
                                              thickness_units="screen", visible=False)
        # Per-vertex colours from the start: three.js does not recompile a line material that
        # switches from a uniform colour to vertex colours (the path would stay white).
        self.path = scene.add_line_segments("/path", seg, np.full(seg.shape, 255, np.uint8), thickness=4.0,
                                            thickness_units="screen", visible=False)
        self.start_marker = scene.add_icosphere("/start", radius=0.035, color=(30, 170, 60))
        self.goal_marker = scene.add_icosphere("/goal", radius=0.035, color=(220, 40, 40))
        self.start_label = scene.add_label("/start/label", "start", position=(0.0, 0.0, 0.06))
        self.goal_label = scene.add_label("/goal/label", "goal", position=(0.0, 0.0, 0.06))
        # The reference at the playback time, and where a diverged run was stopped.
        self.ref_marker = scene.add_icosphere("/reference_now", radius=0.025, color=(40, 90, 220))
        self.diverge_marker = scene.add_icosphere("/diverged", radius=0.05, color=(200, 0, 0), visible=False)
        self.diverge_label = scene.add_label("/diverged/label", "diverged", position=(0.0, 0.0, 0.08))
        # Where a minimum-snap target passes its waypoints (its knots), on the drawn target line.
        self.knots = scene.add_point_cloud("/knots", np.zeros((1, 3), np.float32), KNOT_COLOR, point_size=KNOT_SIZE_M,
                                           point_shape="circle", point_shading="flat", precision="float32",
                                           visible=False)
        self.waypoint_handles: list = []  # transform controls, one per waypoint (show_waypoints)
        self.waypoint_labels: list = []  # their labels (numbers; merged into a coincident start/goal label)
        self.dragging: set[str] = set()  # names of the handles being dragged (their positions are the user's)
        self._run_nodes: dict[str, list] = {}  # group → [(key, rgb, line segments handle)] (show_runs)

        # Vehicle: /quad (pose) → body mesh, /quad/rotor_i (hub, spin) → propeller mesh.
        self.quad = scene.add_frame("/quad", show_axes=False)
        s = self.vehicle_scale
        if self.assets.body_glb is not None:
            self.body = scene.add_glb("/quad/body", self.assets.body_glb, scale=s)
        else:
            L = quadsim.Vehicle().arm_length_m
            self.body = scene.add_box("/quad/body", color=(60, 60, 60), dimensions=(2 * L, 0.012, 0.006),
                                      scale=s)
        self.rotors, self.props = [], []
        for i in range(4):
            rotor = scene.add_frame(f"/quad/rotor_{i + 1}", show_axes=False,
                                    position=self.assets.hub_positions_m[i] * s)
            glb = self.assets.prop_glbs[i]
            if glb is not None:
                prop = scene.add_glb(f"/quad/rotor_{i + 1}/prop", glb, scale=s)
            else:
                prop = scene.add_box(f"/quad/rotor_{i + 1}/prop", color=(200, 30, 30) if i == 0 else (30, 30, 30),
                                     dimensions=(0.044, 0.006, 0.002), scale=s)
            self.rotors.append(rotor)
            self.props.append(prop)

    # ---- results ---------------------------------------------------------------------------------

    def show_result(self, result: quadsim.Result, previous: quadsim.Result | None) -> None:
        """Target line, error-coloured flown path (a diverged run's up to the divergence, with a
        red marker there), ghost of `previous` (None: no ghost), start/goal markers."""
        sc = result.scenario
        t_end = max(sc.trajectory.duration_s, float(result.t_s[-1]) if len(result.t_s) else 0.0)
        t_end = min(t_end, TARGET_MAX_T_S) if math.isfinite(t_end) else TARGET_MAX_T_S
        n = min(TARGET_MAX_POINTS, max(2, math.ceil(t_end / TARGET_DT_S - 1e-9) + 1))
        t = np.linspace(0.0, t_end, n)
        self.target.points = segments(sc.trajectory.evaluate(t).pos_m)
        idx = np.unique(np.r_[np.arange(0, len(result.t_s), PATH_STRIDE), len(result.t_s) - 1])
        pos = result.pos_m[idx]
        err = np.linalg.norm(result.error_m[idx], axis=1)
        seg = segments(pos)
        col = error_colors(0.5 * (err[:-1] + err[1:]) if len(err) > 1 else err)
        self.path.points = seg
        self.path.colors = np.repeat(col[:, None, :], 2, axis=1)[: len(seg)]
        self.path.visible = True
        self._show_ghost(previous)
        diverged = result.status == "diverged" and len(pos) > 0 and bool(np.all(np.isfinite(pos[-1])))
        if diverged:  # the last recorded sample: the one that failed the check is not recorded
            self.diverge_marker.position = pos[-1]
            self.diverge_label.text = f"diverged, t = {result.metrics.flight_time_s:.2f} s"
        self.diverge_marker.visible = diverged
        self.ref_marker.visible = True
        self.start_marker.position = np.asarray(sc.start, dtype=float)
        self.goal_marker.position = np.asarray(sc.stop, dtype=float)
        self._show_knots(sc.trajectory)
        content = np.vstack([finite_path(pos, 1), self.target.points.reshape(-1, 3)])
        xy = np.abs(content[:, :2])
        size = min(max(2.0 * float(np.ceil(np.nanmax(xy) + 0.5)), 4.0), 40.0)
        self._show_grid(size, content)
        self.layout_labels()

    def _show_grid(self, size: float, content: np.ndarray) -> None:
        """The grid size_m across, its cells a 1-2-5 step for that size, and its scale label at
        the content's lower corner, on the nearest bold line outside it."""
        cell, section = grid_spacing(size)
        self.grid.width = self.grid.height = size
        if self.grid.cell_size != cell:
            self.grid.cell_size = cell
        if self.grid.section_size != section:
            self.grid.section_size = section
        lo = np.nanmin(content[:, :2], axis=0) if len(content) else np.zeros(2)
        corner = np.maximum(np.floor(lo / section) * section, -size / 2.0)
        self.grid_label.position = (float(corner[0]), float(corner[1]), 0.0)
        self.grid_label.text = grid_text(cell, section)

    def layout_labels(self) -> None:
        """One label per group of coincident markers (start, goal, the waypoints): its members'
        names joined ("start = goal", "start = waypoint 1"), drawn at the first; the others'
        labels hidden."""
        items = [("start", self.start_marker.position), ("goal", self.goal_marker.position)]
        items += [(f"{i + 1}", h.position) for i, h in enumerate(self.waypoint_handles)]
        nodes = [self.start_label, self.goal_label, *self.waypoint_labels]
        for text, members in merge_labels(items, max(LABEL_MERGE_M, 0.03 * float(self.grid.width))):
            if len(members) > 1:  # a number alone names a waypoint only on its own handle
                text = " = ".join(items[k][0] if k < 2 else f"waypoint {items[k][0]}" for k in members)
            for k in members:
                node = nodes[k]
                want_text, want_visible = (text, True) if k == members[0] else (node.text, False)
                if node.text != want_text:
                    node.text = want_text
                if node.visible != want_visible:
                    node.visible = want_visible

    def frame(self, camera, result: quadsim.Result, ghost: quadsim.Result | None = None) -> None:
        """Aim the tab's camera (its field of view, its canvas's aspect, at most 1: a docked panel
        may cover the rest) at the reference, the start/goal and the flown path of `result`."""
        aspect = camera.image_width / camera.image_height if camera.image_height > 0 else 1.0
        position, look_at = bbox_camera(run_points(result, ghost), float(camera.fov), aspect=min(aspect, 1.0))
        camera.up_direction = (0.0, 0.0, 1.0)
        camera.position = position
        camera.look_at = look_at

    @staticmethod
    def should_frame(camera, result: quadsim.Result, before: quadsim.Result | None) -> bool:
        """Whether drawing `result` (after `before`, the run drawn until now) re-aims the camera:
        the first run, another trajectory, or a diverged run whose path leaves the current view
        (a view the user chose otherwise stays)."""
        if before is None or before.scenario.trajectory.name != result.scenario.trajectory.name:
            return True
        if result.status != "diverged":
            return False
        aspect = camera.image_width / camera.image_height if camera.image_height > 0 else 1.0
        xy, depth = project(finite_path(result.pos_m), camera.position, camera.look_at, fov_rad=float(camera.fov),
                            aspect=aspect)
        return bool(np.any(depth <= 0.0) or np.any(np.abs(xy) > 1.0))

    def _show_knots(self, trajectory) -> None:
        """Mark the knots (the waypoints' times) on a minimum-snap target; hidden for others."""
        knot_t = getattr(trajectory, "knot_times_s", None)
        if knot_t is None or not len(knot_t):
            if self.knots.visible:
                self.knots.visible = False
            return
        pts = trajectory.evaluate(np.asarray(knot_t, dtype=float)).pos_m
        self.knots.points = np.asarray(pts, dtype=np.float32)
        self.knots.visible = True

    # ---- minimum-snap waypoint handles -------------------------------------------------------------

    def show_waypoints(self, points, on_event=None, *, force: bool = False) -> None:
        """One translation handle per waypoint at `points` ((k, 3) [m]; None or empty: none).
        The same count moves the handles in place (a handle being dragged keeps the user's
        position unless `force`: e.g. going back to the last valid points after a bad drag);
        another count rebuilds them, each calling on_event(TransformControlsEvent)."""
        pts = [] if points is None else [tuple(float(c) for c in p) for p in points]
        if len(pts) != len(self.waypoint_handles):
            for h in self.waypoint_handles:
                h.remove()
            self.waypoint_handles, self.waypoint_labels = [], []
            self.dragging.clear()
            for i, p in enumerate(pts):
                h = self._scene.add_transform_controls(f"/waypoints/wp_{i}", scale=HANDLE_SCALE_PX, fixed=True,
                                                       disable_rotations=True, depth_test=False, position=p)
                label = self._scene.add_label(f"/waypoints/wp_{i}/label", f"{i + 1}", position=(0.0, 0.0, 0.05))
                if on_event is not None:
                    h.on_update(on_event)
                self.waypoint_handles.append(h)
                self.waypoint_labels.append(label)
        else:
            for h, p in zip(self.waypoint_handles, pts, strict=True):
                if (force or h.name not in self.dragging) and not np.allclose(h.position, p, rtol=0.0, atol=1e-9):
                    h.position = p
        self.layout_labels()

    def waypoint_positions(self) -> tuple[tuple[float, float, float], ...]:
        """Where the handles are (the browser's last reported pose of each)."""
        return tuple(tuple(float(c) for c in h.position) for h in self.waypoint_handles)

    # ---- pinned and compared runs ---------------------------------------------------------------

    def show_runs(self, group: str, runs) -> None:
        """Draw runs as uniformly coloured paths under /<group>: runs = [(key, '#rrggbb', Result)];
        a group's nodes are rebuilt when its keys or colours change, else updated in place
        (empty: the group is removed)."""
        old = self._run_nodes.get(group, [])
        want = [(key, hex_rgb(color)) for key, color, _ in runs]
        if [(k, c) for k, c, _ in old] != want:
            for _, _, h in old:
                h.remove()
            old = []
            for i, (key, rgb) in enumerate(want):
                h = self._scene.add_line_segments(f"/{group}/run_{i}", segments(np.zeros((2, 3))), rgb,
                                                  thickness=2.5, thickness_units="screen", visible=False)
                old.append((key, rgb, h))
            self._run_nodes[group] = old
        for (_, _, h), (_, _, result) in zip(old, runs, strict=True):
            path = finite_path(result.pos_m)
            if len(path) >= 2:
                h.points = segments(path)
                h.visible = True
            elif h.visible:
                h.visible = False
        if not runs:
            self._run_nodes.pop(group, None)

    def _show_ghost(self, previous: quadsim.Result | None) -> None:
        if previous is not None and len(previous.t_s):
            self.ghost.points = segments(previous.pos_m[::PATH_STRIDE])
            self.ghost.visible = True
        else:
            self.ghost.visible = False

    def show_bundle(self, results) -> None:
        """The Monte-Carlo runs' paths as one faint line set (None or empty: hidden)."""
        if not results:
            self.bundle.visible = False
            return
        segs = [segments(r.pos_m[:: 2 * PATH_STRIDE]) for r in results if len(r.t_s) > 1]
        if not segs:
            self.bundle.visible = False
            return
        self.bundle.points = np.concatenate(segs)
        self.bundle.visible = True

    def show_no_run(self, last: quadsim.Result | None) -> None:
        """The controls describe no valid run: no coloured path; the last run only as the ghost."""
        self.path.visible = False
        self.diverge_marker.visible = False
        self.ref_marker.visible = False
        self.bundle.visible = False
        self.knots.visible = False
        self._show_ghost(last)

    def set_vehicle_scale(self, scale: float) -> None:
        s = float(scale)
        self.vehicle_scale = s
        self.body.scale = s
        for i in range(4):
            self.rotors[i].position = self.assets.hub_positions_m[i] * s
            self.props[i].scale = s

    # ---- playback --------------------------------------------------------------------------------

    def set_pose(self, result: quadsim.Result, t_s: float, *, spin_dt_s: float = 0.0) -> None:
        """Place the vehicle at time t_s of `result` (linear position, normalised-lerp attitude) and
        advance the propellers by spin_dt_s of simulated time."""
        n = len(result.t_s)
        if n == 0:
            return
        dt = result.scenario.config.sample_s
        x = min(max(t_s / dt, 0.0), n - 1.0)
        i = min(int(x), n - 1)
        j = min(i + 1, n - 1)
        a = x - i
        pos = (1.0 - a) * result.pos_m[i] + a * result.pos_m[j]
        q0, q1 = result.quat_wb[i], result.quat_wb[j]
        if np.dot(q0, q1) < 0.0:
            q1 = -q1
        q = (1.0 - a) * q0 + a * q1
        norm = np.linalg.norm(q)
        q = q / norm if norm > 0 and np.all(np.isfinite(q)) else np.array([1.0, 0.0, 0.0, 0.0])
        if np.all(np.isfinite(pos)):
            self.quad.position = pos
        self.quad.wxyz = q
        ref = (1.0 - a) * result.ref.pos_m[i] + a * result.ref.pos_m[j]
        if np.all(np.isfinite(ref)):
            self.ref_marker.position = ref
        if spin_dt_s:
            rpm = np.nan_to_num(result.rotor_speed_rpm[i])
            self._rotor_angle = (self._rotor_angle + self.assets.spin_directions * rpm * (2 * math.pi / 60.0)
                                 * spin_dt_s * SPIN_VISUAL_SCALE) % (2 * math.pi)
            for k in range(4):
                half = 0.5 * self._rotor_angle[k]
                self.rotors[k].wxyz = (math.cos(half), 0.0, 0.0, math.sin(half))
