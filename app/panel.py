"""Control panel: the widgets of one browser tab, read into an immutable `quadsim.Scenario`.

The panel never simulates. Every input calls `on_change()` (the session hands the scenario to its
runner); `scenario()` reads the widgets and raises `ValueError` naming the bad field. Bulk updates
(presets, a loaded gains file) are made under `muted()` and end in one `on_change()`.

Ranges are checked by the server, never clamped by the browser: number and vector inputs carry no
browser min/max (the browser would clamp a typed 999 to 50 on blur, silently); their app limits are
in `limits` (widget uuid → (lo, hi)) for the input guard (app/guard.py), which refuses an
out-of-range value with the field named, and `scenario()` checks them again (APP limits: a 1e6 s
duration would take gigabytes to simulate and draw).

Sliders step by about 1/200 of their range. Table 1 is always Table 1 ("Reset to Table 1"); a
loaded file has its own "Revert to loaded file"; the folder headings name the preset the gains
equal, or say "modified". "Link roll & pitch" moves the two attitude axes together.

LQR weights are entered as weights: each has a text box holding the weight itself (any float
notation, e.g. 2000 or 1e-5; the box a slider carries would show its log₁₀) and a log₁₀ slider to
drag. The exact weights are kept beside the widgets (`_q`, `_r`), so a preset or a loaded file is
simulated with exactly its numbers; a dragged weight is rounded to 3 significant digits. Switching
the input units rescales R (R̃ = S·R·S, S = diag(m, Ixx, Iyy, Izz)) so the design K stays the same.

One re-entrant lock (`_lock`) is held while gains are written (`set_gains`) and while the widgets
are read (`gains()`, `scenario()`), so a read on another callback thread never sees half a load.
"""

from __future__ import annotations

import contextlib
import logging
import math
import threading
from collections.abc import Callable

import quadsim
from app.disturbances import CUSTOM as CUSTOM_WORLD
from app.disturbances import DisturbancePanel
from app.guard import TYPING_PAUSE_S, short
from quadsim import CircleHelix, DiamondHelix, LQRGains, PDGains, Scenario, Vehicle
from quadsim.controllers.lqr import INPUT_UNITS

log = logging.getLogger(__name__)

TRAJECTORIES = {"Diamond helix": "diamond", "Circle helix": "circle"}
CONTROLLERS = {"PD": "pd", "LQR": "lqr"}
START_STOP_OWN = "trajectory's own"
START_STOP_REPORT = "report: (0,0,0) → (1,0,0)"
START_STOP_CUSTOM = "custom"
START_STOP = (START_STOP_OWN, START_STOP_REPORT, START_STOP_CUSTOM)
REPORT_START, REPORT_STOP = (0.0, 0.0, 0.0), (1.0, 0.0, 0.0)

# PD sliders: (field, index, label, max, step ≈ max/200). Report Table 1 defaults come from PDGains().
PD_SLIDERS = (
    [("kp_pos", i, f"Kp {a}", 60.0, 0.25) for i, a in enumerate("xyz")]
    + [("kd_pos", i, f"Kd {a}", 40.0, 0.2) for i, a in enumerate("xyz")]
    + [("kp_att", i, f"Kp {a}", 5000.0, 25.0) for i, a in enumerate(("roll", "pitch", "yaw"))]
    + [("kd_att", i, f"Kd {a}", 400.0, 2.0) for i, a in enumerate(("roll", "pitch", "yaw"))]
)
LINKED = (("kp_att", 0, 1), ("kd_att", 0, 1))  # roll ↔ pitch
Q_NAMES = ("x", "y", "z", "vx", "vy", "vz", "roll", "pitch", "yaw", "p", "q", "r")
R_NAMES = ("F", "M1", "M2", "M3")
Q_LOG_RANGE = (-3.0, 6.0)
R_LOG_RANGE = (-8.0, 3.0)
LOG_STEP = 0.05  # 1/180 to 1/220 of the log ranges
WEIGHT_MAX = 1e12  # LQR weights in (1e-12, 1e12): Q ≥ 0, R ≥ 1e-12 (a smaller R is numerically singular)
GAIN_MAX = 1e6  # PD gains: typed or loaded values beyond are refused

LQR_PRESETS = {"report (Table 2)": "report", "tuned": "tuned"}

# App limits of the number inputs: (min, max). Checked by the guard and by scenario().
DURATION_RANGE_S = (0.5, 120.0)
SIZE_MAX_M = 20.0  # radius, height, length, corner magnitudes
POINT_MAX_M = 50.0  # custom start / stop coordinates


def nice_ceil(x: float) -> float:
    """Smallest value of the 1-2-5 series (…, 1, 2, 5, 10, 20, …) that is >= x > 0."""
    k = math.floor(math.log10(x))
    for m in (1.0, 2.0, 5.0, 10.0):
        v = m * 10.0**k
        if v >= x * (1.0 - 1e-12):
            return float(f"{v:.12g}")
    return 10.0 ** (k + 1)  # pragma: no cover - m = 10 always qualifies


def check_limit(name: str, value, lo: float, hi: float, unit: str) -> None:
    """ValueError naming `name` if value is a finite number outside [lo, hi] (anything else is
    left to quadsim's own checks, which also name the field)."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        return
    if not math.isfinite(v):
        return
    if lo == -hi and not -hi <= v <= hi:
        raise ValueError(f"{name}: must be within ±{hi:g} {unit} in the app, got {v:g}")
    if v > hi:
        raise ValueError(f"{name}: must be ≤ {hi:g} {unit} in the app, got {v:g}")
    if v < lo:
        raise ValueError(f"{name}: must be ≥ {lo:g} {unit} in the app, got {v:g}")


def sig3(x: float) -> float:
    """x rounded to 3 significant digits."""
    if x == 0.0 or not math.isfinite(x):
        return x
    return float(f"{x:.3g}")


def fmt_weight(x: float) -> str:
    """A weight for display: 3 significant digits, short exponent form outside [0.01, 1e5)."""
    if x == 0.0 or not math.isfinite(x) or 0.01 <= abs(x) < 1e5:
        return f"{sig3(x):g}"
    mant, exp = f"{x:.2e}".split("e")
    return f"{mant.rstrip('0').rstrip('.')}e{int(exp)}"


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


def check_gains(gains: PDGains | LQRGains) -> None:
    """ValueError naming the field if gains lie beyond the app's limits (GAIN_MAX, WEIGHT_MAX)."""
    if isinstance(gains, PDGains):
        for field in ("kp_pos", "kd_pos", "kp_att", "kd_att"):
            for i, x in enumerate(getattr(gains, field)):
                if x > GAIN_MAX:
                    raise ValueError(f"gains.pd.{field}[{i}]: must be ≤ {GAIN_MAX:g} in the app, got {x:g}")
        return
    for kind, vals, lo in (("q_diag", gains.q_diag, 0.0), ("r_diag", gains.r_diag, 1.0 / WEIGHT_MAX)):
        for i, x in enumerate(vals):
            if not lo <= x <= WEIGHT_MAX:
                raise ValueError(f"gains.lqr.{kind}[{i}]: must be within [{lo:g}, {WEIGHT_MAX:g}] in the app, "
                                 f"got {x:g}")


class Panel:
    """Widgets of one tab (added through `gui`, a `client.gui`) → `Scenario`.

    on_change(): the scenario may have changed (the session reruns). on_reject(field, text): a
    typed value was refused (the session names it in its error line; nothing changes)."""

    def __init__(self, gui, *, on_change: Callable[[], None], order: float = 10.0,
                 on_reject: Callable[[str, str], None] | None = None):
        self._gui = gui
        self._on_change = on_change
        self._on_reject = on_reject or (lambda field, text: None)
        self._local = threading.local()  # per thread: the mute counter (see `muted`)
        self._text_seq: dict[tuple[str, int], int] = {}  # weight box → edits seen (for the write-back)
        self._lock = threading.RLock()  # held while gains are written and while the widgets are read
        self.vehicle = Vehicle()  # the app flies the default vehicle
        self.limits: dict[str, tuple] = {}  # widget uuid -> (lo, hi), for the input guard
        report = LQRGains()
        self._q, self._r = list(report.q_diag), list(report.r_diag)
        self._q_set = [0.0] * 12  # slider values last written by us (to detect user moves)
        self._r_set = [0.0] * 4
        self._units = report.input_units
        self._unit_memo: tuple | None = None  # the last units switch: (from units, R before, R after)
        self.loaded: dict[str, tuple[str, PDGains | LQRGains]] = {}  # controller -> (file name, gains)

        d, c = DiamondHelix(), CircleHelix()
        with gui.add_folder("Trajectory", order=order + 1):
            self.trajectory = gui.add_dropdown("Trajectory", tuple(TRAJECTORIES), initial_value="Diamond helix",
                                               hint="reference trajectory (report §1)")
            self.duration = self._number("Duration [s]", d.duration_s, DURATION_RANGE_S, 0.1,
                                         hint="time to fly the helix; it then holds its final point")
            size = (-SIZE_MAX_M, SIZE_MAX_M)
            self.radius = self._number("Radius [m]", c.radius_m, (0.0, SIZE_MAX_M), 0.01, visible=False)
            self.height = self._number("Height [m]", c.height_m, size, 0.01, visible=False)
            self.length = self._number("Length x [m]", d.length_m, size, 0.01, hint="distance flown along x")
            self.corner = self._number("Corner [m]", d.corner_m, (0.0, SIZE_MAX_M), 0.01,
                                       hint="half-diagonal of the diamond in (y, z); report: √2")
            self.start_stop = gui.add_dropdown("Start / stop", START_STOP, initial_value=START_STOP_OWN,
                                               hint="start point and goal; the report's circle run used "
                                                    "the diamond's (0,0,0) → (1,0,0)")
            self.start = gui.add_vector3("Start [m]", REPORT_START, step=0.01, visible=False)
            self.stop = gui.add_vector3("Stop [m]", REPORT_STOP, step=0.01, visible=False)
            for h in (self.start, self.stop):
                self.limits[h._impl.uuid] = ((-POINT_MAX_M,) * 3, (POINT_MAX_M,) * 3)

        self.world = DisturbancePanel(gui, on_change=self._changed, muted=self.muted, order=order + 2)
        self.limits.update(self.world.limits)

        with gui.add_folder("Controller", order=order):
            self.controller = gui.add_dropdown("Controller", tuple(CONTROLLERS), initial_value="PD")
            self.pd_folder = gui.add_folder("PD gains: report Table 1")
            with self.pd_folder:
                self.link = gui.add_checkbox("Link roll & pitch", True,
                                             hint="roll and pitch attitude gains move together")
                self.pd_sliders = {}
                pd = PDGains()
                for field, i, label, vmax, step in PD_SLIDERS:
                    self.pd_sliders[(field, i)] = gui.add_slider(label, 0.0, vmax, step, getattr(pd, field)[i])
                self.pd_reset = gui.add_button("Reset to Table 1", hint="the report's Table 1 gains")
                self.pd_revert = gui.add_button("Revert to loaded file", visible=False)
            self.lqr_folder = gui.add_folder("LQR weights: report (Table 2)", visible=False)
            with self.lqr_folder:
                self.lqr_preset = gui.add_button_group("Preset", tuple(LQR_PRESETS),
                                                       hint="report: Table 2; tuned: acceleration units + "
                                                            "feedforward")
                self.lqr_revert = gui.add_button("Revert to loaded file", visible=False)
                self.input_units = gui.add_dropdown("Input units", INPUT_UNITS, initial_value="physical",
                                                    hint="physical: R weighs N, N·m (report); acceleration: "
                                                         "R weighs m/s², rad/s². Switching rescales R, so "
                                                         "the design (K) stays the same")
                self.feedforward = gui.add_checkbox("Feedforward", False,
                                                    hint="add the trajectory's acceleration to the law")
                gui.add_markdown("<small>Type a weight in its box (2000, 1e-5), or drag the log₁₀ "
                                 "slider below it.</small>")
                self.q_texts, self.q_sliders = [], []
                with gui.add_folder("Q (state weights)"):
                    for i, name in enumerate(Q_NAMES):
                        self.q_texts.append(gui.add_text(f"Q {name}", weight_text(self._q[i])))
                        self.q_sliders.append(gui.add_slider(f"log₁₀ Q {name}", *Q_LOG_RANGE, LOG_STEP,
                                                             self._log_slider(self._q[i], Q_LOG_RANGE)))
                self.r_texts, self.r_sliders = [], []
                with gui.add_folder("R (input weights)"):
                    for i, name in enumerate(R_NAMES):
                        self.r_texts.append(gui.add_text(f"R {name}", weight_text(self._r[i])))
                        self.r_sliders.append(gui.add_slider(f"log₁₀ R {name}", *R_LOG_RANGE, LOG_STEP,
                                                             self._log_slider(self._r[i], R_LOG_RANGE)))
        self._q_set = [s.value for s in self.q_sliders]
        self._r_set = [s.value for s in self.r_sliders]
        # A slider's number box takes any value up to the app limit: one typed beyond the slider's
        # range widens the range (the browser would otherwise clamp it to the end on blur).
        for h in self.pd_sliders.values():
            self.limits[h._impl.uuid] = (0.0, GAIN_MAX)
            h.on_update(lambda _e, h=h: self._widen(h, float(h.value), nice_ceil))
        lg = math.log10(WEIGHT_MAX)
        for h in (*self.q_sliders, *self.r_sliders):
            self.limits[h._impl.uuid] = (-lg, lg)
            h.on_update(lambda _e, h=h: self._widen(h, float(h.value), math.ceil))

        # Wiring: every scenario input reruns the simulation.
        linked = {(f, i) for f, a, b in LINKED for i in (a, b)}
        for h in (self.duration, self.radius, self.height, self.length, self.corner, self.start, self.stop,
                  self.feedforward, *(h for k, h in self.pd_sliders.items() if k not in linked)):
            h.on_update(lambda _e: self._changed())
        for field, a, b in LINKED:
            for i, j in ((a, b), (b, a)):
                self.pd_sliders[(field, i)].on_update(lambda _e, f=field, i=i, j=j: self._linked_moved(f, i, j))
        self.link.on_update(self._link_toggled)
        self.trajectory.on_update(self._trajectory_changed)
        self.start_stop.on_update(self._start_stop_changed)
        self.controller.on_update(self._controller_changed)
        self.input_units.on_update(self._units_changed)
        for s in (*self.q_sliders, *self.r_sliders):
            s.on_update(self._weight_moved)
        for kind, texts in (("Q", self.q_texts), ("R", self.r_texts)):
            for i, t in enumerate(texts):
                t.on_update(lambda _e, k=kind, i=i: self._weight_typed(k, i))
        self.pd_reset.on_click(lambda _e: self.set_gains(PDGains()))
        self.pd_revert.on_click(lambda _e: self._revert("pd"))
        self.lqr_revert.on_click(lambda _e: self._revert("lqr"))
        self.lqr_preset.on_click(self._preset_clicked)

    def _number(self, label: str, value: float, limits: tuple[float, float], step: float, **kw):
        """A number input without browser min/max; its app limits go to `limits` (the guard's)."""
        h = self._gui.add_number(label, value, step=step, **kw)
        self.limits[h._impl.uuid] = limits
        return h

    # ---- reading ---------------------------------------------------------------------------------

    @property
    def controller_name(self) -> str:
        return CONTROLLERS[self.controller.value]

    @property
    def trajectory_name(self) -> str:
        return TRAJECTORIES[self.trajectory.value]

    def trajectory_obj(self):
        """The trajectory the inputs describe (ValueError naming the field, app limits included)."""
        duration = self.duration.value
        check_limit("trajectory.duration_s", duration, *DURATION_RANGE_S, "s")
        if self.trajectory_name == "circle":
            radius, height = self.radius.value, self.height.value
            check_limit("trajectory.radius_m", radius, -SIZE_MAX_M, SIZE_MAX_M, "m")
            check_limit("trajectory.height_m", height, -SIZE_MAX_M, SIZE_MAX_M, "m")
            return CircleHelix(radius_m=radius, height_m=height, duration_s=duration)
        length, corner = self.length.value, self.corner.value
        check_limit("trajectory.length_m", length, -SIZE_MAX_M, SIZE_MAX_M, "m")
        check_limit("trajectory.corner_m", corner, -SIZE_MAX_M, SIZE_MAX_M, "m")
        return DiamondHelix(length_m=length, corner_m=corner, duration_s=duration)

    def gains(self) -> PDGains | LQRGains:
        with self._lock:
            if self.controller_name == "pd":
                return self._pd_gains()
            self._sync_weights()
            return self._lqr_gains()

    def _pd_gains(self) -> PDGains:
        vals = {f: [0.0, 0.0, 0.0] for f in ("kp_pos", "kd_pos", "kp_att", "kd_att")}
        for (field, i), h in self.pd_sliders.items():
            vals[field][i] = h.value
        return PDGains(**vals)

    def _lqr_gains(self) -> LQRGains:
        return LQRGains(q_diag=tuple(self._q), r_diag=tuple(self._r), input_units=self.input_units.value,
                        feedforward=bool(self.feedforward.value))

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
        return Scenario(trajectory=traj, controller=gains, vehicle=plant, model=model, start_m=start, stop_m=stop,
                        disturbance=disturbance)

    def preset_name(self, controller: str | None = None) -> str:
        """What the gains of `controller` (default: the selected one) are: a preset's name, the
        loaded file's, or "modified"."""
        with self._lock:
            name = controller or self.controller_name
            if name == "pd":
                g = self._pd_gains()
                known = [("report Table 1", PDGains())]
            else:
                self._sync_weights()
                g = self._lqr_gains()
                known = [(label, LQRGains.preset(p)) for label, p in LQR_PRESETS.items()]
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

    def set_gains(self, gains: PDGains | LQRGains, *, notify: bool = True) -> None:
        """Show `gains` (switching the controller if needed) and rerun once. Only a value beyond
        its slider's range changes the range (widened to the next 1-2-5 step, never clamped);
        presets fit the default ranges, so a reset changes none."""
        check_gains(gains)
        with self._lock, self.muted():
            if isinstance(gains, PDGains):
                for (field, i), h in self.pd_sliders.items():
                    v = float(getattr(gains, field)[i])
                    self._widen(h, v, nice_ceil)
                    h.value = v
                if gains.kp_att[0] != gains.kp_att[1] or gains.kd_att[0] != gains.kd_att[1]:
                    self.link.value = False  # a file with unequal roll and pitch gains unlinks them
                self.controller.value = "PD"
            else:
                self._show_weights(list(gains.q_diag), list(gains.r_diag))
                self._units = gains.input_units  # first: the units callback must not rescale these weights
                self.input_units.value = gains.input_units
                self.feedforward.value = bool(gains.feedforward)
                self.controller.value = "LQR"
            self._show_controller()
        if notify:
            self._changed()

    def load_gains(self, gains: PDGains | LQRGains, name: str = "file") -> None:
        """A loaded gains file: shown, rerun, and what "Revert to loaded file" returns to."""
        with self._lock:
            self.loaded[gains.name] = (name, gains)
            (self.pd_revert if gains.name == "pd" else self.lqr_revert).visible = True
        self.set_gains(gains)

    def load_scenario(self, sc: Scenario, name: str = "file") -> None:
        """Show a whole scenario (an exported summary.json): trajectory, its parameters, start/stop
        and gains, then rerun once. ValueError naming the field if the app cannot show it exactly
        (it flies the two helices with the default vehicle and configuration)."""
        label = {v: k for k, v in TRAJECTORIES.items()}.get(sc.trajectory.name)
        if label is None:
            raise ValueError(f"scenario.trajectory: the app flies the diamond and circle helices, not "
                             f"{sc.trajectory.name!r}; fly it with `quadsim run --scenario`")
        errors = {"mass_pct": 0.0, "inertia_pct": 0.0}
        if sc.model is not None:
            errors = {"mass_pct": round(100.0 * (sc.vehicle.mass_kg / sc.model.mass_kg - 1.0), 9),
                      "inertia_pct": round(100.0 * (sc.vehicle.inertia_kgm2[0] / sc.model.inertia_kgm2[0] - 1.0), 9)}
        nominal = sc.model if sc.model is not None else sc.vehicle
        if nominal != self.vehicle or (sc.model is not None and sc.vehicle != nominal.with_errors(**errors)):
            raise ValueError("scenario.vehicle: the app flies the default Crazyflie (with mass and inertia errors at "
                             "most); fly this vehicle with `quadsim run --scenario`")
        if sc.config != quadsim.SimConfig():
            raise ValueError("scenario.config: the app uses the default rates and limits; fly this configuration "
                             "with `quadsim run --scenario`")
        t = sc.trajectory
        fields = ("radius_m", "height_m") if t.name == "circle" else ("length_m", "corner_m")
        shown = type(t)(duration_s=t.duration_s, **{f: getattr(t, f) for f in fields})
        if shown != t:
            raise ValueError(f"scenario.trajectory: the app shows only duration_s, {', '.join(fields)}; this "
                             f"file sets others ({t}); fly it with `quadsim run --scenario`")
        check_limit("scenario.trajectory.duration_s", t.duration_s, *DURATION_RANGE_S, "s")
        for f in fields:
            check_limit(f"scenario.trajectory.{f}", getattr(t, f), -SIZE_MAX_M, SIZE_MAX_M, "m")
        check_gains(sc.controller)
        d = sc.disturbance
        if d.turbulence is not None and d.turbulence != quadsim.Turbulence(d.turbulence.severity):
            raise ValueError("scenario.disturbance.turbulence: the app sets only the severity; fly this one with "
                             "`quadsim run --scenario`")
        if sc.start_m is None and sc.stop_m is None:
            mode = START_STOP_OWN
        elif sc.start == REPORT_START and sc.stop == REPORT_STOP:
            mode = START_STOP_REPORT
        else:
            mode = START_STOP_CUSTOM
            for name, point in (("scenario.start_m", sc.start), ("scenario.stop_m", sc.stop)):
                for i, x in enumerate(point):
                    check_limit(f"{name}[{i}]", x, -POINT_MAX_M, POINT_MAX_M, "m")
        with self._lock, self.muted():
            self.trajectory.value = label
            self.duration.value = t.duration_s
            for f in fields:
                getattr(self, f.removesuffix("_m")).value = getattr(t, f)
            self.start_stop.value = mode
            if mode == START_STOP_CUSTOM:
                self.start.value, self.stop.value = tuple(sc.start), tuple(sc.stop)
            circle = t.name == "circle"
            self.radius.visible = self.height.visible = circle
            self.length.visible = self.corner.visible = not circle
            self.start.visible = self.stop.visible = mode == START_STOP_CUSTOM
            self.world.show(d)
            self.world.mass_error.value = errors["mass_pct"]
            self.world.inertia_error.value = errors["inertia_pct"]
            self.world.preset.value = CUSTOM_WORLD
            self.world.refresh_label()
        self.load_gains(sc.controller, name)

    def _show_weights(self, q: list[float], r: list[float]) -> None:
        """Write exact weights into the boxes and sliders (widening a log range to whole decades to
        cover a weight beyond it). Call with the lock held and muted."""
        self._q, self._r = list(q), list(r)
        for vals, sets, sliders, texts, rng in ((self._q, self._q_set, self.q_sliders, self.q_texts, Q_LOG_RANGE),
                                               (self._r, self._r_set, self.r_sliders, self.r_texts, R_LOG_RANGE)):
            for i, s in enumerate(sliders):
                lo, hi = self._log_range(vals[i], (min(rng[0], s.min), max(rng[1], s.max)))
                if (s.min, s.max) != (lo, hi):
                    s.min, s.max = lo, hi
                # _set first: a reader must never see the new slider value as a user move.
                sets[i] = self._log_slider(vals[i], (lo, hi))
                s.value = sets[i]
                texts[i].value = weight_text(vals[i])

    # ---- callbacks -------------------------------------------------------------------------------

    def _widen(self, h, v: float, up: Callable[[float], float]) -> None:
        """Widen slider h to cover v: its max to up(v) (nice_ceil for gains, whole decades for log
        weights), its min down to the decade. Called before a value beyond the range is written, so
        the browser never sees a value outside its slider, and after one was typed."""
        with self._lock:
            if v > h.max:
                h.max = float(up(v))
            elif v < h.min:
                h.min = float(math.floor(v))

    def _changed(self) -> None:
        if self._mute == 0:
            self._on_change()

    def refresh_labels(self) -> None:
        """Folder headings name the preset the gains equal, or say "modified"."""
        with self._lock:
            pd, lqr = f"PD gains: {self.preset_name('pd')}", f"LQR weights: {self.preset_name('lqr')}"
            if self.pd_folder.label != pd:
                self.pd_folder.label = pd
            if self.lqr_folder.label != lqr:
                self.lqr_folder.label = lqr

    def _trajectory_changed(self, _e=None) -> None:
        circle = self.trajectory_name == "circle"
        self.radius.visible = self.height.visible = circle
        self.length.visible = self.corner.visible = not circle
        self._changed()

    def _start_stop_changed(self, _e=None) -> None:
        custom = self.start_stop.value == START_STOP_CUSTOM
        self.start.visible = self.stop.visible = custom
        self._changed()

    def _show_controller(self) -> None:
        pd = self.controller_name == "pd"
        self.pd_folder.visible = pd
        self.lqr_folder.visible = not pd

    def _controller_changed(self, _e=None) -> None:
        self._show_controller()
        self._changed()

    def _linked_moved(self, field: str, i: int, j: int) -> None:
        """Roll ↔ pitch: with the link on, a user move of one sets the other; then one rerun."""
        if self._mute:
            return
        if self.link.value:
            self._copy_gain(field, i, j)
        self._changed()

    def _link_toggled(self, _e=None) -> None:
        if not self.link.value:
            return
        for field, a, b in LINKED:  # linking copies roll onto pitch
            self._copy_gain(field, a, b)
        self._changed()

    def _copy_gain(self, field: str, i: int, j: int) -> None:
        """Slider (field, j) takes the value of (field, i) (its range widened if needed), muted."""
        with self._lock, self.muted():
            src, dst = self.pd_sliders[(field, i)], self.pd_sliders[(field, j)]
            if dst.value != src.value:
                if src.value > dst.max:
                    dst.max = src.max
                dst.value = src.value

    def _units_changed(self, _e=None) -> None:
        with self._lock:
            new = self.input_units.value
            if new == self._units:
                return
            self._sync_weights()
            back = self._unit_memo
            if back is not None and back[0] == new and back[2] == tuple(self._r):
                r = back[1]  # switched back with no edit in between: the exact weights from before
            else:
                r = rescale_r(self._r, self.vehicle, self._units, new)
            self._unit_memo = (self._units, tuple(self._r), tuple(r))  # (old units, old R, new R)
            self._units = new
            with self.muted():
                self._show_weights(self._q, list(r))
        self._changed()

    def _weight_moved(self, _e=None) -> None:
        with self._lock:
            if self._mute:
                return
            self._sync_weights()
        self._changed()

    def _weight_typed(self, kind: str, i: int) -> None:
        if self._mute:
            return
        texts, vals = (self.q_texts, self._q) if kind == "Q" else (self.r_texts, self._r)
        names = Q_NAMES if kind == "Q" else R_NAMES
        with self._lock:
            seq = self._text_seq[(kind, i)] = self._text_seq.get((kind, i), 0) + 1
            try:
                x = parse_weight(texts[i].value, positive=kind == "R")
            except ValueError as exc:
                problem, kept = str(exc), weight_text(vals[i])
                x = None
        if x is None:
            field = f"{kind} {names[i]}"
            log.warning("rejected %s = %s: %s", field, short(texts[i].value), problem)
            self._on_reject(field, f"rejected: {problem}; the weight stays {kept}")
            # Once the typing pauses, the box shows the weight the run uses again.
            timer = threading.Timer(TYPING_PAUSE_S, self._restore_text, (kind, i, seq))
            timer.daemon = True
            timer.start()
            return
        with self._lock:
            if x == vals[i]:
                return
            self._sync_weights()
            vals[i] = x
            with self.muted():
                self._show_weights(self._q, self._r)
        self._changed()

    def _restore_text(self, kind: str, i: int, seq: int) -> None:
        """Write the weight back into box i of kind if nothing was typed there since `seq`."""
        with self._lock:
            if self._text_seq.get((kind, i)) != seq:
                return
            texts, vals = (self.q_texts, self._q) if kind == "Q" else (self.r_texts, self._r)
            try:
                with self.muted():
                    texts[i].value = weight_text(vals[i])
            except Exception as exc:  # the tab may be gone
                log.warning("could not restore %s %d: %s", kind, i, exc)

    def _sync_weights(self) -> None:
        """Adopt slider positions the user (or a test) moved since we last wrote them."""
        for vals, sets, sliders, texts in ((self._q, self._q_set, self.q_sliders, self.q_texts),
                                           (self._r, self._r_set, self.r_sliders, self.r_texts)):
            for i, s in enumerate(sliders):
                v = s.value
                if v != sets[i]:
                    sets[i] = v
                    vals[i] = sig3(10.0 ** float(v))  # the guard keeps v finite and in range
                    with self.muted():
                        texts[i].value = weight_text(vals[i])

    def _preset_clicked(self, event) -> None:
        self.set_gains(LQRGains.preset(LQR_PRESETS[event.target.value]))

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
