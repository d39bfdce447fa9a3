"""The "Real Crazyflies" folder of a tab (the Compare tab): the drawn run's controller and gains
flown on every identified vehicle of the catalogue (`quadsim.model.vehicles`: the Crazyflies
identified from flight data and RotorPy's), same trajectory, world and plant errors.

"Fly on the real Crazyflies" is a job on the server's scheduler (latest-wins: a newer request
replaces it; Cancel stops it). Each vehicle flies the drawn scenario with its vehicle swapped in
(`crazyflie_plan`); a controller with vehicle presets (the Mellinger's `firmware-<vehicle>`)
flies each vehicle's own (`ControllerSpec.preset_for`) unless the gains were edited (then the
edited ones, everywhere). A vehicle the law refuses is a row saying so. The table: vehicle,
status, MSE, the share of samples with a rotor at a thrust limit, and the worst loop's phase and
gain margin of `quadsim.analysis.analyze` ("—" without a linear analysis).

The table describes the run it was flown from: when another run is drawn it is marked stale (a job
still on its way is cancelled and not shown).
"""

from __future__ import annotations

import html
import math
import threading
from collections.abc import Callable
from dataclasses import dataclass

import quadsim
from quadsim.analysis import analyze
from quadsim.model.controllers import REGISTRY, label_of
from quadsim.model.vehicles import VEHICLES
from quadsim_app.compare import STATUS_SHORT
from quadsim_app.job import CANCELLED, FAILED, QUEUED, Job
from quadsim_app.jobs import TabJobs
from quadsim_app.panel import plant_errors

IDENTIFIED = tuple(n for n, e in VEHICLES.items() if e.vehicle.identified)
_CELL = "white-space:nowrap;padding:1px 4px"


@dataclass(frozen=True)
class Row:
    """One vehicle's flight: status ('reached_goal', 'timeout', 'diverged' or 'refused'), its
    reason, MSE [m²], rotor-at-limit share, the worst loop (lowest phase margin) with its PM [°] and
    GM [dB] (None: no linear analysis), and the gains' preset name if a vehicle preset was flown."""

    vehicle: str
    status: str
    reason: str = ""
    mse_m2: float = math.nan
    rotor_limit_fraction: float = math.nan
    loop: str | None = None
    pm_deg: float = math.nan
    gm_db: float = math.nan
    preset: str = ""


def has_vehicle_presets(controller: str) -> bool:
    return any(p.startswith("firmware-") for p in REGISTRY[controller].presets)


def crazyflie_plan(scenario: quadsim.Scenario) -> dict[str, tuple[quadsim.Scenario | None, str]]:
    """vehicle name → (the scenario it flies, or None if the law refuses it; the preset flown or
    the refusal), for every identified catalogue vehicle."""
    name = scenario.gains.name
    spec = REGISTRY[name]
    unedited = has_vehicle_presets(name) and any(scenario.gains == spec.preset(p) for p in spec.presets)
    errors = plant_errors(scenario)
    plan = {}
    for vname in IDENTIFIED:
        nominal = VEHICLES.entry(vname).vehicle
        gains = spec.preset_for(nominal) if unedited else scenario.gains
        preset = (spec.own_preset(vname) or "") if unedited else ""
        if unedited and not preset:
            preset = spec.presets[-1]
        plant, model = ((nominal.with_errors(**errors), nominal) if any(errors.values()) else (nominal, None))
        try:
            plan[vname] = (scenario.with_(vehicle=plant, controller_vehicle=model, gains=gains), preset)
        except ValueError as exc:
            plan[vname] = (None, str(exc))
    return plan


def fly_one(vname: str, scenario: quadsim.Scenario | None, note: str) -> Row:
    """One vehicle's row: its flight and its linear analysis (if the controller has one)."""
    if scenario is None:
        return Row(vname, "refused", reason=note)
    r = quadsim.simulate(scenario)
    m = r.metrics
    row = {"mse_m2": m.mse_m2, "rotor_limit_fraction": m.rotor_limit_fraction, "reason": r.reason or "",
           "preset": note}
    try:
        a = analyze(scenario)
    except ValueError:
        a = None
    if a is not None and a.loops:
        k = min(a.loops, key=lambda k: -math.inf if math.isnan(a.loops[k].pm_deg) else a.loops[k].pm_deg)
        row.update(loop=k, pm_deg=a.loops[k].pm_deg, gm_db=a.loops[k].gm_db)
    return Row(vname, m.status, **row)


def fly_crazyflies(job: Job, plan: dict) -> tuple[Row, ...] | None:
    """Every vehicle of the plan on the job's cores; None once the job is cancelled."""
    rows = job.map(lambda item: fly_one(item[0], *item[1]), list(plan.items()))
    return None if rows is None else tuple(rows)


def _num(x: float, fmt: str) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "—"
    if math.isinf(x):
        return "∞" if x > 0 else "−∞"
    return format(x, fmt)


def table_html(rows: tuple[Row, ...]) -> str:
    """The rows as a compact HTML table (one line per vehicle; the reason in the status' tooltip)."""
    head = "".join(f'<th style="{_CELL}">{h}</th>' for h in
                   ("vehicle", "status", "MSE<br><small>m²</small>", "at limit<br><small>%</small>",
                    "worst loop<br><small>PM ° / GM dB</small>"))
    body = []
    for r in rows:
        status = STATUS_SHORT.get(r.status, r.status)
        margins = "—" if r.loop is None else f"{r.loop} {_num(r.pm_deg, '.1f')} / {_num(r.gm_db, '.1f')}"
        limit = _num(100.0 * r.rotor_limit_fraction, ".3g") if math.isfinite(r.rotor_limit_fraction) else "—"
        mse = _num(r.mse_m2, ".3e") if math.isfinite(r.mse_m2) else "—"
        title = r.vehicle + (f" ({r.preset})" if r.preset else "")
        body.append(f'<tr><td style="{_CELL}" title="{html.escape(title)}">{html.escape(r.vehicle)}</td>'
                    f'<td style="{_CELL}" title="{html.escape(r.reason)}">{html.escape(status)}</td>'
                    f'<td style="{_CELL};text-align:right">{mse}</td>'
                    f'<td style="{_CELL};text-align:right">{limit}</td>'
                    f'<td style="{_CELL};text-align:right">{html.escape(margins)}</td></tr>')
    return (f'<table style="font-size:0.8em;border-collapse:collapse"><thead><tr>{head}</tr></thead>'
            f'<tbody>{"".join(body)}</tbody></table>')


class CrazyfliesFolder:
    """The Real Crazyflies folder under `gui` (module docstring): it draws with the tab's `lock`
    held; shown() is the drawn run, closed() whether the tab is gone; the job goes to `jobs`."""

    def __init__(self, gui, *, jobs: TabJobs, client, lock: threading.RLock,
                 shown: Callable[[], quadsim.Result | None], closed: Callable[[], bool], order: float = 12.7):
        self._jobs, self._client, self._lock, self._shown, self._closed = jobs, client, lock, shown, closed
        self.job: Job | None = None
        self.source: quadsim.Scenario | None = None  # the drawn scenario the rows (or the job) are of
        self.rows: tuple[Row, ...] | None = None
        self.stale = False
        self.folder = gui.add_folder("Real Crazyflies", order=order, expand_by_default=True)
        with self.folder:
            self.fly_button = gui.add_button(
                "Fly on the real Crazyflies",
                hint="fly the drawn run's controller and gains on every identified vehicle ("
                     + ", ".join(IDENTIFIED) + "): same trajectory and world; the Mellinger flies each one's "
                     "firmware preset unless its gains were edited")
            self.cancel_button = gui.add_button("Cancel", visible=False)
            self.md = gui.add_markdown("", visible=False)
        self.fly_button.on_click(lambda _e: self.fly())
        self.cancel_button.on_click(lambda _e: self.cancel())

    def fly(self) -> bool:
        """Fly the drawn scenario on every identified vehicle (a job); False if nothing is drawn."""
        with self._lock:
            shown = self._shown()
            if shown is None:
                self._say("Nothing to fly: the controls describe no valid run.")
                return False
            sc = shown.scenario
            plan = crazyflie_plan(sc)
            self.source, self.rows, self.stale = sc, None, False
            job = Job(lambda job: fly_crazyflies(job, plan), name="crazyflies", on_update=self._update,
                      on_done=self._done)
            self.job = self._jobs.submit(job, replace=self.job)
            self.cancel_button.visible = True
            self._say(f"Flying {label_of(sc.gains.name)} on {len(plan)} vehicles…")
            return True

    def cancel(self) -> None:
        with self._lock:
            if self.job is not None:
                self.job.cancel()

    def wait_idle(self, timeout: float = 120.0) -> bool:
        job = self.job
        return job is None or job.wait(timeout)

    def shown_changed(self, result: quadsim.Result | None) -> None:
        """Another run is drawn (the tab's lock held): rows of another scenario become stale, a job
        on its way is cancelled."""
        if self.source is None or self.stale or (result is not None and result.scenario == self.source):
            return
        self.stale = True
        if self.job is not None:
            self.job.cancel()
        self._draw()

    # ---- the job's notifications -----------------------------------------------------------------

    def _update(self, job: Job) -> None:
        with self._lock:
            if job is not self.job or self._closed() or job.state != QUEUED:
                return
            self._say(f"Flying on {len(IDENTIFIED)} vehicles… ({job.queue_text()})")

    def _done(self, job: Job) -> None:
        with self._lock:
            if self._closed() or job is not self.job:
                return
            self.job = None
            self.cancel_button.visible = False
            with self._client.atomic():
                if job.state == FAILED:
                    self.source = None
                    self._say(f"Flying on the real Crazyflies failed: {html.escape(str(job.error))}")
                elif job.state == CANCELLED or job.result is None:
                    why = ("the drawn run changed while they flew" if self.stale else "cancelled")
                    self.source, self.stale = None, False
                    self._say(f"Not shown: {why}. Fly on the real Crazyflies again.")
                else:
                    self.rows = job.result
                    self._draw()
            self._client.flush()

    # ---- drawing (the tab's lock held) -----------------------------------------------------------

    def _say(self, text: str) -> None:
        self.md.content = text
        self.md.visible = bool(text)

    def _draw(self) -> None:
        if self.rows is None or self.source is None:
            if self.stale:
                self._say("The drawn run changed while they flew: not shown. Fly on the real Crazyflies again.")
            return
        sc = self.source
        if self.stale:
            head = ('<span style="color:#b26a00"><b>Stale</b></span>: another run is drawn; the table is of the '
                    "run before. Fly on the real Crazyflies again.")
        else:
            presets = {r.preset for r in self.rows if r.preset}
            gains = "each vehicle's firmware preset" if presets else "the drawn gains"
            head = f"**{html.escape(label_of(sc.gains.name))} on the real Crazyflies** ({gains})"
        self._say(f"{head}\n\n{table_html(self.rows)}")
