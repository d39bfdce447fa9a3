"""The Controller folder of a tab: the controller dropdown and one folder of gains per registered
controller (built by `quadsim_app.gain_widgets` from the library's metadata), read into a gains
record (`gains()`, `gains_of(name)`) and written from one (`set_gains`).

The folder heading names the preset the gains equal, the loaded file, or says "modified".
"Revert to loaded file" after a load. One "Link a & b" checkbox per link set of the spec (PD: roll
& pitch), on by default. A value typed or loaded beyond a slider's range widens the slider (never
clamped) up to the app limits GAIN_MAX and WEIGHT_MAX.

Vehicle presets: a controller with presets named after the catalogue's vehicles (the Mellinger's
`firmware-<vehicle>`) follows the World tab's vehicle (`follow_vehicle`): gains that are an
unedited preset switch to the chosen vehicle's own, and a note in its folder says so; the heading
names that preset first when equal presets share the gains.

Weights ('log' fields, LQR's Q and R): the exact weights are kept beside the widgets
(`GainInput.vals`), so a preset or a loaded file is simulated with exactly its numbers; a dragged
weight is rounded to 3 significant digits. Controller-specific behaviour lives in small hooks keyed
by field name: RESCALE_ON_SWITCH (LQR: switching input_units rescales r_diag, R̃ = S·R·S,
S = diag(m, Ixx, Iyy, Izz), so the design K stays the same).

Callbacks: changed() after every change of the gains (not while `mute` is active on the writing
thread); rejected(field, text) when a typed weight is refused (nothing changes). The re-entrant
`lock` (the panel's) is held while gains are written and read, so a read on another callback
thread never sees half a load.
"""

from __future__ import annotations

import logging
import math
import threading
from collections.abc import Callable

from quadsim import Vehicle
from quadsim.model.controllers import REGISTRY, spec_of
from quadsim_app.gain_widgets import (
    RESCALE_ON_SWITCH,
    ControllerWidgets,
    GainInput,
    build_controller,
    check_gains,
    controller_label,
    log_range,
    log_slider,
    nice_ceil,
    parse_weight,
    preset_label,
    sig3,
    weight_text,
)
from quadsim_app.guard import TYPING_PAUSE_S, short
from quadsim_app.widgets import Mute

log = logging.getLogger(__name__)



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
                s.name: build_controller(gui, s, visible=s.name == default, limits=self.limits) for s in specs}
        for cw in self.controllers.values():
            self._wire_controller(cw)
        self.dropdown.on_update(self._controller_changed)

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
            lo, hi = log_range(gi.vals[i], (min(gi.rng[0], s.min), max(gi.rng[1], s.max)))
            if (s.min, s.max) != (lo, hi):
                s.min, s.max = lo, hi
            # sets first: a reader must never see the new slider value as a user move.
            gi.sets[i] = log_slider(gi.vals[i], (lo, hi))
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

    def __getitem__(self, name: str) -> ControllerWidgets:
        """The widgets of registered controller `name`."""
        return self.controllers[name]
