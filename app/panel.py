"""Control panel: the widgets of one browser tab, read into an immutable `quadsim.Scenario`.

The panel never simulates. Every input calls `on_change()` (the session hands the scenario to its
runner); `scenario()` reads the widgets and raises `ValueError` naming the bad field. Bulk updates
(presets, a loaded gains file) are made under `muted()` and end in one `on_change()`.

LQR weights sit on logarithmic sliders: the slider holds log10(value), its label shows the value.
The exact weights are kept beside the sliders (`_q`, `_r`), so a preset or a loaded file is simulated
with exactly its numbers; a weight the user drags is rounded to 3 significant digits.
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
            self.duration = gui.add_number("Duration [s]", d.duration_s, step=0.1,
                                           hint="time to fly the helix; it then holds its final point")
            self.radius = gui.add_number("Radius [m]", c.radius_m, step=0.01, visible=False)
            self.height = gui.add_number("Height [m]", c.height_m, step=0.01, visible=False)
            self.length = gui.add_number("Length x [m]", d.length_m, step=0.01,
                                         hint="distance flown along x")
            self.corner = gui.add_number("Corner [m]", d.corner_m, step=0.01,
                                         hint="half-diagonal of the diamond in (y, z); report: √2")
            self.start_stop = gui.add_dropdown("Start / stop", START_STOP, initial_value=START_STOP_OWN,
                                               hint="start point and goal; the report's circle run used "
                                                    "the diamond's (0,0,0) → (1,0,0)")
            self.start = gui.add_vector3("Start [m]", REPORT_START, step=0.01, visible=False)
            self.stop = gui.add_vector3("Stop [m]", REPORT_STOP, step=0.01, visible=False)

        with gui.add_folder("Controller", order=order):
            self.controller = gui.add_dropdown("Controller", tuple(CONTROLLERS), initial_value="PD")
            self.pd_folder = gui.add_folder("PD gains (report Table 1)")
            with self.pd_folder:
                self.pd_sliders = {}
                pd = PDGains()
                for field, i, label, vmax, step in PD_SLIDERS:
                    v = getattr(pd, field)[i]
                    self.pd_sliders[(field, i)] = gui.add_slider(label, 0.0, vmax, step, v)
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
        for i, s in enumerate(self.q_sliders):
            s.on_update(lambda _e, i=i: self._weight_moved("q", i))
        for i, s in enumerate(self.r_sliders):
            s.on_update(lambda _e, i=i: self._weight_moved("r", i))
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
        if self.trajectory_name == "circle":
            return CircleHelix(radius_m=self.radius.value, height_m=self.height.value,
                               duration_s=self.duration.value)
        return DiamondHelix(length_m=self.length.value, corner_m=self.corner.value, duration_s=self.duration.value)

    def gains(self) -> PDGains | LQRGains:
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
        traj = self.trajectory_obj()
        gains = self.gains()
        mode = self.start_stop.value
        if mode == START_STOP_REPORT:
            start, stop = REPORT_START, REPORT_STOP
        elif mode == START_STOP_CUSTOM:
            start, stop = tuple(self.start.value), tuple(self.stop.value)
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
        """Show `gains` (switching the controller if needed) and rerun once."""
        with self.muted():
            if isinstance(gains, PDGains):
                for (field, i), h in self.pd_sliders.items():
                    h.value = float(getattr(gains, field)[i])
                self.controller.value = "PD"
            else:
                self._q, self._r = list(gains.q_diag), list(gains.r_diag)
                for i, s in enumerate(self.q_sliders):
                    s.value = self._q_set[i] = self._log_slider(self._q[i], Q_LOG_RANGE)
                    s.label = f"Q {Q_NAMES[i]} = {fmt_weight(self._q[i])}"
                for i, s in enumerate(self.r_sliders):
                    s.value = self._r_set[i] = self._log_slider(self._r[i], R_LOG_RANGE)
                    s.label = f"R {R_NAMES[i]} = {fmt_weight(self._r[i])}"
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

    def _weight_moved(self, which: str, i: int) -> None:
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
        if not (value > 0.0) or not math.isfinite(value):
            return rng[0]
        return min(max(math.log10(value), rng[0]), rng[1])
