"""The widgets of one controller's gains, generated from the library's metadata, and the numbers
they show: a new controller needs no edit here.

One folder per `quadsim.model.controllers.REGISTRY` entry (`build_controller`), its widgets from
`gain_fields` metadata: a 'lin' vector field is one slider per entry (range lo…hi; a field with a
`group`, a cascade's loop, in a collapsed folder of that name), a 'log' field a text box holding
the weight (any float notation, e.g. 2000 or 1e-5) and a log₁₀ slider per entry, a bool a
checkbox, a str with choices a dropdown. Presets: "Reset to …" when the controller's presets are
one set of gains (PD: "Reset to Table 1"), else a "Preset" button group. Sliders step by about
1/200 of their range (`nice_step`); their limits go to `limits` for the input guard.

The numbers: the 1-2-5 steps a widened slider ends at (`nice_ceil`), a weight's text and its
parse (`weight_text`, `parse_weight`), the app's limits on gains (`check_gains`), the LQR's
input-units rescale (`rescale_r`, RESCALE_ON_SWITCH).
"""

from __future__ import annotations

import dataclasses
import logging
import math
from dataclasses import dataclass, field

from quadsim import Vehicle
from quadsim.model.controllers import ControllerSpec, gain_fields, spec_of
from quadsim_app.limits import GAIN_MAX, WEIGHT_MAX
from quadsim_app.viser_internals import widget_id
from quadsim_app.widgets import capitalised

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


def log_slider(value: float, rng: tuple[float, float]) -> float:
    """Slider position of a weight: log10(value), clamped to rng (0 sits at the low end)."""
    if not (value > 0.0) or not math.isfinite(value):
        return rng[0]
    return min(max(math.log10(value), rng[0]), rng[1])


def log_range(value: float, rng: tuple[float, float]) -> tuple[float, float]:
    """The slider range rng, extended to whole decades to cover log10(value)."""
    if not (value > 0.0) or not math.isfinite(value):
        return rng
    lg = math.log10(value)
    return min(rng[0], float(math.floor(lg))), max(rng[1], float(math.ceil(lg)))


def build_controller(gui, spec: ControllerSpec, *, visible: bool, limits: dict) -> ControllerWidgets:
    """One controller's folder, its widgets generated from the gains fields' metadata (module
    docstring); each slider's limits for the input guard go into `limits` (widget uuid → (lo, hi))."""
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
        _build_links(gui, cw, fields, kinds, values)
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
                    cw.inputs[f.name] = _build_sliders(gui, spec, f, values[f.name], limits)
                else:
                    with folder:
                        cw.inputs[f.name] = _build_sliders(gui, spec, f, values[f.name], limits, whole_name=True)
        logs = [f for f in fields if kinds[f.name] == "log"]
        if logs:
            gui.add_markdown("<small>Type a weight in its box (2000, 1e-5), or drag the log₁₀ "
                             "slider below it.</small>")
        for f in logs:
            cw.inputs[f.name] = _build_weights(gui, spec, f, values[f.name], base, limits)
    return cw


def _build_links(gui, cw: ControllerWidgets, fields, kinds, values) -> None:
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


def _build_sliders(gui, spec: ControllerSpec, f: dataclasses.Field, value, limits: dict, *,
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
        limits[widget_id(h)] = (0.0 if lo >= 0.0 else -GAIN_MAX, GAIN_MAX)
        handles.append(h)
    return GainInput(f.name, "vector" if vector else "scalar", handles, labels, vector)


def _build_weights(gui, spec: ControllerSpec, f: dataclasses.Field, value, base, limits: dict) -> GainInput:
    """A log-scale field's weight boxes and log₁₀ sliders, in a folder of their own."""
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
            lo_i, hi_i = log_range(vals[i], rng)
            h = gui.add_slider(f"log₁₀ {label}", lo_i, hi_i, step, log_slider(vals[i], (lo_i, hi_i)))
            limits[widget_id(h)] = (-lg, lg)
            gi.handles.append(h)
    gi.sets = [s.value for s in gi.handles]
    return gi
