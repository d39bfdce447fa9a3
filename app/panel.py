"""Control panel: the widgets of one browser tab, read into an immutable `quadsim.Scenario`.

The panel never simulates. Every input calls `on_change()` (the session hands the scenario to its
runner); `scenario()` reads the widgets and raises `ValueError` naming the bad field. Bulk updates
(presets, a loaded gains file or run) are made under `muted()` and end in one `on_change()`.

The widgets are generated from the library's metadata, so a new controller or trajectory needs no
edit here:

- Controllers: one dropdown entry and one folder per `quadsim.model.controllers.REGISTRY` entry, whose
  widgets come from `gain_fields` metadata. A 'lin' vector field is one slider per entry (range
  lo…hi), a 'log' field a text box holding the weight and a log₁₀ slider per entry, a bool a
  checkbox, a str with choices a dropdown. Presets: "Reset to …" when the controller's presets are
  one set of gains (PD: "Reset to Table 1"), else a "Preset" button group; "Revert to loaded file"
  after a load. One "Link a & b" checkbox per link set of the spec (PD: roll & pitch), on by
  default. The folder heading names the preset the gains equal, the loaded file, or says "modified".
- Trajectories: a dropdown of `quadsim.model.trajectories.TRAJECTORIES` (label: the title) and, for the
  selected one, its `parameters()`: number inputs (float), vector inputs (vec3), dropdowns
  (choice), a "Set …" checkbox and a number (optional). Minimum-snap waypoints (kind 'points') are
  data (`waypoints`, `set_waypoints`, "Add waypoint" / "Remove waypoint"; the session draws their
  3D handles, told by `on_shape`). The step trajectory is a step test: axis, size, step time,
  duration and hover point build `Step.along(...)`.

Ranges are checked by the server, never clamped by the browser: number and vector inputs carry no
browser min/max (the browser would clamp a typed 999 to 50 on blur, silently); their app limits are
in `limits` (widget uuid → (lo, hi)) for the input guard (app/guard.py), which refuses an
out-of-range value with the field named, and `scenario()` checks them again (APP limits: a 1e6 s
duration would take gigabytes to simulate and draw).

Sliders step by about 1/200 of their range. A value typed or loaded beyond a slider's range widens
the slider (never clamped) up to the app limits GAIN_MAX and WEIGHT_MAX.

Weights ('log' fields, LQR's Q and R) are entered as weights: each has a text box holding the
weight itself (any float notation, e.g. 2000 or 1e-5) and a log₁₀ slider to drag. The exact weights
are kept beside the widgets (`GainInput.vals`), so a preset or a loaded file is simulated with
exactly its numbers; a dragged weight is rounded to 3 significant digits. Controller-specific
behaviour lives in small hooks keyed by field name: RESCALE_ON_SWITCH (LQR: switching input_units
rescales r_diag, R̃ = S·R·S, S = diag(m, Ixx, Iyy, Izz), so the design K stays the same).

One re-entrant lock (`_lock`) is held while gains are written (`set_gains`) and while the widgets
are read (`gains()`, `scenario()`), so a read on another callback thread never sees half a load.
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import math
import threading
from collections.abc import Callable
from dataclasses import dataclass, field

import quadsim
from app.disturbances import CUSTOM as CUSTOM_WORLD
from app.disturbances import DisturbancePanel
from app.guard import TYPING_PAUSE_S, short
from app.limits import (
    ANGLE_MAX_RAD,
    COUNT_MAX,
    DURATION_RANGE_S,
    GAIN_MAX,
    POINT_MAX_M,
    SIZE_MAX_M,
    UNIT_MAX,
    WEIGHT_MAX,
    check_limit,
)
from app.viser_internals import widget_id
from quadsim import Scenario, Vehicle
from quadsim.model.controllers import REGISTRY, ControllerSpec, gain_fields, spec_of
from quadsim.model.trajectories import TRAJECTORIES, YAW_MODES, Step, parameters

log = logging.getLogger(__name__)

START_STOP_OWN = "trajectory's own"
START_STOP_REPORT = "report: (0,0,0) → (1,0,0)"
START_STOP_CUSTOM = "custom"
START_STOP = (START_STOP_OWN, START_STOP_REPORT, START_STOP_CUSTOM)
REPORT_START, REPORT_STOP = (0.0, 0.0, 0.0), (1.0, 0.0, 0.0)

UNIT_STEP = {"m": 0.01, "s": 0.1, "m/s": 0.01, "rad": 0.01}  # number-input steps (others: 0.05)

DEFAULT_CONTROLLER = "pd"
DEFAULT_TRAJECTORY = "diamond"
WAYPOINTS_TRAJECTORY = "minsnap"  # the trajectory whose points `waypoints()` / `set_waypoints()` edit
WAYPOINT_GAP_M = 0.5  # "Add waypoint": this far beyond the last point
STEP_AXES = ("x", "y", "z", "yaw")
STEP_DEFAULT = Step.along("z", 0.5)  # the step test a tab starts with
OPTIONAL = ".set"  # inputs[trajectory][field + OPTIONAL]: the "Set …" checkbox of an optional parameter

# Small display hooks (anything not named here gets a generated label).
PRESET_LABELS = {("pd", "report"): "report Table 1", ("lqr", "report"): "report (Table 2)"}
RESET_LABELS = {"pd": "Reset to Table 1"}  # one-preset controllers: the reset button (default "Reset to <preset>")
PARAM_CHOICES = {"yaw_mode": YAW_MODES}  # options of 'choice' trajectory parameters without metadata choices


def nice_ceil(x: float) -> float:
    """Smallest value of the 1-2-5 series (…, 1, 2, 5, 10, 20, …) that is >= x > 0."""
    k = math.floor(math.log10(x))
    for m in (1.0, 2.0, 5.0, 10.0):
        v = m * 10.0**k
        if v >= x * (1.0 - 1e-12):
            return float(f"{v:.12g}")
    return 10.0 ** (k + 1)  # pragma: no cover - m = 10 always qualifies


def nice_step(span: float) -> float:
    """Slider step for a range of `span`: the 1-2-2.5-5 value nearest span/200 within span/245 …
    span/155, else span/200 to 2 significant digits."""
    if not (span > 0.0 and math.isfinite(span)):
        return 1.0
    target = span / 200.0
    k = math.floor(math.log10(target))
    cands = [float(f"{m * 10.0**e:.12g}") for e in (k - 1, k, k + 1) for m in (1.0, 2.0, 2.5, 5.0)]
    ok = [v for v in cands if span / 245.0 <= v <= span / 155.0]
    if ok:
        return min(ok, key=lambda v: abs(math.log(v / target)))
    return float(f"{target:.2g}")


def sig3(x: float) -> float:
    """x rounded to 3 significant digits."""
    if x == 0.0 or not math.isfinite(x):
        return x
    return float(f"{x:.3g}")


def weight_text(x: float) -> str:
    """A weight for its text box: exact for the numbers people type (2000, 1e-5, 0.333)."""
    return f"{x:.12g}"


def parse_weight(text, *, positive: bool) -> float:
    """The weight a text box holds (ValueError with the reason if it holds none)."""
    try:
        x = float(str(text).strip())
    except ValueError:
        raise ValueError(f"{str(text)!r} is not a number") from None
    if not math.isfinite(x):
        raise ValueError(f"{x} is not a finite number")
    if positive and not x >= 1.0 / WEIGHT_MAX:
        raise ValueError(f"must be ≥ {1.0 / WEIGHT_MAX:g}, got {x:g}")
    if x < 0.0:
        raise ValueError(f"must be ≥ 0, got {x:g}")
    if x > WEIGHT_MAX:
        raise ValueError(f"must be ≤ {WEIGHT_MAX:g}, got {x:g}")
    return x


def rescale_r(r_diag, vehicle: Vehicle, old: str, new: str) -> tuple[float, ...]:
    """R in `new` input units giving the same design as r_diag in `old` ones: u = S·ũ with
    S = diag(m, Ixx, Iyy, Izz), so uᵀ·R·u = ũᵀ·(S·R·S)·ũ."""
    if old == new:
        return tuple(r_diag)
    s = (vehicle.mass_kg, *vehicle.inertia_kgm2)
    if old == "physical":
        return tuple(r * si * si for r, si in zip(r_diag, s, strict=True))
    return tuple(r / (si * si) for r, si in zip(r_diag, s, strict=True))


# Controller-specific hook, keyed by field name: switching the choice field rescales the weights of
# another field of the same controller with fn(values, vehicle, old choice, new choice).
RESCALE_ON_SWITCH = {"input_units": ("r_diag", rescale_r)}


def _cap(text: str) -> str:
    return text[:1].upper() + text[1:]


def controller_label(spec: ControllerSpec) -> str:
    """The controller's dropdown entry: its short label (PD, LQR, SE(3)) or its title."""
    return spec.label or spec.title or spec.name


def preset_label(controller: str, preset: str) -> str:
    return PRESET_LABELS.get((controller, preset), preset)


def trajectory_label(cls) -> str:
    """The trajectory's dropdown entry: its title, capitalised ("Diamond helix", "Figure-8")."""
    return _cap(getattr(cls, "title", "") or cls.name)


def gain_kind(f: dataclasses.Field, value) -> str:
    """The widget of gains field f holding value: bool, choice, text, log, vector or scalar."""
    if isinstance(value, bool):
        return "bool"
    if isinstance(value, str):
        return "choice" if f.metadata.get("choices") else "text"
    if f.metadata.get("scale") == "log":
        return "log"
    return "vector" if isinstance(value, tuple) else "scalar"


def refuses_zero(gains, name: str) -> bool:
    """True if the gains record refuses 0 in field `name` (a weight that must be > 0, like LQR's R)."""
    val = getattr(gains, name)
    zero = tuple(0.0 for _ in val) if isinstance(val, tuple) else 0.0
    try:
        dataclasses.replace(gains, **{name: zero})
    except (ValueError, TypeError):
        return True
    return False


def check_gains(gains) -> None:
    """ValueError naming the field if gains lie beyond the app's limits (GAIN_MAX, WEIGHT_MAX)."""
    spec = spec_of(getattr(gains, "name", None))
    for f in gain_fields(gains):
        val = getattr(gains, f.name)
        if isinstance(val, bool | str):
            continue
        vector = isinstance(val, tuple)
        weights = f.metadata.get("scale") == "log"
        lo = (1.0 / WEIGHT_MAX if refuses_zero(gains, f.name) else 0.0) if weights else -GAIN_MAX
        for i, x in enumerate(val if vector else (val,)):
            where = f"gains.{spec.name}.{f.name}" + (f"[{i}]" if vector else "")
            x = float(x)
            if weights and not lo <= x <= WEIGHT_MAX:
                raise ValueError(f"{where}: must be within [{lo:g}, {WEIGHT_MAX:g}] in the app, got {x:g}")
            if not weights and x > GAIN_MAX:
                raise ValueError(f"{where}: must be ≤ {GAIN_MAX:g} in the app, got {x:g}")
            if not weights and x < lo:
                raise ValueError(f"{where}: must be ≥ {lo:g} in the app, got {x:g}")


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
    label = _cap(f.metadata.get("label") or f.name)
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
    rows = " · ".join(f"{i + 1}: ({', '.join(f'{c:.4g}' for c in p)})" for i, p in enumerate(points))
    return f"<small>Waypoints [m], drag their handles in the 3D view: {rows}</small>"


# ---- the widgets of a controller ---------------------------------------------------------------


@dataclass
class GainInput:
    """The widgets of one gains field. kind: bool, choice, text (handles = [the widget]), vector,
    scalar (handles = one slider per entry), log (handles = log₁₀ sliders, texts = weight boxes,
    vals = the exact weights, sets = the slider values we last wrote)."""

    name: str
    kind: str
    handles: list
    labels: tuple = ()  # the shown name of each entry ("Kp x", "Q x")
    vector: bool = True
    texts: list = field(default_factory=list)
    vals: list = field(default_factory=list)
    sets: list = field(default_factory=list)
    rng: tuple = (0.0, 1.0)  # log: the default slider range (log10)
    positive: bool = False  # log: 0 is refused

    def read(self):
        if self.kind in ("bool", "choice", "text"):
            v = self.handles[0].value
            return bool(v) if self.kind == "bool" else v
        vals = self.vals if self.kind == "log" else [h.value for h in self.handles]
        return tuple(vals) if self.vector else vals[0]


@dataclass
class ControllerWidgets:
    """One controller's folder: its inputs (field → GainInput), presets ((label, gains), equal
    gains once), the preset control ("Reset to …" button or "Preset" button group), the "Revert to
    loaded file" button and link checkboxes ((checkbox, [(field, i, j), …]))."""

    spec: ControllerSpec
    label: str
    noun: str
    folder: object = None
    inputs: dict = field(default_factory=dict)
    presets: list = field(default_factory=list)
    preset: object = None
    revert: object = None
    links: list = field(default_factory=list)
    last_choice: dict = field(default_factory=dict)  # choice field → the value last applied
    memo: dict = field(default_factory=dict)  # choice field → (old choice, weights before, after)

    @property
    def sliders(self) -> dict:
        """(field, i) → slider of every linear field (i = 0 for a scalar)."""
        return {(g.name, i): h for g in self.inputs.values() if g.kind in ("vector", "scalar")
                for i, h in enumerate(g.handles)}


class Panel:
    """Widgets of one tab (added through `gui`, a `client.gui`) → `Scenario`.

    on_change(): the scenario may have changed (the session reruns). on_reject(field, text): a
    typed value was refused (the session names it in its error line; nothing changes).
    on_shape(): the selected trajectory or the waypoint list changed (the session redraws the
    waypoint handles); called before the on_change() of the same change."""

    def __init__(self, gui, *, on_change: Callable[[], None], order: float = 10.0,
                 on_reject: Callable[[str, str], None] | None = None,
                 on_shape: Callable[[], None] | None = None):
        self._gui = gui
        self._on_change = on_change
        self._on_reject = on_reject or (lambda field, text: None)
        self._on_shape = on_shape
        self._local = threading.local()  # per thread: the mute counter (see `muted`)
        self._text_seq: dict[tuple, int] = {}  # weight box → edits seen (for the write-back)
        self._lock = threading.RLock()  # held while gains are written and while the widgets are read
        self.vehicle = Vehicle()  # the app flies the default vehicle
        self.limits: dict[str, tuple] = {}  # widget uuid -> (lo, hi), for the input guard
        self.loaded: dict[str, tuple[str, object]] = {}  # controller -> (file name, gains)
        self.inputs: dict[str, dict[str, object]] = {}  # trajectory -> parameter -> widget
        self._points: dict[str, tuple] = {}  # trajectory -> its waypoints (kind 'points')
        self._points_field: dict[str, str] = {}
        self._points_md: dict[str, object] = {}
        self._remove_buttons: dict[str, object] = {}

        with gui.add_folder("Trajectory", order=order + 1):
            self._build_trajectories(gui)
            self.start_stop = gui.add_dropdown("Start / stop", START_STOP, initial_value=START_STOP_OWN,
                                               hint="start point and goal; the report's circle run used "
                                                    "the diamond's (0,0,0) → (1,0,0)")
            self.start = self._vector("Start [m]", REPORT_START, ((-POINT_MAX_M,) * 3, (POINT_MAX_M,) * 3), 0.01,
                                      visible=False)
            self.stop = self._vector("Stop [m]", REPORT_STOP, ((-POINT_MAX_M,) * 3, (POINT_MAX_M,) * 3), 0.01,
                                     visible=False)

        self.world = DisturbancePanel(gui, on_change=self._changed, muted=self.muted, order=order + 2)
        self.limits.update(self.world.limits)

        with gui.add_folder("Controller", order=order):
            specs = list(REGISTRY.values())
            self._ctrl_by_label = {controller_label(s): s.name for s in specs}
            default = DEFAULT_CONTROLLER if DEFAULT_CONTROLLER in REGISTRY else specs[0].name
            self.controller = gui.add_dropdown(
                "Controller", tuple(self._ctrl_by_label), initial_value=controller_label(REGISTRY[default]),
                hint="; ".join(f"{controller_label(s)}: {s.title}" for s in specs))
            self.controllers: dict[str, ControllerWidgets] = {
                s.name: self._build_controller(gui, s, visible=s.name == default) for s in specs}

        for cw in self.controllers.values():
            self._wire_controller(cw)
        self.start.on_update(lambda _e: self._changed())
        self.stop.on_update(lambda _e: self._changed())
        self.trajectory.on_update(self._trajectory_changed)
        self.start_stop.on_update(self._start_stop_changed)
        self.controller.on_update(self._controller_changed)

    # ---- building ------------------------------------------------------------------------------

    def _number(self, label: str, value: float, limits: tuple[float, float], step: float, **kw):
        """A number input without browser min/max; its app limits go to `limits` (the guard's)."""
        h = self._gui.add_number(label, value, step=step, **kw)
        self.limits[widget_id(h)] = limits
        return h

    def _vector(self, label: str, value, limits: tuple, step: float, **kw):
        """A vector input without browser min/max; its app limits go to `limits`."""
        h = self._gui.add_vector3(label, tuple(float(x) for x in value), step=step, **kw)
        self.limits[widget_id(h)] = limits
        return h

    def _build_trajectories(self, gui) -> None:
        names = [DEFAULT_TRAJECTORY, *(n for n in TRAJECTORIES if n != DEFAULT_TRAJECTORY)]
        self._traj_by_label = {trajectory_label(TRAJECTORIES[n]): n for n in names}
        self._traj_label = {n: label for label, n in self._traj_by_label.items()}
        self.trajectory = gui.add_dropdown("Trajectory", tuple(self._traj_by_label),
                                           initial_value=self._traj_label[DEFAULT_TRAJECTORY],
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
        w["at"] = self._vector("Hover point [m]", s.from_m, ((-POINT_MAX_M,) * 3, (POINT_MAX_M,) * 3), 0.01,
                               hint="where the vehicle hovers before the step (trajectory.at)")
        for h in w.values():
            h.on_update(lambda _e: self._changed())
        return w

    def _build_controller(self, gui, spec: ControllerSpec, *, visible: bool) -> ControllerWidgets:
        """One controller's folder, its widgets generated from the gains fields' metadata."""
        base = spec.preset()
        fields = gain_fields(spec.gains)
        values = {f.name: getattr(base, f.name) for f in fields}
        kinds = {f.name: gain_kind(f, values[f.name]) for f in fields}
        noun = "weights" if "log" in kinds.values() else "gains"
        cw = ControllerWidgets(spec, controller_label(spec), noun)
        for p in spec.presets:  # equal gains once, under the first name
            g = spec.preset(p)
            if all(g != known for _, known in cw.presets):
                cw.presets.append((preset_label(spec.name, p), g))
        cw.folder = gui.add_folder(f"{cw.label} {noun}: {cw.presets[0][0]}", visible=visible)
        with cw.folder:
            if len(cw.presets) == 1:
                label = RESET_LABELS.get(spec.name, f"Reset to {cw.presets[0][0]}")
                cw.preset = gui.add_button(label, hint=f"the {cw.presets[0][0]} {noun}")
            else:
                cw.preset = gui.add_button_group("Preset", tuple(lab for lab, _ in cw.presets),
                                                 hint=f"{spec.title}: presets {', '.join(spec.presets)}")
            cw.revert = gui.add_button("Revert to loaded file", visible=False)
            self._build_links(gui, cw, fields, kinds, values)
            for f in fields:
                kind, value, help_ = kinds[f.name], values[f.name], f.metadata.get("help", "")
                label = _cap(f.name.replace("_", " "))
                if kind == "bool":
                    h = gui.add_checkbox(label, bool(value), hint=help_ or f"gains.{spec.name}.{f.name}")
                elif kind == "choice":
                    hook = RESCALE_ON_SWITCH.get(f.name)
                    if hook and kinds.get(hook[0]) == "log":
                        help_ += f". Switching rescales {_cap(hook[0].split('_')[0])}, so the design stays the same"
                    h = gui.add_dropdown(label, tuple(f.metadata["choices"]), initial_value=value,
                                         hint=help_ or None)
                    cw.last_choice[f.name] = value
                elif kind == "text":
                    h = gui.add_text(label, str(value), hint=help_ or None)
                else:
                    continue
                cw.inputs[f.name] = GainInput(f.name, kind, [h])
            for f in fields:
                if kinds[f.name] in ("vector", "scalar"):
                    cw.inputs[f.name] = self._build_sliders(gui, spec, f, values[f.name])
            logs = [f for f in fields if kinds[f.name] == "log"]
            if logs:
                gui.add_markdown("<small>Type a weight in its box (2000, 1e-5), or drag the log₁₀ "
                                 "slider below it.</small>")
            for f in logs:
                cw.inputs[f.name] = self._build_weights(gui, spec, f, values[f.name], base)
        return cw

    def _build_links(self, gui, cw: ControllerWidgets, fields, kinds, values) -> None:
        """One "Link a & b" checkbox per link set (pairs with the same entry names), on when the
        default preset's entries are equal."""
        meta = {f.name: f.metadata for f in fields}
        sets: dict[tuple, list] = {}
        for name, (i, j) in cw.spec.link:
            if kinds.get(name) != "vector":
                log.warning("controller %s: link on %s ignored (only linear vector gains link)", cw.spec.name, name)
                continue
            labels = meta[name].get("labels") or ()
            key = (labels[i], labels[j]) if len(labels) > max(i, j) else (str(i), str(j))
            sets.setdefault(key, []).append((name, i, j))
        for (a, b), pairs in sets.items():
            equal = all(values[n][i] == values[n][j] for n, i, j in pairs)
            cb = gui.add_checkbox(f"Link {a} & {b}", equal,
                                  hint=f"{a} and {b} gains move together ({', '.join(n for n, _, _ in pairs)})")
            cw.links.append((cb, pairs))

    def _build_sliders(self, gui, spec: ControllerSpec, f: dataclasses.Field, value) -> GainInput:
        m = f.metadata
        lo, hi = float(m.get("lo", 0.0)), float(m.get("hi", 1.0))
        step = nice_step(hi - lo)
        vector = isinstance(value, tuple)
        vals = value if vector else (value,)
        names = m.get("labels") or ()
        prefix = _cap(f.name.split("_")[0])
        labels = tuple((f"{prefix} {names[i]}" if i < len(names) else f"{prefix} {i}") if vector
                       else _cap(f.name.replace("_", " ")) for i in range(len(vals)))
        unit = m.get("unit", "")
        hint = (f"gains.{spec.name}.{f.name}" + (f" [{unit}]" if unit else "")
                + (f": {m['help']}" if m.get("help") else ""))
        handles = []
        for v, label in zip(vals, labels, strict=True):
            v = float(v)
            top = nice_ceil(v) if v > hi else hi
            bottom = float(math.floor(v)) if v < lo else lo
            h = gui.add_slider(label, bottom, top, step, v, hint=hint)
            self.limits[widget_id(h)] = (0.0 if lo >= 0.0 else -GAIN_MAX, GAIN_MAX)
            handles.append(h)
        return GainInput(f.name, "vector" if vector else "scalar", handles, labels, vector)

    def _build_weights(self, gui, spec: ControllerSpec, f: dataclasses.Field, value, base) -> GainInput:
        m = f.metadata
        lo, hi = float(m.get("lo") or 1e-3), float(m.get("hi") or 1e3)
        rng = (float(math.floor(math.log10(lo))), float(math.ceil(math.log10(hi))))
        step = nice_step(rng[1] - rng[0])
        vector = isinstance(value, tuple)
        vals = [float(x) for x in (value if vector else (value,))]
        names = m.get("labels") or ()
        prefix = _cap(f.name.split("_")[0])
        labels = tuple(f"{prefix} {names[i]}" if i < len(names) else f"{prefix} {i}" for i in range(len(vals)))
        gi = GainInput(f.name, "log", [], labels, vector, vals=vals, rng=rng, positive=refuses_zero(base, f.name))
        lg = math.log10(WEIGHT_MAX)
        with gui.add_folder(f"{prefix} ({m['help']})" if m.get("help") else f"{prefix} weights"):
            for i, label in enumerate(labels):
                gi.texts.append(gui.add_text(label, weight_text(vals[i])))
                lo_i, hi_i = self._log_range(vals[i], rng)
                h = gui.add_slider(f"log₁₀ {label}", lo_i, hi_i, step, self._log_slider(vals[i], (lo_i, hi_i)))
                self.limits[widget_id(h)] = (-lg, lg)
                gi.handles.append(h)
        gi.sets = [s.value for s in gi.handles]
        return gi

    def _wire_controller(self, cw: ControllerWidgets) -> None:
        linked = {}
        for cb, pairs in cw.links:
            for name, a, b in pairs:
                linked.setdefault((name, a), []).append((cb, b))
                linked.setdefault((name, b), []).append((cb, a))
            cb.on_update(lambda _e, cw=cw, cb=cb, pairs=pairs: self._link_toggled(cw, cb, pairs))
        for gi in cw.inputs.values():
            if gi.kind in ("vector", "scalar"):
                for i, h in enumerate(gi.handles):
                    # A slider's number box takes any value up to the app limit: one typed beyond the
                    # slider's range widens the range (the browser would otherwise clamp it on blur).
                    h.on_update(lambda _e, h=h: self._widen(h, float(h.value), nice_ceil))
                    partners = linked.get((gi.name, i))
                    if partners:
                        h.on_update(lambda _e, cw=cw, n=gi.name, i=i, p=partners: self._linked_moved(cw, n, i, p))
                    else:
                        h.on_update(lambda _e: self._changed())
            elif gi.kind == "log":
                for i, (s, t) in enumerate(zip(gi.handles, gi.texts, strict=True)):
                    s.on_update(lambda _e, s=s: self._widen(s, float(s.value), math.ceil))
                    s.on_update(lambda _e, cw=cw: self._weight_moved(cw))
                    t.on_update(lambda _e, cw=cw, gi=gi, i=i: self._weight_typed(cw, gi, i))
            elif gi.kind == "choice":
                gi.handles[0].on_update(lambda _e, cw=cw, gi=gi: self._choice_switched(cw, gi))
            else:
                gi.handles[0].on_update(lambda _e: self._changed())
        if len(cw.presets) == 1:
            cw.preset.on_click(lambda _e, cw=cw: self.set_gains(cw.presets[0][1]))
        else:
            cw.preset.on_click(lambda e, cw=cw: self._preset_clicked(cw, e))
        cw.revert.on_click(lambda _e, name=cw.spec.name: self._revert(name))

    # ---- reading ---------------------------------------------------------------------------------

    @property
    def controller_name(self) -> str:
        return self._ctrl_by_label[self.controller.value]

    @property
    def trajectory_name(self) -> str:
        """The selected trajectory's TRAJECTORIES key."""
        return self._traj_by_label[self.trajectory.value]

    def input(self, field_name: str, trajectory: str | None = None):
        """The widget of parameter `field_name` of `trajectory` (default: the selected one; for the
        step test: axis, size, step_time_s, duration_s, at)."""
        return self.inputs[trajectory or self.trajectory_name][field_name]

    def waypoints(self) -> tuple[tuple[float, float, float], ...]:
        """The minimum-snap waypoints the panel holds (shown or not)."""
        with self._lock:
            return self._points[WAYPOINTS_TRAJECTORY]

    def trajectory_obj(self):
        """The trajectory the inputs describe (ValueError naming the field, app limits included)."""
        with self._lock:
            name = self.trajectory_name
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

    def gains_of(self, name: str):
        """The gains the panel holds for controller `name` (selected or not; ValueError naming the
        field if the widgets hold none)."""
        with self._lock:
            cw = self.controllers.get(name)
            if cw is None:
                spec_of(name)  # unknown: ValueError listing the choices
                raise ValueError(f"controller: {name!r} was registered after this tab was built")
            self._sync_weights(cw)
            return cw.spec.gains(**{n: gi.read() for n, gi in cw.inputs.items()})

    def gains(self):
        with self._lock:
            return self.gains_of(self.controller_name)

    def scenario(self) -> Scenario:
        """The Scenario the widgets describe (ValueError naming the bad field otherwise)."""
        with self._lock:
            traj = self.trajectory_obj()
            gains = self.gains()
            mode = self.start_stop.value
            if mode == START_STOP_REPORT:
                start, stop = REPORT_START, REPORT_STOP
            elif mode == START_STOP_CUSTOM:
                start, stop = tuple(self.start.value), tuple(self.stop.value)
                for name, point in (("start_m", start), ("stop_m", stop)):
                    for i, x in enumerate(point):
                        check_limit(f"{name}[{i}]", x, -POINT_MAX_M, POINT_MAX_M, "m")
            else:
                start = stop = None
            disturbance = self.world.disturbance()
            plant, model = self.world.vehicles(self.vehicle)
        return Scenario(trajectory=traj, gains=gains, vehicle=plant, controller_vehicle=model, start_m=start,
                        stop_m=stop,
                        disturbance=disturbance)

    def preset_name(self, controller: str | None = None) -> str:
        """What the gains of `controller` (default: the selected one) are: a preset's name, the
        loaded file's, or "modified"."""
        with self._lock:
            name = controller or self.controller_name
            try:
                g = self.gains_of(name)
            except ValueError:
                return "modified"
            known = list(self.controllers[name].presets)
            if name in self.loaded:
                fname, lg = self.loaded[name]
                known.append((f"loaded {fname}", lg))
            for label, preset in known:
                if g == preset:
                    return label
            return "modified"

    # ---- writing ---------------------------------------------------------------------------------

    @property
    def _mute(self) -> int:
        return getattr(self._local, "mute", 0)

    @contextlib.contextmanager
    def muted(self):
        """Widget writes inside, on this thread, do not call on_change (the caller calls it once
        afterwards). viser runs the callbacks of a server-side write synchronously on the writing
        thread, so the mute is per thread: a user's change arriving on another callback thread
        meanwhile is never swallowed."""
        self._local.mute = self._mute + 1
        try:
            yield
        finally:
            self._local.mute -= 1

    def set_gains(self, gains, *, notify: bool = True) -> None:
        """Show `gains` (switching the controller if needed) and rerun once. Only a value beyond
        its slider's range changes the range (widened to the next 1-2-5 step, never clamped);
        presets fit the default ranges, so a reset changes none."""
        check_gains(gains)
        with self._lock:
            cw = self.controllers.get(gains.name)
            if cw is None:
                raise ValueError(f"controller: {gains.name!r} was registered after this tab was built")
            with self.muted():
                self._write_gains(cw, gains)
                self.controller.value = cw.label
                self._show_controller()
        if notify:
            self._changed()

    def _write_gains(self, cw: ControllerWidgets, gains) -> None:
        """Write gains into cw's widgets (lock held, muted)."""
        for gi in cw.inputs.values():
            value = getattr(gains, gi.name)
            if gi.kind in ("vector", "scalar"):
                for h, v in zip(gi.handles, value if gi.vector else (value,), strict=True):
                    v = float(v)
                    self._widen(h, v, nice_ceil)
                    h.value = v
            elif gi.kind == "log":
                gi.vals = [float(x) for x in (value if gi.vector else (value,))]
                self._show_weights(gi)
            elif gi.kind == "choice":
                cw.last_choice[gi.name] = value  # first: the switch hook must not rescale these weights
                gi.handles[0].value = value
            elif gi.kind == "bool":
                gi.handles[0].value = bool(value)
            else:
                gi.handles[0].value = str(value)
        for cb, pairs in cw.links:
            if any(getattr(gains, n)[a] != getattr(gains, n)[b] for n, a, b in pairs):
                cb.value = False  # a file with unequal linked gains unlinks them

    def load_gains(self, gains, name: str = "file", trajectory=None, disturbance=None) -> None:
        """A loaded gains file: shown, rerun, and what "Revert to loaded file" returns to. With a
        trajectory or a disturbance (the file's [trajectory] and [disturbance] tables) those are
        shown too; ValueError naming the table if the panel cannot show it (nothing changes then)."""
        check_gains(gains)
        if trajectory is not None:
            self._check_trajectory(trajectory, "scenario.trajectory")
        if disturbance is not None:
            self._check_disturbance(disturbance, "disturbance")
        shape = self._shape_key()
        with self._lock:
            if trajectory is not None:
                with self.muted():
                    self._write_trajectory(trajectory)
            if disturbance is not None:
                with self.muted():
                    self.world.show(disturbance)
                    self.world.preset.value = CUSTOM_WORLD
                    self.world.refresh_label()
            self._register_load(gains, name)
            self.set_gains(gains, notify=False)
        self._after_load(shape)

    def _register_load(self, gains, name: str) -> None:
        cw = self.controllers.get(gains.name)
        if cw is None:
            raise ValueError(f"controller: {gains.name!r} was registered after this tab was built")
        self.loaded[gains.name] = (name, gains)
        cw.revert.visible = True

    def _after_load(self, shape: tuple) -> None:
        if self._shape_key() != shape:
            self._shape_changed()
        self._changed()

    def load_scenario(self, sc: Scenario, name: str = "file") -> None:
        """Show a whole scenario (an exported summary.json): trajectory, its parameters, start/stop
        and gains, then rerun once. ValueError naming the field if the app cannot show it exactly
        (it flies the default vehicle and configuration)."""
        errors = {"mass_pct": 0.0, "inertia_pct": 0.0}
        believed = sc.controller_vehicle
        if believed is not None:
            errors = {"mass_pct": round(100.0 * (sc.vehicle.mass_kg / believed.mass_kg - 1.0), 9),
                      "inertia_pct": round(100.0 * (sc.vehicle.inertia_kgm2[0] / believed.inertia_kgm2[0] - 1.0), 9)}
        nominal = sc.design_vehicle
        if nominal != self.vehicle or (believed is not None and sc.vehicle != nominal.with_errors(**errors)):
            raise ValueError("scenario.vehicle: the app flies the default Crazyflie (with mass and inertia errors at "
                             "most); fly this vehicle with `quadsim run --scenario`")
        if sc.config != quadsim.SimConfig():
            raise ValueError("scenario.config: the app uses the default rates and limits; fly this configuration "
                             "with `quadsim run --scenario`")
        for f in ("initial_euler_rad", "initial_velocity_mps"):
            if getattr(sc, f) is not None:
                raise ValueError(f"scenario.{f}: the app starts level and at rest; fly this initial state with "
                                 "`quadsim run --scenario`")
        self._check_trajectory(sc.trajectory, "scenario.trajectory")
        check_gains(sc.gains)
        if sc.gains.name not in self.controllers:
            raise ValueError(f"scenario.gains: {sc.gains.name!r} was registered after this tab was built")
        d = sc.disturbance
        self._check_disturbance(d, "scenario.disturbance")
        if sc.start_m is None and sc.stop_m is None:
            mode = START_STOP_OWN
        elif sc.start == REPORT_START and sc.stop == REPORT_STOP:
            mode = START_STOP_REPORT
        else:
            mode = START_STOP_CUSTOM
            for label, point in (("scenario.start_m", sc.start), ("scenario.stop_m", sc.stop)):
                for i, x in enumerate(point):
                    check_limit(f"{label}[{i}]", x, -POINT_MAX_M, POINT_MAX_M, "m")
        shape = self._shape_key()
        with self._lock:
            with self.muted():
                self._write_trajectory(sc.trajectory)
                self.start_stop.value = mode
                if mode == START_STOP_CUSTOM:
                    self.start.value, self.stop.value = tuple(sc.start), tuple(sc.stop)
                self.start.visible = self.stop.visible = mode == START_STOP_CUSTOM
                self.world.show(d)
                self.world.mass_error.value = errors["mass_pct"]
                self.world.inertia_error.value = errors["inertia_pct"]
                self.world.preset.value = CUSTOM_WORLD
                self.world.refresh_label()
            self._register_load(sc.gains, name)
            self.set_gains(sc.gains, notify=False)
        self._after_load(shape)

    @staticmethod
    def _check_disturbance(d, where: str) -> None:
        """ValueError naming `where` unless the Disturbances folder can show d exactly."""
        if d.turbulence is not None and d.turbulence != quadsim.Turbulence(d.turbulence.severity):
            raise ValueError(f"{where}.turbulence: the app sets only the severity; fly this one with "
                             "`quadsim run --gains` or `--scenario`")

    def _check_trajectory(self, t, where: str) -> None:
        """ValueError naming `where` unless the panel can show trajectory t exactly, within the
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

    def _write_trajectory(self, t) -> None:
        """Show trajectory t (checked by _check_trajectory) in its widgets and select it (lock
        held, muted)."""
        name, w = t.name, self.inputs[t.name]
        if name == "step":
            axis, size = as_step_test(t)
            w["axis"].value, w["size"].value = axis, float(size)
            w["step_time_s"].value, w["duration_s"].value = float(t.step_time_s), float(t.duration_s)
            w["at"].value = tuple(float(x) for x in t.from_m)
        else:
            for f in parameters(TRAJECTORIES[name]):
                kind, value = f.metadata.get("kind", "float"), getattr(t, f.name)
                if kind == "points":
                    self._store_points(name, check_points(value, f"trajectory.{f.name}"))
                elif kind == "optional":
                    w[f.name + OPTIONAL].value = value is not None
                    if value is not None:
                        w[f.name].value = float(value)
                    w[f.name].visible = value is not None
                elif kind == "choice":
                    w[f.name].value = value
                elif kind == "vec3":
                    w[f.name].value = tuple(float(x) for x in value)
                else:
                    w[f.name].value = float(value)
        self.trajectory.value = self._traj_label[name]
        self._show_trajectory_group()

    def set_waypoints(self, points, *, notify: bool = True, shape: bool = True) -> None:
        """Store the minimum-snap waypoints (ValueError naming trajectory.waypoints[i] unless
        there are ≥ 2 points of finite coordinates within ±POINT_MAX_M; nothing changes then),
        then call on_shape (unless shape=False: e.g. a dragged handle already shows them) and rerun
        once (if notify)."""
        name = WAYPOINTS_TRAJECTORY
        pts = check_points(points, f"trajectory.{self._points_field[name]}")
        with self._lock:
            self._store_points(name, pts)
        if shape:
            self._shape_changed()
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
            self._on_reject("Add waypoint", f"rejected: {exc}")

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
        self._shape_changed()
        self._changed()

    def _show_weights(self, gi: GainInput) -> None:
        """Write gi's exact weights into its boxes and sliders (widening a log range to whole
        decades to cover a weight beyond it). Call with the lock held and muted."""
        for i, s in enumerate(gi.handles):
            lo, hi = self._log_range(gi.vals[i], (min(gi.rng[0], s.min), max(gi.rng[1], s.max)))
            if (s.min, s.max) != (lo, hi):
                s.min, s.max = lo, hi
            # sets first: a reader must never see the new slider value as a user move.
            gi.sets[i] = self._log_slider(gi.vals[i], (lo, hi))
            s.value = gi.sets[i]
            gi.texts[i].value = weight_text(gi.vals[i])

    # ---- callbacks -------------------------------------------------------------------------------

    def _widen(self, h, v: float, up: Callable[[float], float]) -> None:
        """Widen slider h to cover v: its max to up(v) (nice_ceil for gains, whole decades for log
        weights), its min down to the integer below. Called before a value beyond the range is
        written, so the browser never sees a value outside its slider, and after one was typed."""
        with self._lock:
            if v > h.max:
                h.max = float(up(v))
            elif v < h.min:
                h.min = float(math.floor(v))

    def _changed(self) -> None:
        if self._mute == 0:
            self._on_change()

    def _shape_changed(self) -> None:
        if self._on_shape is None or self._mute:
            return
        try:
            self._on_shape()
        except Exception:  # the session's redraw must not break the panel
            log.exception("on_shape failed")

    def _shape_key(self) -> tuple:
        with self._lock:
            return self.trajectory_name, self._points.get(WAYPOINTS_TRAJECTORY)

    def refresh_labels(self) -> None:
        """The selected controller's folder heading names the preset its gains equal, or says
        "modified" (called on every change; a hidden folder's gains change only through a preset or
        a load, which select it first)."""
        with self._lock:
            name = self.controller_name
            cw = self.controllers[name]
            label = f"{cw.label} {cw.noun}: {self.preset_name(name)}"
            if cw.folder.label != label:
                cw.folder.label = label

    def _show_trajectory_group(self) -> None:
        selected = self.trajectory_name
        for name, group in self._groups.items():
            if group.visible != (name == selected):
                group.visible = name == selected

    def _trajectory_changed(self, _e=None) -> None:
        self._show_trajectory_group()
        if self._mute:
            return
        self._shape_changed()
        self._changed()

    def _start_stop_changed(self, _e=None) -> None:
        custom = self.start_stop.value == START_STOP_CUSTOM
        self.start.visible = self.stop.visible = custom
        self._changed()

    def _optional_toggled(self, on, num) -> None:
        num.visible = bool(on.value)
        self._changed()

    def _show_controller(self) -> None:
        selected = self.controller_name
        for name, cw in self.controllers.items():
            if cw.folder.visible != (name == selected):
                cw.folder.visible = name == selected

    def _controller_changed(self, _e=None) -> None:
        self._show_controller()
        self._changed()

    def _linked_moved(self, cw: ControllerWidgets, name: str, i: int, partners: list) -> None:
        """A linked slider: with its link on, a user move of it sets its partner; then one rerun."""
        if self._mute:
            return
        for cb, j in partners:
            if cb.value:
                self._copy_gain(cw, name, i, j)
        self._changed()

    def _link_toggled(self, cw: ControllerWidgets, cb, pairs: list) -> None:
        if not cb.value:
            return
        for name, a, b in pairs:  # linking copies the first entry onto the second (roll onto pitch)
            self._copy_gain(cw, name, a, b)
        self._changed()

    def _copy_gain(self, cw: ControllerWidgets, name: str, i: int, j: int) -> None:
        """Slider j of field `name` takes the value of slider i (its range widened if needed), muted."""
        with self._lock, self.muted():
            src, dst = cw.inputs[name].handles[i], cw.inputs[name].handles[j]
            if dst.value != src.value:
                if src.value > dst.max:
                    dst.max = src.max
                elif src.value < dst.min:
                    dst.min = src.min
                dst.value = src.value

    def _choice_switched(self, cw: ControllerWidgets, gi: GainInput) -> None:
        """A choice changed; with a RESCALE_ON_SWITCH hook (LQR's input units) the hooked weights
        are rescaled so the design stays the same (switching back with no edit in between restores
        the exact weights from before)."""
        with self._lock:
            new, old = gi.handles[0].value, cw.last_choice.get(gi.name)
            if new == old:
                return
            cw.last_choice[gi.name] = new
            hook = RESCALE_ON_SWITCH.get(gi.name)
            target = cw.inputs.get(hook[0]) if hook else None
            if target is not None and target.kind == "log":
                self._sync_weights(cw)
                back = cw.memo.get(gi.name)
                if back is not None and back[0] == new and back[2] == tuple(target.vals):
                    vals = back[1]
                else:
                    vals = hook[1](target.vals, self.vehicle, old, new)
                cw.memo[gi.name] = (old, tuple(target.vals), tuple(vals))
                target.vals = [float(x) for x in vals]
                with self.muted():
                    self._show_weights(target)
        self._changed()

    def _weight_moved(self, cw: ControllerWidgets) -> None:
        with self._lock:
            if self._mute:
                return
            self._sync_weights(cw)
        self._changed()

    def _weight_typed(self, cw: ControllerWidgets, gi: GainInput, i: int) -> None:
        if self._mute:
            return
        key = (cw.spec.name, gi.name, i)
        with self._lock:
            seq = self._text_seq[key] = self._text_seq.get(key, 0) + 1
            try:
                x = parse_weight(gi.texts[i].value, positive=gi.positive)
            except ValueError as exc:
                problem, kept = str(exc), weight_text(gi.vals[i])
                x = None
        if x is None:
            field_name = gi.labels[i]
            log.warning("rejected %s = %s: %s", field_name, short(gi.texts[i].value), problem)
            self._on_reject(field_name, f"rejected: {problem}; the weight stays {kept}")
            # Once the typing pauses, the box shows the weight the run uses again.
            timer = threading.Timer(TYPING_PAUSE_S, self._restore_text, (gi, i, key, seq))
            timer.daemon = True
            timer.start()
            return
        with self._lock:
            if x == gi.vals[i]:
                return
            self._sync_weights(cw)
            gi.vals[i] = x
            with self.muted():
                self._show_weights(gi)
        self._changed()

    def _restore_text(self, gi: GainInput, i: int, key: tuple, seq: int) -> None:
        """Write weight i of gi back into its box if nothing was typed there since `seq`."""
        with self._lock:
            if self._text_seq.get(key) != seq:
                return
            try:
                with self.muted():
                    gi.texts[i].value = weight_text(gi.vals[i])
            except Exception as exc:  # the tab may be gone
                log.warning("could not restore %s: %s", gi.labels[i], exc)

    def _sync_weights(self, cw: ControllerWidgets) -> None:
        """Adopt log-slider positions the user (or a test) moved since we last wrote them."""
        for gi in cw.inputs.values():
            if gi.kind != "log":
                continue
            for i, s in enumerate(gi.handles):
                v = s.value
                if v != gi.sets[i]:
                    gi.sets[i] = v
                    gi.vals[i] = sig3(10.0 ** float(v))  # the guard keeps v finite and in range
                    with self.muted():
                        gi.texts[i].value = weight_text(gi.vals[i])

    def _preset_clicked(self, cw: ControllerWidgets, event) -> None:
        gains = dict(cw.presets).get(event.target.value)
        if gains is not None:
            self.set_gains(gains)

    def _revert(self, controller: str) -> None:
        if controller in self.loaded:
            self.set_gains(self.loaded[controller][1])

    @staticmethod
    def _log_slider(value: float, rng: tuple[float, float]) -> float:
        """Slider position of a weight: log10(value), clamped to rng (0 sits at the low end)."""
        if not (value > 0.0) or not math.isfinite(value):
            return rng[0]
        return min(max(math.log10(value), rng[0]), rng[1])

    @staticmethod
    def _log_range(value: float, rng: tuple[float, float]) -> tuple[float, float]:
        """The slider range rng, extended to whole decades to cover log10(value)."""
        if not (value > 0.0) or not math.isfinite(value):
            return rng
        lg = math.log10(value)
        return min(rng[0], float(math.floor(lg))), max(rng[1], float(math.ceil(lg)))

    # ---- names of the report's widgets (tests, benchmarks/bench_app.py) ------------------------

    @property
    def duration(self):
        """The selected trajectory's duration input (None if it has none, e.g. the figure-8)."""
        return self.inputs[self.trajectory_name].get("duration_s")

    pd_folder = property(lambda self: self.controllers["pd"].folder)
    pd_sliders = property(lambda self: self.controllers["pd"].sliders)
    pd_reset = property(lambda self: self.controllers["pd"].preset)
    pd_revert = property(lambda self: self.controllers["pd"].revert)
    link = property(lambda self: self.controllers["pd"].links[0][0])
    lqr_folder = property(lambda self: self.controllers["lqr"].folder)
    lqr_preset = property(lambda self: self.controllers["lqr"].preset)
    lqr_revert = property(lambda self: self.controllers["lqr"].revert)
    input_units = property(lambda self: self.controllers["lqr"].inputs["input_units"].handles[0])
    feedforward = property(lambda self: self.controllers["lqr"].inputs["feedforward"].handles[0])
    q_texts = property(lambda self: self.controllers["lqr"].inputs["q_diag"].texts)
    q_sliders = property(lambda self: self.controllers["lqr"].inputs["q_diag"].handles)
    r_texts = property(lambda self: self.controllers["lqr"].inputs["r_diag"].texts)
    r_sliders = property(lambda self: self.controllers["lqr"].inputs["r_diag"].handles)
