"""The Compare controllers folder of a tab: pinned runs and "Fly all controllers".

"Pin current run" keeps the drawn run (labelled, drawn in its own colour, a series of the overlay
error plot; up to MAX_PINS). "Fly all controllers" flies the controls' scenario with every
registered controller that can fly the vehicle (each with the gains its folder holds, `gains_of`,
at its own rates, `app.panel.config_for`) as a job on the server's
scheduler (latest-wins: a newer request replaces it) and shows each in its colour, the overlaid
error norms and the metrics table (`table_html`: compact, no number broken). It is only drawn
while the controls still describe it: any change marks it stale (table kept, marked; paths and
series removed, a job still on its way cancelled), and a comparison overtaken by a change while flying is not shown.

The history's pair (app/history.py: "Pin A" / "Pin B" on two entries, `set_pair`) is shown side by
side: both paths in their colours, both error norms in the overlay plot and a two-row table with the
difference of their MSEs. It stays until it is re-pinned or cleared (it does not go stale: each
entry is a run that was on screen, with its controls kept for a restore).
"""

from __future__ import annotations

import collections
import html
import math
import threading
import time
from collections.abc import Callable

import quadsim
from quadsim.model.controllers import REGISTRY, label_of
from quadsim.studies.compare import Comparison
from quadsim.studies.compare import scenarios as compare_scenarios
from quadsim_app.job import CANCELLED, FAILED, QUEUED, Job
from quadsim_app.jobs import TabJobs
from quadsim_app.panel import config_for
from quadsim_app.plots import OverlayPlot, course_name, fmt_point, reason_text, same_course

MAX_PINS = 4
COMPARE_COLORS = ("#ff7f0e", "#9467bd", "#17becf", "#bcbd22", "#8c564b")  # per controller, registry order
PIN_COLORS = ("#111111", "#e377c2", "#7f7f7f", "#a05a2c")
PAIR_COLORS = {"A": "#1f3fbf", "B": "#d81b60"}  # the history's pinned pair
CURRENT_COLOR = "#2ca02c"  # the drawn run, in the overlay plot beside pinned runs
OVERLAY_TITLE = "Tracking error ‖p − p_des‖ [mm]: compared and pinned runs"


def controller_color(name: str) -> str:
    """The comparison colour of a registered controller (by registry order)."""
    names = list(REGISTRY)
    return COMPARE_COLORS[(names.index(name) if name in names else len(names)) % len(COMPARE_COLORS)]


def fly_plan(job: Job, plan: tuple, known: quadsim.Result | None) -> tuple | None:
    """((name, scenario), …) → ((name, Result), …): the comparison's runs, on the job's cores; a
    scenario equal to the known (drawn) run's is not flown again. None once the job is cancelled."""
    results = job.map(lambda sc: known if known is not None and known.scenario == sc else quadsim.simulate(sc),
                      [sc for _, sc in plan])
    return None if results is None else tuple((name, r) for (name, _), r in zip(plan, results, strict=True))


# (key, header, unit) of the table: short headers, the unit on a second line, so a header is two lines
TABLE_COLUMNS = (("mse_m2", "MSE", "m²"), ("max_error_m", "max err", "m"), ("rotor_limit_pct", "at limit", "%"),
                 ("flight_time_s", "time", "s"), ("control_effort_N2s", "effort", "N²·s"))
STATUS_SHORT = {"reached_goal": "goal", "timeout": "timeout", "diverged": "diverged"}
_NOWRAP = "white-space:nowrap;padding:1px 4px"


def _cell(key: str, value) -> str:
    if not isinstance(value, float):
        return html.escape(str(value))
    if not math.isfinite(value):
        return "n/a"
    return f"{value:.3e}" if key == "mse_m2" else f"{value:.3g}"


def table_html(comparison: Comparison) -> str:
    """The comparison's metrics (`Comparison.rows`) as a compact HTML table: one line per run, no
    cell broken inside a number (nowrap), two-line headers (name, unit); the status abbreviated
    (its full reason in the cell's tooltip). `Comparison.markdown()` stays the CLI's table."""
    head = "".join(f'<th style="{_NOWRAP};text-align:right">{html.escape(h)}<br><small>{html.escape(u)}</small></th>'
                   for _, h, u in TABLE_COLUMNS)
    rows = []
    for name, row in zip(comparison.results, comparison.rows(), strict=True):
        label = label_of(name) if name in REGISTRY else name
        status = STATUS_SHORT.get(row["status"], row["status"])
        cells = "".join(f'<td style="{_NOWRAP};text-align:right">{_cell(k, row[k])}</td>' for k, _, _ in TABLE_COLUMNS)
        rows.append(f'<tr><td style="{_NOWRAP}">{html.escape(label)}</td><td style="{_NOWRAP}" '
                    f'title="{html.escape(reason_text(row["reason"]))}">{html.escape(status)}</td>{cells}</tr>')
    return (f'<table style="font-size:0.8em;border-collapse:collapse"><thead><tr><th style="{_NOWRAP}">run</th>'
            f'<th style="{_NOWRAP}">status</th>{head}</tr></thead><tbody>{"".join(rows)}</tbody></table>')


def _pair_name(slot: str, label: str) -> str:
    """A pinned history entry, short: "A #3" (its label begins with its number)."""
    return f"{slot} {label.split(' · ')[0]}"


def _swatch(color: str, label: str) -> str:
    return f"<span style='color:{color}'>■</span> {html.escape(label)}"


class CompareFolder:
    """The Compare controllers folder under `gui` (module docstring). It draws into the tab's
    `scene` with the tab's `lock` held and inside `client.atomic()`. Readers of the controls:
    scenario() and gains_of(name) (ValueError naming the field), preset_name(name); read_lock: held
    while the tab reads its controls and submits their run (so a change read after "Fly all" marks
    it stale). shown(): the drawn run; playback_time(): the time cursor; closed(): the tab is gone."""

    def __init__(self, gui, *, jobs: TabJobs, scene, client, lock: threading.RLock, read_lock: threading.Lock,
                 scenario: Callable[[], quadsim.Scenario], gains_of: Callable[[str], object],
                 preset_name: Callable[[str], str], shown: Callable[[], quadsim.Result | None],
                 playback_time: Callable[[], float], closed: Callable[[], bool],
                 on_clear: Callable[[], None] | None = None, order: float = 12.5):
        self._jobs, self._scene, self._client, self._lock, self._read_lock = jobs, scene, client, lock, read_lock
        self._scenario, self._gains_of, self._preset_name = scenario, gains_of, preset_name
        self._shown, self._time, self._closed = shown, playback_time, closed
        self._on_clear = on_clear
        self.pair: dict[str, tuple[str, quadsim.Result]] = {}  # "A"/"B" → (history entry label, run)
        self.fly = fly_plan  # (job, plan, known) → runs: what a comparison job flies
        self.comparison: Comparison | None = None  # the controllers' runs on screen (or marked stale)
        self.stale = False  # the controls changed since `comparison` was requested
        self._plan: dict | None = None  # controller → scenario of the requested / shown comparison
        self.job: Job | None = None  # the comparison on its way, if any
        self._seq = 0  # comparisons requested
        self.pins: list[tuple[str, str, quadsim.Result]] = []  # (label, colour, run), oldest first
        self._n_pins = 0
        self.latencies_s: collections.deque[float] = collections.deque(maxlen=200)
        self.folder = gui.add_folder("Compare controllers", order=order, expand_by_default=False)
        with self.folder:
            self.pin_button = gui.add_button("Pin current run", icon="pin",
                                             hint=f"keep the drawn run on screen (its own colour, labelled; "
                                                  f"up to {MAX_PINS}) to compare later runs with it")
            self.fly_all_button = gui.add_button(
                "Fly all controllers", hint="fly the scenario of the controls with every controller ("
                + ", ".join(label_of(n) for n in REGISTRY) + "), each with the gains its folder holds")
            self.clear_button = gui.add_button("Clear", hint="remove pinned and compared runs (and the "
                                                             "history's pair A / B)")
            self.md = gui.add_markdown("", visible=False)
        self.overlay = OverlayPlot(gui, self.folder, title=OVERLAY_TITLE)
        self.pin_button.on_click(lambda _e: self.pin_current())
        self.fly_all_button.on_click(lambda _e: self.fly_all())
        self.clear_button.on_click(lambda _e: self.clear())

    @property
    def fresh(self) -> bool:
        """A comparison is drawn and still describes the controls."""
        return self.comparison is not None and not self.stale

    def wait_idle(self, timeout: float = 60.0) -> bool:
        """Block until the newest comparison job has finished and been drawn (True) or the timeout passes."""
        deadline = time.monotonic() + timeout
        while True:
            job = self.job
            if job is None:
                return True
            if not job.wait(max(0.0, deadline - time.monotonic())):
                return False
            if job is self.job or self.job is None:
                return True

    # ---- actions ---------------------------------------------------------------------------------

    def fly_all(self) -> int:
        """Fly the controls' scenario with every registered controller (its folder's gains) as a
        job; returns the request's number (0 if the controls describe no valid run)."""
        t_event = time.time()
        with self._read_lock:  # ordered with the tab's reads: a later change marks it stale
            try:
                sc = self._scenario()
                plan = compare_scenarios(sc, gains={name: self._gains_of(name) for name in REGISTRY})
                # each controller at its own rates, as the tab flies it (the Mellinger at the firmware's)
                plan = {name: p.with_(config=config_for(p.gains)) for name, p in plan.items()}
            except ValueError as exc:
                with self._lock:
                    self.md.content = f"Nothing to compare: {html.escape(str(exc))}"
                    self.md.visible = True
                return 0
            with self._lock:
                self._plan, self.stale = plan, False
                self._seq += 1
                items, known = tuple(plan.items()), self._shown()
                job = Job(lambda job: self.fly(job, items, known), name="compare",
                          on_update=self._update, on_done=lambda job: self._done(job, t_event))
                self.job = self._jobs.submit(job, replace=self.job)
                self.md.content = f"Flying {len(plan)} controllers…" + self._pins_markdown()
                self.md.visible = True
                return self._seq

    def pin_current(self) -> bool:
        """Keep the drawn run (labelled, its own colour): False if there is none."""
        shown = self._shown()
        if shown is None:
            with self._lock:
                self.md.content = "Nothing to pin: the controls describe no valid run." + self._pins_markdown()
                self.md.visible = True
            return False
        name = shown.scenario.gains.name
        try:  # the preset the pinned gains are, if the panel still holds them
            preset = self._preset_name(name) if self._gains_of(name) == shown.scenario.gains else ""
        except ValueError:
            preset = ""
        with self._lock:
            self._n_pins += 1
            used = {c for _, c, _ in self.pins[-(MAX_PINS - 1):]}
            color = next((c for c in PIN_COLORS if c not in used), PIN_COLORS[0])
            label = f"pin {self._n_pins}: {label_of(name)}" + (f" {preset}" if preset else "")
            self.pins = [*self.pins, (label, color, shown)][-MAX_PINS:]
            with self._client.atomic():
                self._draw()
        return True

    def clear(self) -> None:
        with self._lock:
            if self.job is not None:
                self.job.cancel()
            self.pins, self.comparison, self._plan, self.stale, self.job = [], None, None, False, None
            self.pair = {}
            if self._on_clear is not None:
                self._on_clear()
            with self._client.atomic():
                self._draw()

    def set_pair(self, pair: dict[str, tuple[str, quadsim.Result]]) -> None:
        """The history's pinned pair: slot ("A", "B") → (label, run); shown side by side."""
        with self._lock:
            self.pair = dict(sorted(pair.items()))
            with self._client.atomic():
                self._draw()

    # ---- the tab's side --------------------------------------------------------------------------

    def controls_changed(self, scenario: quadsim.Scenario | None) -> None:
        """Every read of the controls (the tab's read lock held): a comparison of another scenario
        becomes stale, and so does one whose other controllers' folders changed ("Fly all" flew
        their gains too). The controls are read before the tab's lock is taken (the lock order)."""
        plan = self._plan
        if plan is None or self.stale or self._closed():
            return
        stale = scenario is None or plan.get(scenario.gains.name) != scenario
        if not stale:
            try:
                stale = any(plan[name].gains != self._gains_of(name) for name in plan)
            except ValueError:
                stale = True
        if not stale:
            return
        with self._lock:
            if self._plan is plan and not self.stale and not self._closed():
                self.stale = True
                if self.job is not None:
                    self.job.cancel()  # it will not be shown: the controls describe another scenario
                with self._client.atomic():
                    self._draw()

    def shown_changed(self) -> None:
        """Another run is drawn: the overlay plot follows (the tab's lock held)."""
        self._draw_overlay()

    # ---- the job's notifications -----------------------------------------------------------------

    def _update(self, job: Job) -> None:
        with self._lock:
            if job is not self.job or self._closed() or self.stale or self._plan is None:
                return
            queued = f" ({job.queue_text()})" if job.state == QUEUED else ""
            self.md.content = f"Flying {len(self._plan)} controllers…{queued}" + self._pins_markdown()

    def _done(self, job: Job, t_event: float) -> None:
        with self._lock:
            if self._closed() or job is not self.job:
                return  # superseded (a newer request, or Clear)
            self.job = None
            with self._client.atomic():
                if job.state == FAILED:
                    self.comparison = None
                    self._plan = None
                    self.md.content = f"Comparison failed: {html.escape(job.error)}" + self._pins_markdown()
                elif self.stale or job.state == CANCELLED:  # overtaken while flying: not the controls' any more
                    self.comparison = None
                    self._plan = None
                    self.stale = False
                    self._draw()
                    self.md.content = ("The controls changed while the controllers flew: not shown. Fly "
                                       "all controllers again." + self._pins_markdown())
                else:
                    self.comparison = Comparison(dict(job.result))
                    self._draw()
            self._client.flush()
            self.latencies_s.append(time.time() - t_event)

    # ---- drawing (the tab's lock held) ----------------------------------------------------------

    def _draw(self) -> None:
        """Compared and pinned runs: 3D paths, the overlay plot and the tables."""
        fresh = self.fresh
        runs = self.comparison.results.items() if fresh else ()
        self._scene.show_runs("compare", [(n, controller_color(n), r) for n, r in runs])
        self._scene.show_runs("pins", list(self.pins))
        self._scene.show_runs("pair", [(f"{slot}: {label}", PAIR_COLORS[slot], r)
                                       for slot, (label, r) in self.pair.items()])
        self._draw_overlay()
        parts = []
        if self.comparison is not None:
            c = self.comparison
            first = next(iter(c.results.values()))
            if self.stale:
                head = ('<span style="color:#b26a00"><b>Stale</b></span>: the controls changed after this comparison '
                        "was flown; the table is of the scenario before the change (its paths are no longer drawn). "
                        "Fly all controllers again.")
            else:
                sc = first.scenario
                head = (f"**Controllers compared**: {html.escape(course_name(first))}, start {fmt_point(sc.start)} → "
                        f"goal {fmt_point(sc.stop)}")
            legend = " · ".join(_swatch(controller_color(n), label_of(n)) for n in c.results)
            parts += [head, "", legend, "", table_html(c)]
        self.md.content = self._pair_markdown() + "\n".join(parts) + self._pins_markdown()
        self.md.visible = bool(self.md.content)

    def _pair_markdown(self) -> str:
        """The history's pair A / B: legend, a two-row table and B − A of the MSE."""
        if not self.pair:
            return ""
        legend = " · ".join(_swatch(PAIR_COLORS[slot], f"{slot}: {label}") for slot, (label, _) in self.pair.items())
        if len(self.pair) < 2:
            missing = "B" if "A" in self.pair else "A"
            return f"**History pair**\n\n{legend}\n\n<small>Pin {missing} in the History tab to compare.</small>\n\n"
        ra, rb = self.pair["A"][1], self.pair["B"][1]
        a, b = ra.metrics.mse_m2, rb.metrics.mse_m2
        ratio = f" ({b / a:.3g} × A)" if a > 0 and math.isfinite(a) and math.isfinite(b) else ""
        table = table_html(Comparison({_pair_name(s, label): r for s, (label, r) in self.pair.items()}))
        diff = f"<small>MSE B − A: {b - a:+.3e} m²{ratio}</small>"
        return f"**History pair: A vs B**\n\n{legend}\n\n{table}\n\n{diff}\n\n"

    def _pins_markdown(self) -> str:
        if not self.pins:
            return ""
        shown = self._shown()
        legend = " · ".join(_swatch(color, label) for label, color, _ in self.pins)
        other = [label for label, _, r in self.pins if shown is not None and not same_course(r, shown)]
        note = (f"<br/><small>Other trajectory than the drawn run: {html.escape(', '.join(other))}</small>"
                if other else "")
        table = table_html(Comparison({label: r for label, _, r in self.pins}))
        return f"\n\n**Pinned runs**\n\n{legend}{note}\n\n{table}"

    def _draw_overlay(self) -> None:
        """The overlay error plot: the compared controllers (while fresh) or the drawn run, and the pins."""
        series = []
        shown = self._shown()
        if self.fresh:
            series = [(label_of(n), controller_color(n), r) for n, r in self.comparison.results.items()]
        elif (self.pins or self.pair) and shown is not None:
            series = [(f"drawn run ({label_of(shown.scenario.gains.name)})", CURRENT_COLOR, shown)]
        series += [(label, color, r) for label, color, r in self.pins]
        series += [(_pair_name(slot, label), PAIR_COLORS[slot], r) for slot, (label, r) in self.pair.items()]
        if series or self.overlay.plot is not None:
            self.overlay.show(series, self._time())
