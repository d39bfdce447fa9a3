"""The run history of a tab (docs/internals.md §4.5): every committed run, undo / redo, restore,
and the pair of entries the Compare tab shows side by side.

A run is committed when it ends a gesture (the session decides: the controls stayed still for
`ghost_settle_s`, another control changed, or a history action came): the in-between values of a
slider drag are flown and drawn but never recorded. Diverged runs are recorded; refused inputs never
reach the controls, and controls that describe no valid run fly nothing, so neither is.

Each entry keeps the run (its scenario: controller and gains, trajectory and its parameters,
start / stop, world and seed, plant errors) and a `Controls` snapshot of what the scenario does not
hold: every controller's gains (the unselected folders too), the link checkboxes, the vehicle
choice, the world preset dropdown and the plant-error boxes. Restoring writes all of it back
(`Panel.restore`) and flies once; the run is the entry's scenario again, so its MSE is the recorded
one bit for bit.

The model is a browser's history: a cursor on the current entry; Undo / Redo / Restore move the
cursor (restoring adds no entry); a new committed run after an undo drops the entries after the
cursor (the redo tail) and becomes the newest. At most MAX_ENTRIES are kept (the oldest go).
viser 1.1.1 offers no keyboard hook for the server, so there are no shortcuts: the buttons only.
"""

from __future__ import annotations

import html
import threading
from collections.abc import Callable
from dataclasses import dataclass, field

import quadsim
from quadsim.model.controllers import label_of
from quadsim_app.plots import course_name, fmt_mse, reason_text

MAX_ENTRIES = 20
PAIR_SLOTS = ("A", "B")


@dataclass(frozen=True)
class Controls:
    """What restoring a run needs beyond its scenario (read with the scenario, under the panel's
    lock): every controller's gains (name → gains record; one whose folder holds no valid gains is
    left out), link checkboxes (controller → {label: checked}), the world preset dropdown, the
    plant-error boxes ({mass_pct, inertia_pct}), the chosen vehicle (the nominal one: a catalogue
    entry or a loaded custom vehicle) and its name; and for the history's labels the preset name of
    the selected gains and the world's heading."""

    scenario: quadsim.Scenario
    gains: dict = field(default_factory=dict)
    links: dict = field(default_factory=dict)
    world_preset: str = "calm"
    errors: dict = field(default_factory=lambda: {"mass_pct": 0.0, "inertia_pct": 0.0})
    preset: str = ""
    world: str = "calm"
    vehicle: quadsim.Vehicle = field(default_factory=quadsim.Vehicle)
    vehicle_name: str = "report"


@dataclass
class Entry:
    """One committed run: its number (1, 2, … in commit order), the run and the controls."""

    n: int
    result: quadsim.Result
    controls: Controls

    @property
    def mse(self) -> float:
        return self.result.metrics.mse_m2

    @property
    def controller(self) -> str:
        name = self.result.scenario.gains.name
        preset = self.controls.preset
        return label_of(name) + (f" {preset}" if preset else "")

    @property
    def vehicle(self) -> str:
        """The vehicle unless it is the report's, and the plant's errors against the model ("" for
        the report's vehicle and a perfect model)."""
        e = self.controls.errors
        parts = [f"{k} {e[key]:+g} %" for k, key in (("mass", "mass_pct"), ("inertia", "inertia_pct")) if e[key]]
        name = self.controls.vehicle_name
        return ", ".join([name] * (name != "report") + parts)

    def label(self) -> str:
        """One line: "#3 · PD Table 1 · diamond helix · calm · MSE 1.234e-03"."""
        status = " · DIVERGED" if self.result.status == "diverged" else ""
        vehicle = f" · plant ≠ model ({self.vehicle})" if self.vehicle else ""
        return (f"#{self.n} · {self.controller} · {course_name(self.result)} · {self.controls.world}{vehicle} · "
                f"MSE {fmt_mse(self.mse)}{status}")


class History:
    """The entries (oldest first) and the cursor (index of the current entry, -1: none)."""

    def __init__(self, limit: int = MAX_ENTRIES):
        self.limit = limit
        self.entries: list[Entry] = []
        self.cursor = -1
        self._n = 0

    @property
    def current(self) -> Entry | None:
        return self.entries[self.cursor] if self.cursor >= 0 else None

    def add(self, result: quadsim.Result, controls: Controls) -> Entry:
        """A new committed run: the redo tail goes, the run is the newest entry and the current one."""
        self._n += 1
        entry = Entry(self._n, result, controls)
        self.entries = [*self.entries[: self.cursor + 1], entry][-self.limit:]
        self.cursor = len(self.entries) - 1
        return entry

    def find(self, n: int) -> Entry | None:
        return next((e for e in self.entries if e.n == n), None)

    def target(self, step: int) -> Entry | None:
        """The entry `step` away from the cursor (-1: undo, +1: redo), or None."""
        i = self.cursor + step
        return self.entries[i] if self.cursor >= 0 and 0 <= i < len(self.entries) else None

    def move_to(self, entry: Entry) -> None:
        self.cursor = self.entries.index(entry)


def table_markdown(history: History, pair: dict[str, Entry], shown: int = MAX_ENTRIES) -> str:
    """The history as a compact HTML table, most recent first: ▶ marks the current entry, A / B the
    pair pinned for the side-by-side compare."""
    if not history.entries:
        return "<small>No committed run yet.</small>"
    cell = "white-space:nowrap;padding:1px 4px"
    rows = []
    current = history.current
    for e in reversed(history.entries[-shown:]):
        mark = "▶" if e is current else ""
        pins = "".join(s for s in PAIR_SLOTS if pair.get(s) is e)
        world = e.controls.world + (f" · {e.vehicle}" if e.vehicle else "")
        status = "diverged" if e.result.status == "diverged" else ""
        rows.append(f'<tr><td style="{cell}">{mark}{pins}</td><td style="{cell}">#{e.n}</td>'
                    f'<td style="{cell}">{html.escape(e.controller)}</td>'
                    f'<td style="{cell}">{html.escape(course_name(e.result))}</td>'
                    f'<td style="{cell}">{html.escape(world)}</td>'
                    f'<td style="{cell};text-align:right">{fmt_mse(e.mse)}</td>'
                    f'<td style="{cell}" title="{html.escape(reason_text(e.result.reason))}">{status}</td></tr>')
    head = "".join(f'<th style="{cell}">{h}</th>' for h in ("", "run", "controller", "trajectory", "world",
                                                               "MSE [m²]", ""))
    return (f'<table style="font-size:0.8em;border-collapse:collapse"><thead><tr>{head}</tr></thead>'
            f'<tbody>{"".join(rows)}</tbody></table>')


class HistoryFolder:
    """The History folder under `gui`: the table, a dropdown of the entries with Restore, Undo / Redo
    and Pin A / Pin B. The tab does the work: restore(n), undo(), redo(), pin(slot, n) (n: an entry
    number). `refresh(history, pair)` redraws it (the tab's lock held)."""

    def __init__(self, gui, *, restore: Callable[[int], object], undo: Callable[[], object],
                 redo: Callable[[], object], pin: Callable[[str, int], object], order: float = 11.0):
        self._lock = threading.Lock()
        self._numbers: dict[str, int] = {}  # dropdown option → entry number
        self._current: int | None = None  # the current entry's number at the last refresh
        self.folder = gui.add_folder("History", order=order)
        with self.folder:
            self.undo_button = gui.add_button("Undo", icon="arrow-back-up", disabled=True,
                                              hint="back to the run before (its controls, flown again)")
            self.redo_button = gui.add_button("Redo", icon="arrow-forward-up", disabled=True,
                                              hint="forward to the run after (after an undo)")
            self.dropdown = gui.add_dropdown("Entry", ("—",), initial_value="—",
                                             hint="a committed run; Restore sets every control back to it")
            self.restore_button = gui.add_button("Restore", disabled=True,
                                                 hint="set every control back to the entry and fly it again")
            self.pin_a = gui.add_button("Pin A", disabled=True, hint="compare this entry (A) with B side by side "
                                                                    "in the Compare tab")
            self.pin_b = gui.add_button("Pin B", disabled=True, hint="compare this entry (B) with A side by side "
                                                                    "in the Compare tab")
            self.md = gui.add_markdown(table_markdown(History(), {}))
            self.note = gui.add_markdown("", visible=False)
        self.undo_button.on_click(lambda _e: undo())
        self.redo_button.on_click(lambda _e: redo())
        self.restore_button.on_click(lambda _e: self._selected(restore))
        self.pin_a.on_click(lambda _e: self._selected(lambda n: pin("A", n)))
        self.pin_b.on_click(lambda _e: self._selected(lambda n: pin("B", n)))

    def selected(self) -> int | None:
        """The entry number the dropdown shows (None: no entry)."""
        with self._lock:
            return self._numbers.get(self.dropdown.value)

    def _selected(self, action: Callable[[int], object]) -> None:
        n = self.selected()
        if n is not None:
            action(n)

    def refresh(self, history: History, pair: dict[str, Entry], *, pending: bool = False) -> None:
        """Redraw from the history (the tab's lock held). pending: a drawn run is not committed yet
        (a history action commits it first: Undo then goes back to the current entry, Redo has
        nothing left)."""
        entries = list(reversed(history.entries))
        options = {e.label(): e.n for e in entries}
        current = history.current.n if history.current is not None else None
        with self._lock:
            # the entry picked in the dropdown stays picked until the current entry changes
            picked = self._numbers.get(self.dropdown.value)
            n = picked if picked in options.values() and current == self._current else current
            self._numbers, self._current = options, current
            labels = tuple(options) or ("—",)
            if tuple(self.dropdown.options) != labels:
                self.dropdown.options = labels
            value = next((lab for lab, k in options.items() if k == n), labels[0])
            if self.dropdown.value != value:
                self.dropdown.value = value
        has = bool(entries)
        for b in (self.restore_button, self.pin_a, self.pin_b):
            b.disabled = not has
        self.undo_button.disabled = history.target(-1) is None and not (pending and history.current is not None)
        self.redo_button.disabled = pending or history.target(+1) is None
        self.md.content = table_markdown(history, pair)

    def say(self, text: str) -> None:
        """A note under the table ("" hides it; the tab's lock held)."""
        self.note.content = f"<small>{html.escape(text)}</small>" if text else ""
        self.note.visible = bool(text)
