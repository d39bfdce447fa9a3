"""Control panel: the widgets of one browser tab, read into an immutable `quadsim.Scenario`.

The panel never simulates. Every input calls `on_change()` (the session hands the scenario to its
runner); `scenario()` reads the widgets and raises `ValueError` naming the bad field. Bulk updates
(presets, a loaded gains file) are made under `muted()` and end in one `on_change()`.

LQR weights sit on logarithmic sliders: the slider holds log10(value), its label shows the value.
The exact weights are kept beside the sliders (`_q`, `_r`), so a preset or a loaded file is simulated
with exactly its numbers; a weight the user drags is rounded to 3 significant digits. A loaded value
beyond a slider's range widens that slider (PD: max raised to the next 1-2-5 step; LQR: the log range
extended to whole decades), so nothing is drawn at the slider's end or clamped by a later drag.

Number inputs carry app limits (APP_LIMITS: a 1e6 s duration would take gigabytes to simulate and
draw); the browser enforces them as min/max, and `scenario()` checks them again, naming the field.
One re-entrant lock (`_lock`) is held while gains are written (`set_gains`) and while the widgets
are read (`gains()`, `scenario()`), so a read on another callback thread never sees half a load.
"""

from __future__ import annotations

import contextlib
import math
import threading
from collections.abc import Callable

import quadsim
from quadsim import CircleHelix, DiamondHelix, LQRGains, PDGains, Scenario
from quadsim.controllers.lqr import INPUT_UNITS

TRAJECTORIES = {"Diamond helix": "diamond", "Circle helix": "circle"}
CONTROLLERS = {"PD": "pd", "LQR": "lqr"}
START_STOP_OWN = "trajectory's own"
START_STOP_REPORT = "report: (0,0,0) → (1,0,0)"
START_STOP_CUSTOM = "custom"
START_STOP = (START_STOP_OWN, START_STOP_REPORT, START_STOP_CUSTOM)
REPORT_START, REPORT_STOP = (0.0, 0.0, 0.0), (1.0, 0.0, 0.0)

# PD sliders: (field, index, label, max, step). Report Table 1 defaults come from PDGains().
PD_SLIDERS = (
    [("kp_pos", i, f"Kp {a}", 60.0, 0.01) for i, a in enumerate("xyz")]
    + [("kd_pos", i, f"Kd {a}", 40.0, 0.01) for i, a in enumerate("xyz")]
    + [("kp_att", i, f"Kp {a}", 5000.0, 1.0) for i, a in enumerate(("roll", "pitch", "yaw"))]
    + [("kd_att", i, f"Kd {a}", 400.0, 0.1) for i, a in enumerate(("roll", "pitch", "yaw"))]
)
Q_NAMES = ("x", "y", "z", "vx", "vy", "vz", "roll", "pitch", "yaw", "p", "q", "r")
R_NAMES = ("F", "M1", "M2", "M3")
Q_LOG_RANGE = (-3.0, 6.0)
R_LOG_RANGE = (-8.0, 3.0)
LOG_STEP = 0.01

# App limits of the number inputs: (min, max). Enforced by the browser and checked by scenario().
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
    """A weight for a slider label: 3 significant digits, short exponent form outside [0.01, 1e5)."""
    if x == 0.0 or not math.isfinite(x) or 0.01 <= abs(x) < 1e5:
        return f"{sig3(x):g}"
    mant, exp = f"{x:.2e}".split("e")
    return f"{mant.rstrip('0').rstrip('.')}e{int(exp)}"


class Panel:
    """Widgets of one tab (added through `gui`, a `client.gui`) → `Scenario`."""

    def __init__(self, gui, *, on_change: Callable[[], None], order: float = 10.0):
        self._gui = gui
        self._on_change = on_change
        self._mute = 0
        self._mute_lock = threading.Lock()
        self._lock = threading.RLock()  # held while gains are written and while the widgets are read
        self._q = list(quadsim.LQRGains().q_diag)
        self._r = list(quadsim.LQRGains().r_diag)
        self._q_set = [0.0] * 12  # slider values last written by us (to detect user moves)
        self._r_set = [0.0] * 4
        self._lqr_preset: LQRGains = LQRGains()  # what "reset" returns to
        self._pd_preset: PDGains = PDGains()

        d, c = DiamondHelix(), CircleHelix()
        with gui.add_folder("Trajectory", order=order + 1):
            self.trajectory = gui.add_dropdown("Trajectory", tuple(TRAJECTORIES), initial_value="Diamond helix",
                                               hint="reference trajectory (report §1)")
            self.duration = gui.add_number("Duration [s]", d.duration_s, min=DURATION_RANGE_S[0],
                                           max=DURATION_RANGE_S[1], step=0.1,
                                           hint="time to fly the helix; it then holds its final point")
            self.radius = gui.add_number("Radius [m]", c.radius_m, min=0.0, max=SIZE_MAX_M, step=0.01,
                                         visible=False)
            self.height = gui.add_number("Height [m]", c.height_m, min=-SIZE_MAX_M, max=SIZE_MAX_M, step=0.01,
                                         visible=False)
            self.length = gui.add_number("Length x [m]", d.length_m, min=-SIZE_MAX_M, max=SIZE_MAX_M, step=0.01,
                                         hint="distance flown along x")
            self.corner = gui.add_number("Corner [m]", d.corner_m, min=0.0, max=SIZE_MAX_M, step=0.01,
                                         hint="half-diagonal of the diamond in (y, z); report: √2")
            self.start_stop = gui.add_dropdown("Start / stop", START_STOP, initial_value=START_STOP_OWN,
                                               hint="start point and goal; the report's circle run used "
                                                    "the diamond's (0,0,0) → (1,0,0)")
            lim = ((-POINT_MAX_M,) * 3, (POINT_MAX_M,) * 3)
            self.start = gui.add_vector3("Start [m]", REPORT_START, min=lim[0], max=lim[1], step=0.01,
                                         visible=False)
            self.stop = gui.add_vector3("Stop [m]", REPORT_STOP, min=lim[0], max=lim[1], step=0.01,
                                        visible=False)

        with gui.add_folder("Controller", order=order):
            self.controller = gui.add_dropdown("Controller", tuple(CONTROLLERS), initial_value="PD")
            self.pd_folder = gui.add_folder("PD gains (report Table 1)")
            with self.pd_folder:
                self.pd_sliders = {}
                self._pd_max = {}  # the slider's own maximum (a loaded gain may raise it)
                pd = PDGains()
                for field, i, label, vmax, step in PD_SLIDERS:
                    v = getattr(pd, field)[i]
                    self.pd_sliders[(field, i)] = gui.add_slider(label, 0.0, vmax, step, v)
                    self._pd_max[(field, i)] = vmax
                self.pd_reset = gui.add_button("Reset PD to report (Table 1)")
            self.lqr_folder = gui.add_folder("LQR weights", visible=False)
            with self.lqr_folder:
                self.lqr_preset = gui.add_button_group("Preset", ("report", "tuned", "reset"),
                                                       hint="report: Table 2; tuned: acceleration units + "
                                                            "feedforward; reset: undo slider edits since the "
                                                            "last preset or loaded file")
                self.input_units = gui.add_dropdown("Input units", INPUT_UNITS, initial_value="physical",
                                                    hint="physical: R weighs N, N·m (report); acceleration: "
                                                         "R weighs m/s², rad/s²")
                self.feedforward = gui.add_checkbox("Feedforward", False,
                                                    hint="add the trajectory's acceleration to the law")
                gui.add_markdown("<small>Sliders are log₁₀ of the weight; the label shows the weight.</small>")
                self.q_sliders = []
                with gui.add_folder("Q (state weights)"):
                    for i, name in enumerate(Q_NAMES):
                        self.q_sliders.append(gui.add_slider(f"Q {name} = {fmt_weight(self._q[i])}", *Q_LOG_RANGE,
                                                             LOG_STEP, self._log_slider(self._q[i], Q_LOG_RANGE)))
                self.r_sliders = []
                with gui.add_folder("R (input weights)"):
                    for i, name in enumerate(R_NAMES):
                        self.r_sliders.append(gui.add_slider(f"R {name} = {fmt_weight(self._r[i])}", *R_LOG_RANGE,
                                                             LOG_STEP, self._log_slider(self._r[i], R_LOG_RANGE)))
        self._q_set = [s.value for s in self.q_sliders]
        self._r_set = [s.value for s in self.r_sliders]

        # Wiring: every scenario input reruns the simulation.
        for h in (self.duration, self.radius, self.height, self.length, self.corner, self.start, self.stop,
                  self.input_units, self.feedforward, *self.pd_sliders.values()):
            h.on_update(lambda _e: self._changed())
        self.trajectory.on_update(self._trajectory_changed)
        self.start_stop.on_update(self._start_stop_changed)
        self.controller.on_update(self._controller_changed)
        for s in (*self.q_sliders, *self.r_sliders):
            s.on_update(self._weight_moved)
        self.pd_reset.on_click(lambda _e: self.set_gains(self._pd_preset))
        self.lqr_preset.on_click(self._preset_clicked)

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
                vals = {f: [0.0, 0.0, 0.0] for f in ("kp_pos", "kd_pos", "kp_att", "kd_att")}
                for (field, i), h in self.pd_sliders.items():
                    vals[field][i] = h.value
                return PDGains(**vals)
            self._sync_weights()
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
        return Scenario(trajectory=traj, controller=gains, start_m=start, stop_m=stop)

    # ---- writing ---------------------------------------------------------------------------------

    @contextlib.contextmanager
    def muted(self):
        """Widget writes inside do not call on_change (the caller calls it once afterwards)."""
        with self._mute_lock:
            self._mute += 1
        try:
            yield
        finally:
            with self._mute_lock:
                self._mute -= 1

    def set_gains(self, gains: PDGains | LQRGains, *, notify: bool = True) -> None:
        """Show `gains` (switching the controller if needed) and rerun once. A value beyond its
        slider's range widens the slider (never clamped)."""
        with self._lock, self.muted():
            if isinstance(gains, PDGains):
                for (field, i), h in self.pd_sliders.items():
                    v = float(getattr(gains, field)[i])
                    vmax = max(self._pd_max[(field, i)], nice_ceil(v) if v > 0.0 else 0.0)
                    if h.max != vmax:
                        h.max = vmax  # before the value: the browser never sees it beyond the range
                    h.value = v
                self.controller.value = "PD"
            else:
                self._q, self._r = list(gains.q_diag), list(gains.r_diag)
                for vals, sets, sliders, names, tag, rng in (
                        (self._q, self._q_set, self.q_sliders, Q_NAMES, "Q", Q_LOG_RANGE),
                        (self._r, self._r_set, self.r_sliders, R_NAMES, "R", R_LOG_RANGE)):
                    for i, s in enumerate(sliders):
                        lo, hi = self._log_range(vals[i], rng)
                        if (s.min, s.max) != (lo, hi):
                            s.min, s.max = lo, hi
                        # _set first: a reader must never see the new slider value as a user move.
                        sets[i] = self._log_slider(vals[i], (lo, hi))
                        s.value = sets[i]
                        s.label = f"{tag} {names[i]} = {fmt_weight(vals[i])}"
                self.input_units.value = gains.input_units
                self.feedforward.value = bool(gains.feedforward)
                self.controller.value = "LQR"
            self._show_controller()
        if notify:
            self._changed()

    def load_gains(self, gains: PDGains | LQRGains) -> None:
        """A loaded gains file: shown, rerun, and becomes what "reset" returns to."""
        if isinstance(gains, LQRGains):
            self._lqr_preset = gains
        else:
            self._pd_preset = gains
        self.set_gains(gains)

    # ---- callbacks -------------------------------------------------------------------------------

    def _changed(self) -> None:
        if self._mute == 0:
            self._on_change()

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

    def _weight_moved(self, _e=None) -> None:
        with self._lock:
            if self._mute:
                return
            self._sync_weights()
        self._changed()

    def _sync_weights(self) -> None:
        """Adopt slider positions the user (or a test) moved since we last wrote them."""
        for vals, sets, sliders, names, tag in ((self._q, self._q_set, self.q_sliders, Q_NAMES, "Q"),
                                                (self._r, self._r_set, self.r_sliders, R_NAMES, "R")):
            for i, s in enumerate(sliders):
                v = s.value
                if v != sets[i]:
                    sets[i] = v
                    vals[i] = sig3(10.0 ** float(v)) if math.isfinite(v) else v
                    s.label = f"{tag} {names[i]} = {fmt_weight(vals[i])}"

    def _preset_clicked(self, event) -> None:
        choice = event.target.value
        if choice == "report":
            self._lqr_preset = LQRGains.preset("report")
        elif choice == "tuned":
            self._lqr_preset = LQRGains.preset("tuned")
        self.set_gains(self._lqr_preset)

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
