"""The Trajectory folder of a tab: the trajectory dropdown, the selected trajectory's parameters
and the start / stop points, read into a trajectory (`trajectory()`) and (start, stop)
(`endpoints()`).

The widgets are generated from the library's metadata, so a new trajectory needs no edit here: a
dropdown of `quadsim.model.trajectories.TRAJECTORIES` (label: the title) and, for the selected one,
its `parameters()`: number inputs (float), vector inputs (vec3), dropdowns (choice), a "Set …"
checkbox and a number (optional). Minimum-snap waypoints (kind 'points') are data (`waypoints`,
`set_waypoints`, "Add waypoint" / "Remove waypoint"; the tab draws their 3D handles, told by
`shape_changed`). The step trajectory is a step test: axis, size, step time, duration and hover
point build `Step.along(...)`.

Ranges are checked by the server, never clamped by the browser: number and vector inputs carry no
browser min/max; their app limits are in `limits` (widget uuid → (lo, hi)) for the input guard
(app/guard.py), and `trajectory()` checks them again (a 1e6 s duration would take gigabytes to
simulate and draw).

Callbacks: changed() after every change (not while `mute` is active on the writing thread);
shape_changed() when the selected trajectory or the waypoint list changed, before the changed() of
the same change; rejected(field, text) when "Add waypoint" is refused. The re-entrant `lock` (the
panel's) is held while the widgets are read and written.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import threading
from collections.abc import Callable

from quadsim.model.trajectories import TRAJECTORIES, YAW_MODES, Step, parameters
from quadsim_app.guard import short
from quadsim_app.limits import (
    ANGLE_MAX_RAD,
    COUNT_MAX,
    DURATION_RANGE_S,
    POINT_MAX_M,
    SIZE_MAX_M,
    UNIT_MAX,
    check_limit,
)
from quadsim_app.plots import fmt_point
from quadsim_app.widgets import Mute, capitalised, number_input, show_number, vector_input

log = logging.getLogger(__name__)

START_STOP_OWN = "trajectory's own"
START_STOP_REPORT = "report: (0,0,0) → (1,0,0)"
START_STOP_CUSTOM = "custom"
START_STOP = (START_STOP_OWN, START_STOP_REPORT, START_STOP_CUSTOM)
REPORT_START, REPORT_STOP = (0.0, 0.0, 0.0), (1.0, 0.0, 0.0)

UNIT_STEP = {"m": 0.01, "s": 0.1, "m/s": 0.01, "rad": 0.01}  # number-input steps (others: 0.05)

DEFAULT_TRAJECTORY = "diamond"
WAYPOINTS_TRAJECTORY = "minsnap"  # the trajectory whose points `waypoints()` / `set_waypoints()` edit
WAYPOINT_GAP_M = 0.5  # "Add waypoint": this far beyond the last point
STEP_AXES = ("x", "y", "z", "yaw")
STEP_DEFAULT = Step.along("z", 0.5)  # the step test a tab starts with
OPTIONAL = ".set"  # inputs[trajectory][field + OPTIONAL]: the "Set …" checkbox of an optional parameter
PARAM_CHOICES = {"yaw_mode": YAW_MODES}  # options of 'choice' trajectory parameters without metadata choices
POINT_LIMITS = ((-POINT_MAX_M,) * 3, (POINT_MAX_M,) * 3)


def trajectory_label(cls) -> str:
    """The trajectory's dropdown entry: its title, capitalised ("Diamond helix", "Figure-8")."""
    return capitalised(getattr(cls, "title", "") or cls.name)


# ---- trajectory parameters ---------------------------------------------------------------------


def param_limits(f: dataclasses.Field) -> tuple:
    """App limits (lo, hi) of a trajectory parameter's input (3-tuples for a vec3)."""
    m = f.metadata
    unit, soft_lo = m.get("unit", ""), m.get("lo")
    if m.get("kind") in ("vec3", "points"):
        hi = POINT_MAX_M if unit == "m" else UNIT_MAX.get(unit, COUNT_MAX)
        return (-hi,) * 3, (hi,) * 3
    hi = UNIT_MAX.get(unit, COUNT_MAX)
    if unit == "s":
        return (DURATION_RANGE_S[0] if soft_lo is not None and soft_lo > 0 else 0.0), hi
    return (0.0 if soft_lo is not None and soft_lo >= 0 else -hi), hi


def param_label(f: dataclasses.Field) -> str:
    unit = f.metadata.get("unit", "")
    label = capitalised(f.metadata.get("label") or f.name)
    return f"{label} [{unit}]" if unit else label


def param_hint(f: dataclasses.Field) -> str:
    m = f.metadata
    lo, hi, unit = m.get("lo"), m.get("hi"), m.get("unit", "")
    typical = f"; typically {lo:g} … {hi:g} {unit}".rstrip() if lo is not None and hi is not None else ""
    return f"trajectory.{f.name}{typical}"


def param_choices(f: dataclasses.Field) -> tuple:
    choices = tuple(f.metadata.get("choices") or PARAM_CHOICES.get(f.name, ()))
    if not choices:
        raise ValueError(f"trajectory.{f.name}: a 'choice' parameter without choices (add them to PARAM_CHOICES)")
    return choices


def check_param(where: str, f: dataclasses.Field, value) -> None:
    """ValueError naming where.<field>[i] if value lies beyond the input's app limits."""
    lo, hi = param_limits(f)
    unit = f.metadata.get("unit", "")
    if f.metadata.get("kind") == "vec3":
        for i, x in enumerate(value):
            check_limit(f"{where}.{f.name}[{i}]", x, lo[i], hi[i], unit)
    else:
        check_limit(f"{where}.{f.name}", value, lo, hi, unit)


def check_points(points, where: str) -> tuple[tuple[float, float, float], ...]:
    """Waypoints as float triples; ValueError naming where[i] unless there are at least 2, each
    of 3 finite coordinates within ±POINT_MAX_M."""
    try:
        items = list(points)
    except TypeError:
        raise ValueError(f"{where}: expected a list of (x, y, z) points, got {short(points)}") from None
    if len(items) < 2:
        raise ValueError(f"{where}: needs at least 2 points, got {len(items)}")
    out = []
    for i, p in enumerate(items):
        try:
            if isinstance(p, str | bytes):
                raise TypeError
            q = tuple(float(c) for c in p)
        except (TypeError, ValueError):
            raise ValueError(f"{where}[{i}]: expected 3 numbers (x, y, z), got {short(p)}") from None
        if len(q) != 3:
            raise ValueError(f"{where}[{i}]: expected 3 numbers (x, y, z), got {len(q)}")
        if not all(math.isfinite(c) for c in q):
            raise ValueError(f"{where}[{i}]: must be finite, got {short(q)}")
        for c in q:
            check_limit(f"{where}[{i}]", c, -POINT_MAX_M, POINT_MAX_M, "m")
        out.append(q)
    return tuple(out)


def check_duration(traj, where: str, given: dict) -> None:
    """The trajectory's duration within the app's limits (also one derived from other parameters,
    e.g. a figure-8's laps × period or a minimum-snap path's average speed)."""
    name = f"{where}.duration_s"
    if given.get("duration_s") != traj.duration_s:
        name += " (derived from the other parameters)"
    check_limit(name, traj.duration_s, *DURATION_RANGE_S, "s")


def as_step_test(t: Step) -> tuple[str, float] | None:
    """(axis, size) if t is a one-axis step test `Step.along(axis, size, at=…, …)`, else None."""
    axis, size = t.step_axis
    if not axis:
        axis, size = "z", 0.0  # no step at all: a hover
    for cand in (float(f"{size:.12g}"), float(size)):  # the size as typed (1.3 − 1 = 0.30000000000000004)
        try:
            s = Step.along(axis, cand, at=t.from_m, step_time_s=t.step_time_s, duration_s=t.duration_s)
        except ValueError:
            return None
        if s == t:
            return axis, cand
    return None


def points_markdown(points) -> str:
    rows = " · ".join(f"{i + 1}: {fmt_point(p)}" for i, p in enumerate(points))
    return f"<small>Waypoints [m], drag their handles in the 3D view: {rows}</small>"


class TrajectoryFolder:
    """The Trajectory folder under `gui` → a trajectory and its start / stop (module docstring)."""

    def __init__(self, gui, *, changed: Callable[[], None], shape_changed: Callable[[], None] | None = None,
                 rejected: Callable[[str, str], None] | None = None, lock: threading.RLock | None = None,
                 mute: Mute | None = None, order: float = 11.0):
        self._gui = gui
        self._changed_cb = changed
        self._shape_cb = shape_changed
        self._rejected = rejected or (lambda field, text: None)
        self._lock = lock or threading.RLock()
        self._mute = mute or Mute()
        self.limits: dict[str, tuple] = {}  # widget uuid -> (lo, hi), for the input guard
        self.inputs: dict[str, dict[str, object]] = {}  # trajectory -> parameter -> widget
        self._points: dict[str, tuple] = {}  # trajectory -> its waypoints (kind 'points')
        self._points_field: dict[str, str] = {}
        self._points_md: dict[str, object] = {}
        self._remove_buttons: dict[str, object] = {}
        with gui.add_folder("Trajectory", order=order):
            self._build_trajectories(gui)
            self.start_stop = gui.add_dropdown("Start / stop", START_STOP, initial_value=START_STOP_OWN,
                                               hint="start point and goal; the report's circle run used "
                                                    "the diamond's (0,0,0) → (1,0,0)")
            self.start = vector_input(gui, self.limits, "Start [m]", REPORT_START, POINT_LIMITS, 0.01, visible=False)
            self.stop = vector_input(gui, self.limits, "Stop [m]", REPORT_STOP, POINT_LIMITS, 0.01, visible=False)
        self.start.on_update(lambda _e: self._changed())
        self.stop.on_update(lambda _e: self._changed())
        self.dropdown.on_update(self._trajectory_changed)
        self.start_stop.on_update(self._start_stop_changed)

    # ---- building ------------------------------------------------------------------------------

    def _number(self, label: str, value: float, limits: tuple[float, float], step: float, **kw):
        return number_input(self._gui, self.limits, label, value, limits, step, **kw)

    def _vector(self, label: str, value, limits: tuple, step: float, **kw):
        return vector_input(self._gui, self.limits, label, value, limits, step, **kw)

    def _build_trajectories(self, gui) -> None:
        names = [DEFAULT_TRAJECTORY, *(n for n in TRAJECTORIES if n != DEFAULT_TRAJECTORY and TRAJECTORIES[n].in_app)]
        self._by_label = {trajectory_label(TRAJECTORIES[n]): n for n in names}
        self._label = {n: label for label, n in self._by_label.items()}
        self.dropdown = gui.add_dropdown("Trajectory", tuple(self._by_label),
                                         initial_value=self._label[DEFAULT_TRAJECTORY],
                                         hint="the reference to fly; its parameters below")
        self._groups = {}
        for n in names:
            self._groups[n] = gui.add_folder(None, visible=n == DEFAULT_TRAJECTORY)
            with self._groups[n]:
                self.inputs[n] = self._build_step(gui) if n == "step" else self._build_params(gui, n)

    def _build_params(self, gui, name: str) -> dict:
        """The widgets of trajectory `name`'s parameters (from their metadata), wired."""
        cls = TRAJECTORIES[name]
        default = cls()
        w: dict[str, object] = {}
        for f in parameters(cls):
            m, value = f.metadata, getattr(default, f.name)
            kind, unit = m.get("kind", "float"), m.get("unit", "")
            step = UNIT_STEP.get(unit, 0.05)
            if kind == "float":
                w[f.name] = h = self._number(param_label(f), float(value), param_limits(f), step, hint=param_hint(f))
                h.on_update(lambda _e: self._changed())
            elif kind == "vec3":
                w[f.name] = h = self._vector(param_label(f), value, param_limits(f), step, hint=param_hint(f))
                h.on_update(lambda _e: self._changed())
            elif kind == "choice":
                w[f.name] = h = gui.add_dropdown(param_label(f), param_choices(f), initial_value=value,
                                                 hint=param_hint(f))
                h.on_update(lambda _e: self._changed())
            elif kind == "optional":
                lo, hi = m.get("lo"), m.get("hi")
                unset = min(max(1.0, lo), hi) if lo is not None and hi is not None and lo > 0 else 0.0
                on = gui.add_checkbox(f"Set {m.get('label') or f.name}", value is not None,
                                      hint=f"{param_hint(f)}; off: not set (None)")
                num = self._number(param_label(f), float(unset if value is None else value), param_limits(f), step,
                                   hint=param_hint(f), visible=value is not None)
                w[f.name], w[f.name + OPTIONAL] = num, on
                num.on_update(lambda _e: self._changed())
                on.on_update(lambda _e, on=on, num=num: self._optional_toggled(on, num))
            elif kind == "points":
                self._points[name] = check_points(value, f"trajectory.{f.name}")
                self._points_field[name] = f.name
                self._points_md[name] = gui.add_markdown(points_markdown(value))
                add = gui.add_button("Add waypoint", hint=f"a point {WAYPOINT_GAP_M:g} m beyond the last, along "
                                                          "the last segment")
                remove = gui.add_button("Remove waypoint", hint="drop the last point (at least 2 stay)",
                                        disabled=len(value) <= 2)
                self._remove_buttons[name] = remove
                add.on_click(lambda _e, n=name: self._add_point(n))
                remove.on_click(lambda _e, n=name: self._remove_point(n))
                w[f.name + ".add"], w[f.name + ".remove"] = add, remove
            else:
                raise ValueError(f"trajectory.{f.name}: the app has no widget for parameter kind {kind!r}")
        return w

    def _build_step(self, gui) -> dict:
        """The step test: axis, size, step time, duration and hover point → Step.along."""
        s = STEP_DEFAULT
        axis, size = s.step_axis
        fields = {f.name: f for f in parameters(Step)}
        w = {"axis": gui.add_dropdown("Step axis", STEP_AXES, initial_value=axis,
                                      hint="x, y, z: a position step [m]; yaw: a heading step [rad]"),
             "size": self._number("Step size [m or rad]", float(size), (-SIZE_MAX_M, SIZE_MAX_M), 0.01,
                                  hint=f"the step along the axis: within ±{SIZE_MAX_M:g} m, or "
                                       f"±{ANGLE_MAX_RAD:.4g} rad for yaw")}
        for key in ("step_time_s", "duration_s"):
            f = fields[key]
            w[key] = self._number(param_label(f), float(getattr(s, key)), param_limits(f), UNIT_STEP["s"],
                                  hint=param_hint(f))
        w["at"] = self._vector("Hover point [m]", s.from_m, POINT_LIMITS, 0.01,
                               hint="where the vehicle hovers before the step (trajectory.at)")
        for h in w.values():
            h.on_update(lambda _e: self._changed())
        return w

    # ---- reading ---------------------------------------------------------------------------------

    @property
    def name(self) -> str:
        """The selected trajectory's TRAJECTORIES key."""
        return self._by_label[self.dropdown.value]

    @property
    def duration(self):
        """The selected trajectory's duration input (None if it has none, e.g. the figure-8)."""
        return self.inputs[self.name].get("duration_s")

    def input(self, field_name: str, trajectory: str | None = None):
        """The widget of parameter `field_name` of `trajectory` (default: the selected one; for the
        step test: axis, size, step_time_s, duration_s, at)."""
        return self.inputs[trajectory or self.name][field_name]

    def waypoints(self) -> tuple[tuple[float, float, float], ...]:
        """The minimum-snap waypoints the folder holds (shown or not)."""
        with self._lock:
            return self._points[WAYPOINTS_TRAJECTORY]

    def trajectory(self):
        """The trajectory the inputs describe (ValueError naming the field, app limits included)."""
        with self._lock:
            name = self.name
            if name == "step":
                return self._step_trajectory()
            cls, w = TRAJECTORIES[name], self.inputs[name]
            kw = {}
            for f in parameters(cls):
                kind = f.metadata.get("kind", "float")
                if kind == "points":
                    kw[f.name] = check_points(self._points[name], f"trajectory.{f.name}")
                    continue
                if kind == "optional" and not w[f.name + OPTIONAL].value:
                    kw[f.name] = None
                    continue
                value = w[f.name].value
                if kind == "vec3":
                    value = tuple(value)
                if kind != "choice":
                    check_param("trajectory", f, value)
                kw[f.name] = value
            traj = cls(**kw)
            check_duration(traj, "trajectory", kw)
            return traj

    def _step_trajectory(self) -> Step:
        w = self.inputs["step"]
        fields = {f.name: f for f in parameters(Step)}
        axis, size = w["axis"].value, w["size"].value
        if axis == "yaw":
            check_limit("trajectory.size", size, -ANGLE_MAX_RAD, ANGLE_MAX_RAD, "rad")
        else:
            check_limit("trajectory.size", size, -SIZE_MAX_M, SIZE_MAX_M, "m")
        for key in ("step_time_s", "duration_s"):
            check_param("trajectory", fields[key], w[key].value)
        at = tuple(w["at"].value)
        for i, x in enumerate(at):
            check_limit(f"trajectory.at[{i}]", x, -POINT_MAX_M, POINT_MAX_M, "m")
        return Step.along(axis, size, at=at, step_time_s=w["step_time_s"].value, duration_s=w["duration_s"].value)

    def endpoints(self) -> tuple[tuple | None, tuple | None]:
        """(start, stop) [m] of the run: None, None for the trajectory's own (ValueError naming the
        field beyond the app's limits)."""
        with self._lock:
            mode = self.start_stop.value
            if mode == START_STOP_REPORT:
                return REPORT_START, REPORT_STOP
            if mode != START_STOP_CUSTOM:
                return None, None
            start, stop = tuple(self.start.value), tuple(self.stop.value)
        for name, point in (("start_m", start), ("stop_m", stop)):
            for i, x in enumerate(point):
                check_limit(f"{name}[{i}]", x, -POINT_MAX_M, POINT_MAX_M, "m")
        return start, stop

    def shape_key(self) -> tuple:
        """What the waypoint handles depend on: the selected trajectory and the waypoints."""
        with self._lock:
            return self.name, self._points.get(WAYPOINTS_TRAJECTORY)

    # ---- writing (a load: check first, then show, muted and with the lock held) ---------------

    def check(self, t, where: str) -> None:
        """ValueError naming `where` unless the folder can show trajectory t exactly, within the
        app's limits."""
        name = getattr(t, "name", None)
        cls = TRAJECTORIES.get(name) if isinstance(name, str) else None
        if cls is None or type(t) is not cls or name not in self.inputs:
            raise ValueError(f"{where}: the app shows {', '.join(self.inputs)}, not {type(t).__name__}; fly it with "
                             "`quadsim run --scenario`")
        if name == "step":
            axis_size = as_step_test(t)
            if axis_size is None:
                raise ValueError(f"{where}: the app shows one-axis step tests (x, y, z or yaw from a hover point, "
                                 f"Step.along), not {t}; fly it with `quadsim run --scenario`")
            axis, size = axis_size
            mx, unit = (ANGLE_MAX_RAD, "rad") if axis == "yaw" else (SIZE_MAX_M, "m")
            check_limit(f"{where}.size", size, -mx, mx, unit)
            for f in parameters(Step):
                if f.name in ("step_time_s", "duration_s", "from_m"):
                    check_param(where, f, getattr(t, f.name))
            return
        fields = parameters(cls)
        given = {f.name: getattr(t, f.name) for f in fields}
        if cls(**given) != t:
            raise ValueError(f"{where}: the app shows only {', '.join(given)}; this file sets others ({t}); fly it "
                             "with `quadsim run --scenario`")
        for f in fields:
            kind, value = f.metadata.get("kind", "float"), given[f.name]
            if kind == "points":
                check_points(value, f"{where}.{f.name}")
            elif kind == "choice":
                if value not in param_choices(f):
                    raise ValueError(f"{where}.{f.name}: {value!r} is not one of {', '.join(param_choices(f))}")
            elif value is not None:
                check_param(where, f, value)
        check_duration(t, where, given)

    @staticmethod
    def start_stop_of(sc) -> str:
        """The start / stop mode showing scenario sc's points (ValueError naming one beyond the app's limits)."""
        if sc.start_m is None and sc.stop_m is None:
            return START_STOP_OWN
        if sc.start == REPORT_START and sc.stop == REPORT_STOP:
            return START_STOP_REPORT
        for label, point in (("scenario.start_m", sc.start), ("scenario.stop_m", sc.stop)):
            for i, x in enumerate(point):
                check_limit(f"{label}[{i}]", x, -POINT_MAX_M, POINT_MAX_M, "m")
        return START_STOP_CUSTOM

    def show(self, t) -> None:
        """Show trajectory t (checked by `check`) in its widgets and select it (lock held, muted)."""
        name, w = t.name, self.inputs[t.name]
        if name == "step":
            axis, size = as_step_test(t)
            w["axis"].value, w["size"].value = axis, float(size)
            show_number(w["step_time_s"], float(t.step_time_s))
            show_number(w["duration_s"], float(t.duration_s))
            show_number(w["at"], tuple(float(x) for x in t.from_m))
        else:
            for f in parameters(TRAJECTORIES[name]):
                kind, value = f.metadata.get("kind", "float"), getattr(t, f.name)
                if kind == "points":
                    self._store_points(name, check_points(value, f"trajectory.{f.name}"))
                elif kind == "optional":
                    w[f.name + OPTIONAL].value = value is not None
                    if value is not None:
                        show_number(w[f.name], float(value))
                    w[f.name].visible = value is not None
                elif kind == "choice":
                    w[f.name].value = value
                elif kind == "vec3":
                    show_number(w[f.name], tuple(float(x) for x in value))
                else:
                    show_number(w[f.name], float(value))
        self.dropdown.value = self._label[name]
        self._show_trajectory_group()

    def show_start_stop(self, sc) -> None:
        """Show scenario sc's start / stop (checked by start_stop_of; lock held, muted)."""
        mode = self.start_stop_of(sc)
        self.start_stop.value = mode
        if mode == START_STOP_CUSTOM:
            show_number(self.start, tuple(float(x) for x in sc.start))
            show_number(self.stop, tuple(float(x) for x in sc.stop))
        self.start.visible = self.stop.visible = mode == START_STOP_CUSTOM

    def set_waypoints(self, points, *, notify: bool = True, shape: bool = True) -> None:
        """Store the minimum-snap waypoints (ValueError naming trajectory.waypoints[i] unless
        there are ≥ 2 points of finite coordinates within ±POINT_MAX_M; nothing changes then),
        then call shape_changed (unless shape=False: e.g. a dragged handle already shows them) and
        changed once (if notify)."""
        name = WAYPOINTS_TRAJECTORY
        pts = check_points(points, f"trajectory.{self._points_field[name]}")
        with self._lock:
            self._store_points(name, pts)
        if shape:
            self.report_shape()
        if notify:
            self._changed()

    def _store_points(self, name: str, pts: tuple) -> None:
        self._points[name] = pts
        md = points_markdown(pts)
        if self._points_md[name].content != md:
            self._points_md[name].content = md
        self._remove_buttons[name].disabled = len(pts) <= 2

    def _add_point(self, name: str) -> None:
        """"Add waypoint": a point WAYPOINT_GAP_M beyond the last, along the last segment (+x if
        the last two coincide)."""
        with self._lock:
            pts = self._points[name]
            last, prev = pts[-1], pts[-2]
            d = [a - b for a, b in zip(last, prev, strict=True)]
            n = math.sqrt(sum(c * c for c in d))
            step = [WAYPOINT_GAP_M * c / n for c in d] if n > 1e-9 else [WAYPOINT_GAP_M, 0.0, 0.0]
            new = (*pts, tuple(a + b for a, b in zip(last, step, strict=True)))
        try:
            self._set_points(name, new)
        except ValueError as exc:
            log.warning("rejected Add waypoint: %s", exc)
            self._rejected("Add waypoint", f"rejected: {exc}")

    def _remove_point(self, name: str) -> None:
        with self._lock:
            pts = self._points[name]
        if len(pts) > 2:
            self._set_points(name, pts[:-1])

    def _set_points(self, name: str, pts) -> None:
        if name == WAYPOINTS_TRAJECTORY:
            self.set_waypoints(pts)
            return
        checked = check_points(pts, f"trajectory.{self._points_field[name]}")
        with self._lock:
            self._store_points(name, checked)
        self.report_shape()
        self._changed()

    # ---- callbacks -------------------------------------------------------------------------------

    def _changed(self) -> None:
        if not self._mute.active:
            self._changed_cb()

    def report_shape(self) -> None:
        """Call shape_changed (unless muted on this thread)."""
        if self._shape_cb is None or self._mute.active:
            return
        try:
            self._shape_cb()
        except Exception:  # the tab's redraw must not break the folder
            log.exception("shape_changed failed")

    def _show_trajectory_group(self) -> None:
        selected = self.name
        for name, group in self._groups.items():
            if group.visible != (name == selected):
                group.visible = name == selected

    def _trajectory_changed(self, _e=None) -> None:
        self._show_trajectory_group()
        if self._mute.active:
            return
        self.report_shape()
        self._changed()

    def _start_stop_changed(self, _e=None) -> None:
        custom = self.start_stop.value == START_STOP_CUSTOM
        self.start.visible = self.stop.visible = custom
        self._changed()

    def _optional_toggled(self, on, num) -> None:
        num.visible = bool(on.value)
        self._changed()
