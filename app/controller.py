"""The Controller folder of a tab: the controller dropdown and one folder of gains per registered
controller, read into a gains record (`gains()`, `gains_of(name)`).

The widgets are generated from the library's metadata, so a new controller needs no edit here: one
dropdown entry and one folder per `quadsim.model.controllers.REGISTRY` entry, whose widgets come from
`gain_fields` metadata. A 'lin' vector field is one slider per entry (range lo…hi), a 'log' field a
text box holding the weight and a log₁₀ slider per entry, a bool a checkbox, a str with choices a
dropdown. Presets: "Reset to …" when the controller's presets are one set of gains (PD: "Reset to
Table 1"), else a "Preset" button group; "Revert to loaded file" after a load. One "Link a & b"
checkbox per link set of the spec (PD: roll & pitch), on by default. The folder heading names the
preset the gains equal, the loaded file, or says "modified".

Sliders step by about 1/200 of their range. A value typed or loaded beyond a slider's range widens
the slider (never clamped) up to the app limits GAIN_MAX and WEIGHT_MAX; the slider limits go to
`limits` for the input guard.

Vehicle presets: a controller with presets named after the catalogue's vehicles (the Mellinger's
`firmware-<vehicle>`) follows the World tab's vehicle (`follow_vehicle`): gains that are an
unedited preset switch to the chosen vehicle's own, and a note in its folder says so; the heading
names that preset first when equal presets share the gains.

Weights ('log' fields, LQR's Q and R) are entered as weights: each has a text box holding the
weight itself (any float notation, e.g. 2000 or 1e-5) and a log₁₀ slider to drag. The exact weights
are kept beside the widgets (`GainInput.vals`), so a preset or a loaded file is simulated with
exactly its numbers; a dragged weight is rounded to 3 significant digits. Controller-specific
behaviour lives in small hooks keyed by field name: RESCALE_ON_SWITCH (LQR: switching input_units
rescales r_diag, R̃ = S·R·S, S = diag(m, Ixx, Iyy, Izz), so the design K stays the same).

Callbacks: changed() after every change of the gains (not while `mute` is active on the writing
thread); rejected(field, text) when a typed weight is refused (nothing changes). The re-entrant
`lock` (the panel's) is held while gains are written and read, so a read on another callback
thread never sees half a load.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import threading
from collections.abc import Callable
from dataclasses import dataclass, field

from quadsim import Vehicle
from quadsim.model.controllers import REGISTRY, ControllerSpec, gain_fields, spec_of
from quadsim_app.guard import TYPING_PAUSE_S, short
from quadsim_app.limits import GAIN_MAX, WEIGHT_MAX
from quadsim_app.viser_internals import widget_id
from quadsim_app.widgets import Mute, capitalised

log = logging.getLogger(__name__)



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


def controller_label(spec: ControllerSpec) -> str:
    """The controller's dropdown entry: its short label (PD, LQR, SE(3)) or its title."""
    return spec.label or spec.title or spec.name


def preset_label(controller: str, preset: str) -> str:
    """A preset's display title (its controller's registered `preset_titles`, else its name)."""
    return dict(spec_of(controller).preset_titles).get(preset, preset)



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
    note: object = None  # a line under the presets: the gains followed the vehicle

    @property
    def sliders(self) -> dict:
        """(field, i) → slider of every linear field (i = 0 for a scalar)."""
        return {(g.name, i): h for g in self.inputs.values() if g.kind in ("vector", "scalar")
                for i, h in enumerate(g.handles)}

    def handles(self, name: str) -> list:
        """The widgets of gains field `name` (a vector's entries in order)."""
        return self.inputs[name].handles

    def texts(self, name: str) -> list:
        """The number boxes of log-scale field `name` beside its sliders."""
        return self.inputs[name].texts



class ControllerFolder:
    """The Controller folder under `gui` → gains records (module docstring)."""

    def __init__(self, gui, *, changed: Callable[[], None], rejected: Callable[[str, str], None] | None = None,
                 lock: threading.RLock | None = None, mute: Mute | None = None, vehicle: Vehicle | None = None,
                 order: float = 10.0):
        self._changed_cb = changed
        self._rejected = rejected or (lambda field, text: None)
        self._lock = lock or threading.RLock()
        self._mute = mute or Mute()
        self.vehicle = vehicle or Vehicle()  # the design vehicle of the input-units rescale
        self.vehicle_name = "report"  # its catalogue name: the vehicle presets follow it
        self._text_seq: dict[tuple, int] = {}  # weight box → edits seen (for the write-back)
        self.limits: dict[str, tuple] = {}  # widget uuid -> (lo, hi), for the input guard
        self.loaded: dict[str, tuple[str, object]] = {}  # controller -> (file name, gains)
        with gui.add_folder("Controller", order=order):
            specs = list(REGISTRY.values())
            self._by_label = {controller_label(s): s.name for s in specs}
            default = specs[0].name  # the first registered: the report's PD
            self.dropdown = gui.add_dropdown(
                "Controller", tuple(self._by_label), initial_value=controller_label(REGISTRY[default]),
                hint="; ".join(f"{controller_label(s)}: {s.title}" for s in specs))
            self.controllers: dict[str, ControllerWidgets] = {
                s.name: self._build_controller(gui, s, visible=s.name == default) for s in specs}
        for cw in self.controllers.values():
            self._wire_controller(cw)
        self.dropdown.on_update(self._controller_changed)

    # ---- building ------------------------------------------------------------------------------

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
                label = spec.reset_label or f"Reset to {cw.presets[0][0]}"
                cw.preset = gui.add_button(label, hint=f"the {cw.presets[0][0]} {noun}")
            else:
                cw.preset = gui.add_button_group("Preset", tuple(lab for lab, _ in cw.presets),
                                                 hint=f"{spec.title}: presets {', '.join(spec.presets)}")
            cw.revert = gui.add_button("Revert to loaded file", visible=False)
            cw.note = gui.add_markdown("", visible=False)
            self._build_links(gui, cw, fields, kinds, values)
            for f in fields:
                kind, value, help_ = kinds[f.name], values[f.name], f.metadata.get("help", "")
                label = capitalised(f.name.replace("_", " "))
                if kind == "bool":
                    h = gui.add_checkbox(label, bool(value), hint=help_ or f"gains.{spec.name}.{f.name}")
                elif kind == "choice":
                    hook = RESCALE_ON_SWITCH.get(f.name)
                    if hook and kinds.get(hook[0]) == "log":
                        rescaled = capitalised(hook[0].split("_")[0])
                        help_ += f". Switching rescales {rescaled}, so the design stays the same"
                    h = gui.add_dropdown(label, tuple(f.metadata["choices"]), initial_value=value,
                                         hint=help_ or None)
                    cw.last_choice[f.name] = value
                elif kind == "text":
                    h = gui.add_text(label, str(value), hint=help_ or None)
                else:
                    continue
                cw.inputs[f.name] = GainInput(f.name, kind, [h])
            group, folder = "", None  # a group of fields (a cascade's loop): one folder, collapsed
            for f in fields:
                if kinds[f.name] in ("vector", "scalar"):
                    if f.metadata.get("group", "") != group:
                        group = f.metadata.get("group", "")
                        folder = gui.add_folder(group, expand_by_default=False) if group else None
                    if folder is None:
                        cw.inputs[f.name] = self._build_sliders(gui, spec, f, values[f.name])
                    else:
                        with folder:
                            cw.inputs[f.name] = self._build_sliders(gui, spec, f, values[f.name], whole_name=True)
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

    def _build_sliders(self, gui, spec: ControllerSpec, f: dataclasses.Field, value, *,
                       whole_name: bool = False) -> GainInput:
        """A field's sliders, labelled '<first word of its name> <entry>' ('Kp x'), or with whole_name
        '<its name> <entry>' ('Rate kp roll': the loop named, as its group's folder does)."""
        m = f.metadata
        lo, hi = float(m.get("lo", 0.0)), float(m.get("hi", 1.0))
        step = nice_step(hi - lo)
        vector = isinstance(value, tuple)
        vals = value if vector else (value,)
        names = m.get("labels") or ()
        prefix = capitalised(f.name.replace("_", " ") if whole_name else f.name.split("_")[0])
        labels = tuple((f"{prefix} {names[i]}" if i < len(names) else f"{prefix} {i}") if vector
                       else capitalised(f.name.replace("_", " ")) for i in range(len(vals)))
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
        prefix = capitalised(f.name.split("_")[0])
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
    def name(self) -> str:
        """The selected controller's REGISTRY key."""
        return self._by_label[self.dropdown.value]

    def gains_of(self, name: str):
        """The gains the folder holds for controller `name` (selected or not; ValueError naming the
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
            return self.gains_of(self.name)

    def preset_name(self, controller: str | None = None) -> str:
        """What the gains of `controller` (default: the selected one) are: a preset's name, the
        loaded file's, or "modified"."""
        with self._lock:
            name = controller or self.name
            try:
                g = self.gains_of(name)
            except ValueError:
                return "modified"
            own = self.own_preset(name)
            if own is not None and g == self.controllers[name].spec.preset(own):
                return preset_label(name, own)  # equal presets share the gains: the vehicle's own first
            known = list(self.controllers[name].presets)
            if name in self.loaded:
                fname, lg = self.loaded[name]
                known.append((f"loaded {fname}", lg))
            for label, preset in known:
                if g == preset:
                    return label
            return "modified"

    def own_preset(self, controller: str) -> str | None:
        """The preset of `controller` named after the chosen vehicle (firmware-<vehicle>), if any."""
        return self.controllers[controller].spec.own_preset(self.vehicle_name)

    # ---- writing ---------------------------------------------------------------------------------

    def follow_vehicle(self) -> list[str]:
        """The vehicle changed (`vehicle`, `vehicle_name` set): every controller with vehicle presets
        whose gains are an unedited preset switches to the vehicle's own (muted; the caller reruns),
        its note says so; returns the controllers switched."""
        switched = []
        with self._lock:
            for name, cw in self.controllers.items():
                presets = cw.spec.presets
                if not any(p.startswith("firmware-") for p in presets):
                    continue
                try:
                    g = self.gains_of(name)
                except ValueError:
                    continue
                own = self.own_preset(name)
                unedited = any(g == cw.spec.preset(p) for p in presets)
                if own is not None and unedited:
                    target = cw.spec.preset(own)
                    if g != target:
                        with self._mute:
                            self._write_gains(cw, target)
                        switched.append(name)
                    self._note(cw, f"The {cw.noun} follow World → Vehicle: {preset_label(name, own)} (the "
                                   f"firmware's for {self.vehicle_name}).")
                elif unedited:
                    self._note(cw, f"No {cw.label} preset for {self.vehicle_name}: the {cw.noun} stay "
                                   f"{self.preset_name(name)}.")
                else:
                    self._note(cw, "")
        return switched

    def _note(self, cw: ControllerWidgets, text: str) -> None:
        content = f"<small>{text}</small>" if text else ""
        if cw.note.content != content:
            cw.note.content = content
        if cw.note.visible != bool(text):
            cw.note.visible = bool(text)

    def links(self, name: str) -> dict[str, bool]:
        """The link checkboxes of controller `name`: label → checked."""
        with self._lock:
            cw = self.controllers.get(name)
            return {} if cw is None else {cb.label: bool(cb.value) for cb, _ in cw.links}

    def set_gains(self, gains, *, notify: bool = True, links: dict[str, bool] | None = None,
                  select: bool = True) -> None:
        """Show `gains` (switching the controller if needed; with select=False only its folder's
        widgets are written, the selection stays) and rerun once. Only a value beyond
        its slider's range changes the range (widened to the next 1-2-5 step, never clamped);
        presets fit the default ranges, so a reset changes none. `links` (label → checked, as
        `links()` gives) sets those link checkboxes after the gains (an undo restores both)."""
        check_gains(gains)
        with self._lock:
            cw = self.controllers.get(gains.name)
            if cw is None:
                raise ValueError(f"controller: {gains.name!r} was registered after this tab was built")
            with self._mute:
                self._write_gains(cw, gains)
                for cb, _ in cw.links:
                    if links is not None and cb.label in links and cb.value != links[cb.label]:
                        cb.value = bool(links[cb.label])
                if select:
                    self.dropdown.value = cw.label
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

    def register_load(self, gains, file_name: str) -> None:
        """Gains loaded from a file: what "Revert to loaded file" returns to and the heading names."""
        cw = self.controllers.get(gains.name)
        if cw is None:
            raise ValueError(f"controller: {gains.name!r} was registered after this tab was built")
        self.loaded[gains.name] = (file_name, gains)
        cw.revert.visible = True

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

    def _changed(self) -> None:
        if not self._mute.active:
            self._changed_cb()

    def _widen(self, h, v: float, up: Callable[[float], float]) -> None:
        """Widen slider h to cover v: its max to up(v) (nice_ceil for gains, whole decades for log
        weights), its min down to the integer below. Called before a value beyond the range is
        written, so the browser never sees a value outside its slider, and after one was typed."""
        with self._lock:
            if v > h.max:
                h.max = float(up(v))
            elif v < h.min:
                h.min = float(math.floor(v))

    def refresh_label(self) -> None:
        """The selected controller's folder heading names the preset its gains equal, or says
        "modified" (called on every change; a hidden folder's gains change only through a preset or
        a load, which select it first)."""
        with self._lock:
            name = self.name
            cw = self.controllers[name]
            preset = self.preset_name(name)
            label = f"{cw.label} {cw.noun}: {preset}"
            if cw.folder.label != label:
                cw.folder.label = label
            if cw.note.visible and preset == "modified":  # edited since it followed the vehicle
                self._note(cw, "")

    def _show_controller(self) -> None:
        selected = self.name
        for name, cw in self.controllers.items():
            if cw.folder.visible != (name == selected):
                cw.folder.visible = name == selected

    def _controller_changed(self, _e=None) -> None:
        self._show_controller()
        self._changed()

    def _linked_moved(self, cw: ControllerWidgets, name: str, i: int, partners: list) -> None:
        """A linked slider: with its link on, a user move of it sets its partner; then one rerun."""
        if self._mute.active:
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
        with self._lock, self._mute:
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
                with self._mute:
                    self._show_weights(target)
        self._changed()

    def _weight_moved(self, cw: ControllerWidgets) -> None:
        with self._lock:
            if self._mute.active:
                return
            self._sync_weights(cw)
        self._changed()

    def _weight_typed(self, cw: ControllerWidgets, gi: GainInput, i: int) -> None:
        if self._mute.active:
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
            self._rejected(field_name, f"rejected: {problem}; the weight stays {kept}")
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
            with self._mute:
                self._show_weights(gi)
        self._changed()

    def _restore_text(self, gi: GainInput, i: int, key: tuple, seq: int) -> None:
        """Write weight i of gi back into its box if nothing was typed there since `seq`."""
        with self._lock:
            if self._text_seq.get(key) != seq:
                return
            try:
                with self._mute:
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
                    with self._mute:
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

    def __getitem__(self, name: str) -> ControllerWidgets:
        """The widgets of registered controller `name`."""
        return self.controllers[name]
