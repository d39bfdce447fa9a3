"""The World folder of a tab ("Disturbances"): a preset and every value of the world the run flies
in (wind, gust, Dryden turbulence, sensor noise, latency, seed) and the plant's parameter errors
against the controller's model, read into a `quadsim.Disturbance` (`disturbance()`; the library's
record, `quadsim.model.disturbance`) and a (plant, model) pair (`vehicles()`).

The default is calm with a perfect model, so a tab's first view is still the report's run. Picking
a preset writes its values; editing any value makes the heading say "modified". Number inputs carry
no browser min/max (the browser would clamp silently); their app limits go to `limits` for the input
guard, and `disturbance()` checks them again, naming the field. changed(): a value changed (not
while `mute` is active on the writing thread)."""

from __future__ import annotations

import html
import math
from collections.abc import Callable

import quadsim
from quadsim.model.disturbance import PRESETS, W20_KT, Disturbance, Gust, Turbulence
from quadsim.model.fields import declared
from quadsim.model.vehicles import VEHICLES, name_of
from quadsim_app.limits import ERROR_MAX_PCT, LATENCY_MAX_MS, NOISE_MAX, WIND_MAX_MPS, check_limit
from quadsim_app.widgets import Mute, capitalised, number_input, show_number, vector_input

TURBULENCE = ("none", *W20_KT)


def _meta(cls, name: str):
    return next(f.metadata for f in declared(cls) if f.name == name)


def _label(cls, name: str, unit: str | None = None) -> str:
    """A widget's label from the record field's metadata: "Noise position σ [m]"."""
    m = _meta(cls, name)
    unit = m["unit"] if unit is None else unit
    text = capitalised(m["label"] or name)
    return f"{text} [{unit}]" if unit else text


def _doc(cls, name: str) -> str:
    """A widget's hint: the record field's doc."""
    return _meta(cls, name)["doc"]
CUSTOM = "custom"


WIND_LIMITS = ((-WIND_MAX_MPS,) * 3, (WIND_MAX_MPS,) * 3)
NOISE_STEP = 0.001


CUSTOM_VEHICLE = "custom"  # a loaded vehicle the catalogue does not hold
DEFAULT_VEHICLE = "report"


def vehicle_option(name: str) -> str:
    """A catalogue vehicle's dropdown entry: its name and title."""
    return f"{name}: {VEHICLES.entry(name).title}"


def rotor_note(vehicle: quadsim.Vehicle) -> str:
    """What the vehicle's rotors do, for the note under the dropdown: the identified rotors' time
    constant at hover (`quadsim.analysis.motor_tau_s`, what the analysis uses), or the report's
    instant motors or lag."""
    from quadsim.analysis import motor_tau_s

    tau_ms = 1e3 * motor_tau_s(vehicle)
    if vehicle.identified:
        return f"identified rotors: their own dynamics, τ ≈ {tau_ms:.0f} ms at hover (no motor-lag setting)"
    if vehicle.motor_lag_per_s is None:
        return "the report's rotors: instant motors"
    return f"the report's rotors with a first-order motor lag, τ = {tau_ms:.3g} ms"


class VehicleFolder:
    """The Vehicle folder of the World tab: a dropdown of the catalogue (`quadsim.model.vehicles`;
    the default `report`, the report's Crazyflie) and a note with the source of its numbers and
    what its rotors do. A loaded scenario whose vehicle is no catalogue entry adds "custom" (that
    vehicle). changed(): the choice changed (called muted too: the caller checks the mute)."""

    def __init__(self, gui, *, changed: Callable[[], None], order: float = 11.5):
        self._changed_cb = changed
        self._options = {vehicle_option(n): n for n in VEHICLES}
        self._custom: quadsim.Vehicle | None = None
        self.folder = gui.add_folder(f"Vehicle: {DEFAULT_VEHICLE}", order=order, expand_by_default=True)
        with self.folder:
            self.dropdown = gui.add_dropdown(
                "Vehicle", tuple(self._options), initial_value=vehicle_option(DEFAULT_VEHICLE),
                hint="the vehicle flown (and the controller's model of it): the report's Crazyflie or one "
                     "identified from flight data; the plant errors of Disturbances apply to any")
            self.note = gui.add_markdown(self._note())
        self.dropdown.on_update(lambda _e: self._picked())

    @property
    def name(self) -> str:
        """The chosen catalogue name, or "custom"."""
        return self._options.get(self.dropdown.value, CUSTOM_VEHICLE)

    def vehicle(self) -> quadsim.Vehicle:
        """The chosen vehicle (the nominal one: the controller's model)."""
        name = self.name
        if name == CUSTOM_VEHICLE:
            if self._custom is None:  # pragma: no cover - "custom" is offered only with its vehicle
                raise ValueError("vehicle: no custom vehicle loaded")
            return self._custom
        return VEHICLES.entry(name).vehicle

    def select(self, vehicle: quadsim.Vehicle) -> None:
        """Show `vehicle`: its catalogue entry, else "custom" holding it (the caller mutes)."""
        name = name_of(vehicle)
        if name is None:
            self._custom = vehicle
            options = (*(o for o in self._options), CUSTOM_VEHICLE)
            if tuple(self.dropdown.options) != options:
                self.dropdown.options = options
            value = CUSTOM_VEHICLE
        else:
            value = vehicle_option(name)
        if self.dropdown.value != value:
            self.dropdown.value = value
        self.refresh()

    def _note(self) -> str:
        name = self.name
        source = ("loaded from a file (not in the catalogue)" if name == CUSTOM_VEHICLE
                  else VEHICLES.entry(name).source)
        return (f"<small>Source: {html.escape(source)}.<br/>{html.escape(rotor_note(self.vehicle()))}</small>")

    def refresh(self) -> None:
        """Heading and note follow the choice."""
        label = f"Vehicle: {self.name}"
        if self.folder.label != label:
            self.folder.label = label
        note = self._note()
        if self.note.content != note:
            self.note.content = note

    def _picked(self) -> None:
        self.refresh()
        self._changed_cb()


class WorldFolder:
    """The Disturbances folder under `gui` → Disturbance and plant/model (module docstring)."""

    def __init__(self, gui, *, changed: Callable[[], None], mute: Mute | None = None, order: float = 12.0,
                 expand_by_default: bool = False):
        self._changed_cb = changed
        self._mute = mute or Mute()  # the panel's: bulk writes end in one changed()
        self.limits: dict[str, tuple] = {}
        calm = Disturbance()
        self.folder = gui.add_folder("Disturbances: calm", order=order, expand_by_default=expand_by_default)
        with self.folder:
            self.preset = gui.add_dropdown("Preset", (*PRESETS, CUSTOM), initial_value="calm",
                                           hint="calm: the report's perfect world; indoor: motion-capture "
                                                "estimate; outdoor: RTK-GNSS estimate and Dryden turbulence")
            self.wind = vector_input(gui, self.limits, _label(Disturbance, "wind_mps"), calm.wind_mps, WIND_LIMITS,
                                     0.1, hint=_doc(Disturbance, "wind_mps"))
            self.turbulence = gui.add_dropdown("Turbulence", TURBULENCE, initial_value="none",
                                               hint="Dryden, MIL-F-8785C low altitude: W20 = 15 / 30 / 45 kt")
            self.gust_on = gui.add_checkbox("Gust", False, hint=_doc(Disturbance, "gust").removesuffix(" (Gust)"))
            gust = Gust()
            self.gust_amp = vector_input(gui, self.limits, _label(Gust, "amplitude_mps"), gust.amplitude_mps,
                                         WIND_LIMITS, 0.1, visible=False, hint=_doc(Gust, "amplitude_mps"))
            self.gust_start = self._number(gui, _label(Gust, "start_s"), gust.start_s, (0.0, 600.0), 0.1,
                                           visible=False, hint=_doc(Gust, "start_s"))
            self.gust_length = self._number(gui, _label(Gust, "length_s"), gust.length_s, (0.01, 60.0), 0.1,
                                            visible=False, hint=_doc(Gust, "length_s"))
            self.noise = {name: self._number(gui, _label(Disturbance, name), 0.0, (0.0, NOISE_MAX[name]), NOISE_STEP,
                                             hint=_doc(Disturbance, name)) for name in NOISE_MAX}
            self.latency = self._number(gui, _label(Disturbance, "latency_s", unit="ms"), 0.0, (0.0, LATENCY_MAX_MS),
                                        1.0, hint=_doc(Disturbance, "latency_s").replace("physics steps", "ms"))
            self.pos_latency = self._number(gui, "Position latency [ms]", 0.0, (0.0, LATENCY_MAX_MS), 1.0,
                                            hint="the position source's (motion capture, GNSS) latency; "
                                                 "the latency above is the IMU's (attitude, rates)")
            self.pos_rate = self._number(gui, "Position rate [Hz]", 0.0, (0.0, 1000.0), 1.0,
                                         hint="the position source's update rate: its position and velocity are "
                                              "held in between (0: every controller update)")
            self.seed = self._number(gui, _label(Disturbance, "seed"), calm.seed, (0, 2**31 - 1), 1,
                                     hint=_doc(Disturbance, "seed"))
            self.mass_error = self._number(gui, "Mass error [%]", 0.0, (-ERROR_MAX_PCT, ERROR_MAX_PCT), 1.0,
                                           hint="the plant's mass is (1 + %/100) × the controller's model's")
            self.inertia_error = self._number(gui, "Inertia error [%]", 0.0, (-ERROR_MAX_PCT, ERROR_MAX_PCT), 1.0)
        self.inputs = (self.wind, self.turbulence, self.gust_on, self.gust_amp, self.gust_start, self.gust_length,
                       *self.noise.values(), self.latency, self.pos_latency, self.pos_rate, self.seed,
                       self.mass_error, self.inertia_error)
        for h in self.inputs:
            h.on_update(lambda _e: self._edited())
        self.preset.on_update(lambda _e: self._preset_picked())

    def _number(self, gui, label, value, limits, step, **kw):
        return number_input(gui, self.limits, label, value, limits, step, **kw)

    # ---- reading ---------------------------------------------------------------------------------

    def disturbance(self) -> Disturbance:
        """The Disturbance the widgets describe (ValueError naming the field otherwise)."""
        for i, w in enumerate(self.wind.value):
            check_limit(f"disturbance.wind_mps[{i}]", w, -WIND_MAX_MPS, WIND_MAX_MPS, "m/s")
        gust = None
        if self.gust_on.value:
            for i, w in enumerate(self.gust_amp.value):
                check_limit(f"disturbance.gust.amplitude_mps[{i}]", w, -WIND_MAX_MPS, WIND_MAX_MPS, "m/s")
            gust = Gust(amplitude_mps=tuple(self.gust_amp.value), start_s=self.gust_start.value,
                        length_s=self.gust_length.value)
        noise = {}
        for name, h in self.noise.items():
            check_limit(f"disturbance.{name}", h.value, 0.0, NOISE_MAX[name], "")
            noise[name] = h.value
        check_limit("disturbance.latency_ms", self.latency.value, 0.0, LATENCY_MAX_MS, "ms")
        latency_ms = float(self.latency.value)
        if latency_ms != round(latency_ms):
            raise ValueError(f"disturbance.latency_ms: must be a whole number of ms, got {latency_ms:g}")
        check_limit("disturbance.position_latency_ms", self.pos_latency.value, 0.0, LATENCY_MAX_MS, "ms")
        pos_ms = float(self.pos_latency.value)
        if pos_ms != round(pos_ms):
            raise ValueError(f"disturbance.position_latency_ms: must be a whole number of ms, got {pos_ms:g}")
        check_limit("disturbance.position_rate_hz", self.pos_rate.value, 0.0, 1000.0, "Hz")
        pos_rate = float(self.pos_rate.value)
        seed = self.seed.value
        if not float(seed).is_integer() or seed < 0:
            raise ValueError(f"disturbance.seed: expected an integer ≥ 0, got {seed:g}")
        turb = self.turbulence.value
        return Disturbance(wind_mps=tuple(self.wind.value), gust=gust,
                           turbulence=None if turb == "none" else Turbulence(turb), latency_s=latency_ms / 1000.0,
                           # the same latency as the IMU's and no rate: one source, as a world of the old fields
                           position_latency_s=None if pos_ms == latency_ms else pos_ms / 1000.0,
                           position_rate_hz=None if pos_rate == 0.0 else pos_rate, seed=int(seed), **noise)

    def vehicles(self, nominal: quadsim.Vehicle) -> tuple[quadsim.Vehicle, quadsim.Vehicle | None]:
        """(plant, model): the plant with the parameter errors, the model the nominal vehicle (None:
        no errors, a perfect model)."""
        m, i = self.mass_error.value, self.inertia_error.value
        check_limit("errors.mass_pct", m, -ERROR_MAX_PCT, ERROR_MAX_PCT, "%")
        check_limit("errors.inertia_pct", i, -ERROR_MAX_PCT, ERROR_MAX_PCT, "%")
        if not m and not i:
            return nominal, None
        return nominal.with_errors(mass_pct=m, inertia_pct=i), nominal

    # ---- writing ---------------------------------------------------------------------------------

    @staticmethod
    def check(d: Disturbance, where: str) -> None:
        """ValueError naming `where` unless the folder can show d exactly."""
        if d.turbulence is not None and d.turbulence != quadsim.Turbulence(d.turbulence.severity):
            raise ValueError(f"{where}.turbulence: the app sets only the severity; fly this one with "
                             "`quadsim run --gains` or `--scenario`")

    def show_loaded(self, d: Disturbance, errors: dict | None = None) -> None:
        """A loaded world (checked by `check`): its values, the plant errors {mass_pct, inertia_pct}
        if given, and the preset they equal (seed aside) or "custom" (lock held, muted)."""
        self.show(d)
        if errors is not None:
            self.mass_error.value = errors["mass_pct"]
            self.inertia_error.value = errors["inertia_pct"]
        # the preset the loaded values equal (seed aside), as the heading names it; else "custom"
        self.preset.value = next((p for p, v in PRESETS.items() if v == d.with_(seed=0)), CUSTOM)
        self.refresh_label()

    def restore(self, d: Disturbance, errors: dict, preset: str) -> None:
        """A snapshot of the folder: the preset dropdown as it was (which may name a preset whose
        values were edited since), then the values and the plant errors (lock held, muted)."""
        if self.preset.value != preset:
            self.preset.value = preset  # a preset writes its values: the exact ones follow
        self.show(d)
        self.mass_error.value = errors["mass_pct"]
        self.inertia_error.value = errors["inertia_pct"]
        self.refresh_label()

    @property
    def name(self) -> str:
        """The world as the heading names it: a preset or "modified" (the plant errors aside)."""
        return self.folder.label.removeprefix("Disturbances: ").split(" · ")[0]

    def show(self, d: Disturbance) -> None:
        """Write a Disturbance into the widgets (muted by the caller)."""
        show_number(self.wind, tuple(float(x) for x in d.wind_mps))
        self.turbulence.value = "none" if d.turbulence is None else d.turbulence.severity
        self.gust_on.value = d.gust is not None
        if d.gust is not None:
            show_number(self.gust_amp, tuple(float(x) for x in d.gust.amplitude_mps))
            show_number(self.gust_start, d.gust.start_s)
            show_number(self.gust_length, d.gust.length_s)
        for name, h in self.noise.items():
            show_number(h, float(getattr(d, name)))
        self.latency.value = round(1000.0 * d.latency_s, 6)
        pos = d.latency_s if d.position_latency_s is None else d.position_latency_s
        self.pos_latency.value = round(1000.0 * pos, 6)
        self.pos_rate.value = 0.0 if d.position_rate_hz is None else float(d.position_rate_hz)
        self.seed.value = d.seed
        self._gust_visible()

    def _gust_visible(self) -> None:
        on = bool(self.gust_on.value)
        self.gust_amp.visible = self.gust_start.visible = self.gust_length.visible = on

    def _preset_picked(self) -> None:
        name = self.preset.value
        if name == CUSTOM:
            return
        with self._mute:
            self.show(Disturbance.preset(name).with_(seed=int(self.seed.value) if math.isfinite(self.seed.value)
                                                     and self.seed.value >= 0 else 0))
        self.refresh_label()
        self._changed()

    def _edited(self) -> None:
        self._gust_visible()
        self.refresh_label()
        self._changed()

    def _changed(self) -> None:
        if not self._mute.active:
            self._changed_cb()

    def refresh_label(self) -> None:
        """The heading names the preset the values equal (seed aside), or says "modified"."""
        try:
            d = self.disturbance()
        except ValueError:
            name = "modified"
        else:
            name = next((p for p, v in PRESETS.items() if v == d.with_(seed=0)), "modified")
        errors = self.mass_error.value or self.inertia_error.value
        label = f"Disturbances: {name}{' · plant ≠ model' if errors else ''}"
        if self.folder.label != label:
            self.folder.label = label
