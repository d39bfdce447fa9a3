"""The Auto-tune folder of a tab: CMA-ES on the current scenario (`quadsim.studies.tune`) as a job
on the server's scheduler, with its place in the queue, a progress bar, a cancel, a preview of the
result against the current gains, and an undo.

"Auto-tune" freezes the scenario the controls describe (trajectory, world, start, the selected
controller's gains as the start point) and tunes that controller's gains for the chosen objective
and budget. The objective dropdown (OBJECTIVE_CHOICES) pairs an objective with the margin
constraints: robust-mean, constrained is the default; "nominal, unconstrained" stays there,
labelled as the calm-world mirage it is (the MSE of one run in one world, whatever the margins).
The robust objectives fly ROBUST_RUNS runs per candidate, each on a plant drawn around the vehicle
(± `quadsim.studies.tune.PLANT_SPREAD_PCT`) under the world's random streams, in a calm world too
(then the plants alone differ). After every generation the best-so-far gains are flown (one
`simulate` with paths) and handed to `on_best`, which shows their path and MSE live; nothing is
written to the sliders while it runs. A change of the controls while it runs does not stop it: the
tuned scenario is the one frozen at the start.

When the tuning ends (or on Cancel, with the best so far) the same job checks both gain sets, the
current (the start point) and the tuned, on what the tuning never saw
(`quadsim.studies.tune.fresh_scenarios`): PREVIEW_RUNS runs on plants drawn with another seed,
under the world's streams of another seed (`FreshCheck`: mean and p95 MSE with a crash counted as
an infinite error, the runs without a crash, the share that reached the goal, the rotor-limit
share), and their margins on the vehicle (`check_constraints` with the
default `Constraints`: the worst loop's disk margin α, the worst delay margin over its requirement,
the sampled closed loop's stability). The folder shows them side by side with the tuner's own
verdict (`TuneResult.message`: improved or not, feasible or its violations, gains at a bound), and a
warning next to the buttons when the tuned gains are not improved, infeasible or break the margins.
The sliders change only on "Take tuned gains" (through `apply_gains`); "Keep current gains" drops
the result; a new auto-tune drops a pending one. After a take, "Undo auto-tune" gives back exactly
what was there: the gains and the link checkboxes ("Link roll & pitch": while it is on, the tuner
keeps roll = pitch and x = y; off, the tuned roll and pitch gains may differ).

Each generation and the check are flown in the job's batch chunks (`app.job.JobBackend`,
`Job.batch`), so they pause for any tab's interactive run between chunks. Cancel during the tuning
ends it after the generation in flight and the check still runs; Cancel during the check skips it
(the margins are still shown). A failure of the check is named in the status line; the folder is
free for the next run either way.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable

import quadsim
from quadsim.model.controllers import label_of
from quadsim.model.scenario import Gains
from quadsim.simulation.metrics import Metrics
from quadsim.studies.tune import (
    WARM_START,
    Constraints,
    TuneResult,
    fresh_scenarios,
    tune,
)
from quadsim_app.job import CANCELLED, FAILED, QUEUED, Job, JobBackend
from quadsim_app.jobs import TabJobs
from quadsim_app.tune_preview import Preview, check_gains, spreads

log = logging.getLogger(__name__)

# label → (objective, constrained)
OBJECTIVE_CHOICES: dict[str, tuple[str, bool]] = {
    "robust-mean, constrained (recommended)": ("robust-mean", True),
    "robust-p95, constrained": ("robust-p95", True),
    "nominal, constrained": ("nominal", True),
    "nominal, unconstrained (the calm-world mirage)": ("nominal", False),
}
DEFAULT_CHOICE = next(iter(OBJECTIVE_CHOICES))
BUDGETS = ("200", "500", "1000", "2000")
ROBUST_RUNS = 8  # a budget-500 robust tune of the default mission, warm start included: 14.6 s on 2 cores at load 7
PREVIEW_RUNS = 32  # the check on fresh runs, per gain set
BEST_EVERY_S = 0.25  # at most 4 best-so-far paths drawn per second


class TuneFolder:
    """Widgets of the Auto-tune folder. scenario(): the Scenario the controls describe (ValueError
    naming the field); apply_gains(gains, links=None): show gains on the sliders (and rerun), with
    the link checkboxes `links` (label → checked) if given; links(controller): those checkboxes now;
    on_best(result, tune_result): the best-so-far flight, to draw (called on the job's thread);
    on_discard(): the tuned result was dropped (its path may go); jobs: the tab's share of the
    scheduler."""

    def __init__(self, gui, *, jobs: TabJobs, scenario: Callable[[], quadsim.Scenario],
                 apply_gains: Callable[..., None], links: Callable[[str], dict[str, bool]] = lambda name: {},
                 on_best: Callable[[quadsim.Result, TuneResult], None] | None = None,
                 on_discard: Callable[[], None] | None = None, order: float | None = None):
        self._jobs = jobs
        self._scenario, self._apply, self._on_best = scenario, apply_gains, on_best or (lambda r, t: None)
        self._on_discard = on_discard or (lambda: None)
        self._links = links
        self._lock = threading.Lock()
        self.job: Job | None = None
        self.before: Gains | None = None  # the gains before the last auto-tune (for undo)
        self.before_links: dict[str, bool] = {}  # and the link checkboxes then
        self.last: TuneResult | None = None
        self.preview: Preview | None = None  # the result the sliders have not taken yet
        self._stop = threading.Event()  # Cancel during the tuning: it ends, the check still runs
        self._checking = False  # the job is checking the result on fresh runs
        self._last_flown = 0.0
        self._heading, self._budget = "", 0  # of the job on its way
        c = Constraints()
        hint = (f"robust-mean / robust-p95: the mean / 95th percentile over {ROBUST_RUNS} runs per candidate, "
                f"each on a plant drawn around the vehicle ({spreads()}: "
                "quadsim.studies.tune.PLANT_SPREAD_PCT) under the world's random streams (a calm world has "
                "none: the plants differ); nominal: the MSE of the one run in this world. Constrained: every "
                f"loop's disk margin α ≥ {c.disk_margin:g} and delay margin ≥ {c.delay_factor:g} × (its delay + "
                f"{1e3 * c.latency_s:g} ms), a stable sampled loop, ≤ {100 * c.rotor_limit_share:g} % of samples "
                "with a rotor at a limit (quadsim.studies.tune.Constraints). Unconstrained nominal fits this one "
                "run and may leave gains that break on any other.")
        with gui.add_folder("Auto-tune", expand_by_default=True, order=order):  # the Auto-tune tab's only folder
            self.objective = gui.add_dropdown("Objective", tuple(OBJECTIVE_CHOICES), initial_value=DEFAULT_CHOICE,
                                              hint=hint)
            self.budget = gui.add_dropdown("Budget (candidates)", BUDGETS, initial_value="500")
            self.start_button = gui.add_button("Auto-tune", hint="CMA-ES on the selected controller's gains, from "
                                                                 "the current ones, within the slider ranges; "
                                                                 "then a preview against the current gains")
            self.progress = gui.add_progress_bar(0.0, visible=False, animated=True)
            self.cancel_button = gui.add_button("Cancel", visible=False, color="red")
            self.status = gui.add_markdown("")
            self.table = gui.add_markdown("", visible=False)
            self.warning = gui.add_markdown("", visible=False)
            self.take_button = gui.add_button("Take tuned gains", visible=False, color="green",
                                              hint="the sliders take the tuned gains (Undo auto-tune goes back)")
            self.keep_button = gui.add_button("Keep current gains", visible=False,
                                              hint="drop the tuned gains; the sliders stay as they are")
            self.undo_button = gui.add_button("Undo auto-tune", visible=False,
                                              hint="back to the gains and links from before the last auto-tune")
        self.start_button.on_click(lambda _e: self.start())
        self.cancel_button.on_click(lambda _e: self.cancel())
        self.take_button.on_click(lambda _e: self.take())
        self.keep_button.on_click(lambda _e: self.keep())
        self.undo_button.on_click(lambda _e: self.undo())

    @property
    def choice(self) -> tuple[str, bool]:
        """(objective, constrained) of the dropdown."""
        return OBJECTIVE_CHOICES[self.objective.value]

    # ---- actions --------------------------------------------------------------------------------

    def start(self) -> None:
        with self._lock:
            if self.job is not None:
                return
            try:
                sc = self._scenario()
            except ValueError as exc:
                self.status.content = f"⚠ cannot tune: {exc}"
                return
            had_preview = self.preview is not None
            self._hide_preview()
            objective, constrained = self.choice
            budget = self._budget = int(self.budget.value)
            self.before, self.before_links = sc.gains, dict(self._links(sc.gains.name))
            self.last, self._last_flown = None, 0.0  # the new job's own best-so-far
            self._stop, self._checking = threading.Event(), False
            self.progress.value = 0.0
            self.progress.visible = self.cancel_button.visible = True
            self.start_button.disabled = True
            self.undo_button.visible = False
            self._heading = (f"tuning **{label_of(sc.gains.name)}** on the {sc.trajectory.title} for "
                             f"**{objective}**{'' if constrained else ', unconstrained'}, {self.budget.value} "
                             "candidates" + ("" if objective == "nominal" else
                                             f" (after a nominal warm start of {WARM_START} one-run candidates)"))
            self.status.content = self._heading + " …"
            link = all(self.before_links.values())  # "Link roll & pitch" on: the tuner keeps them equal
            stop = self._stop
            self.job = self._jobs.submit(Job(lambda job: self._work(job, sc, objective, budget, link, constrained,
                                                                    stop, had_preview),
                                             name="auto-tune", on_update=self._update, on_done=self._done))

    def cancel(self) -> None:
        with self._lock:
            if self.job is None:
                return
            if self._checking:
                self.job.cancel()
                self.status.content += " skipping the check …"
            elif not self._stop.is_set():
                self._stop.set()
                self.status.content += " cancelling after this generation …"

    def take(self) -> None:
        """The sliders take the previewed gains (as `apply_gains` shows them); Undo goes back."""
        with self._lock:
            p = self.preview
            self._hide_preview()
        if p is None:
            return
        gains = p.result.best_gains
        self._apply(gains)
        after = self._links(gains.name)
        unlinked = [label for label, on in self.before_links.items() if on and not after.get(label, True)]
        note = "".join(f" “{label}” is off: the tuned gains differ." for label in unlinked)
        with self._lock:
            self.undo_button.visible = True
            self.status.content = f"taken: the sliders hold the tuned gains.{note} Undo goes back."

    def keep(self) -> None:
        """Drop the previewed gains: the sliders stay as they are."""
        with self._lock:
            p = self.preview
            self._hide_preview()
            if p is not None:
                self.status.content = "kept the current gains; the tuned ones are dropped"
        if p is not None:
            self._on_discard()

    def undo(self) -> None:
        with self._lock:
            before, links = self.before, self.before_links
            self.undo_button.visible = False
        if before is not None:
            self._apply(before, links=links)
            self.status.content = "gains and links from before the auto-tune restored"

    def close(self) -> None:
        with self._lock:
            if self.job is not None:
                self.job.cancel()

    def _hide_preview(self) -> None:
        """(lock held)"""
        self.preview = None
        self.table.visible = self.warning.visible = self.take_button.visible = self.keep_button.visible = False

    # ---- the job (its thread) ---------------------------------------------------------------------

    def _work(self, job: Job, scenario: quadsim.Scenario, objective: str, budget: int, link: bool = True,
              constrained: bool = True, stop: threading.Event | None = None, drop: bool = False) -> Preview:
        """The tuning, then the check (`_check`); drop: first take the dropped preview's path away
        (here, before any best-so-far path of this job is drawn)."""
        if drop:
            self._on_discard()
        stopped = stop or threading.Event()
        res = tune(scenario, objective=objective, budget=budget, runs=ROBUST_RUNS, seed=0, link=link,
                   constraints=Constraints() if constrained else None,
                   on_generation=lambda r: self._generation(job, scenario, budget, r),
                   should_stop=lambda: stopped.is_set() or job.cancelled, backend=JobBackend(job))
        with self._lock:
            if job is self.job:
                self.last, self._checking = res, True
        if job.proceed():  # the path of the result itself (the live one may be an older best)
            self._on_best(quadsim.simulate(scenario.with_(gains=res.best_gains)), res)
        return self._check(job, scenario, res)

    def _check(self, job: Job, scenario: quadsim.Scenario, res: TuneResult) -> Preview:
        """Both gain sets on the fresh runs and their margins (`Preview`); a failure of the runs is
        kept in the preview (error), a cancel skips them."""
        current, tuned = scenario.gains, res.best_gains
        runs: tuple[list[Metrics], list[Metrics]] = ([], [])
        error, cancelled = None, False
        scenarios: tuple[quadsim.Scenario, ...] = ()
        try:
            scenarios = fresh_scenarios(scenario, PREVIEW_RUNS)
            job.report(0.0)
            for k, sc in enumerate(scenarios):
                got = job.batch(sc, gains=[current, tuned], run_indices=[k, k])
                if len(got) < 2:
                    cancelled = True
                    break
                runs[0].append(got[0])
                runs[1].append(got[1])
                job.report((k + 1) / len(scenarios))
        except Exception as exc:  # the tuner's result stands; the folder names what went wrong
            log.warning("auto-tune: the check on fresh runs failed", exc_info=True)
            error = f"{type(exc).__name__}: {exc}" if not isinstance(exc, ValueError) else str(exc)
        if error is not None or cancelled:
            runs = ([], [])
        return Preview(scenario=scenario, result=res, current=check_gains(scenario, current, runs[0]),
                       tuned=check_gains(scenario, tuned, runs[1]), fresh_runs=len(scenarios) or PREVIEW_RUNS,
                       error=error, cancelled=cancelled)

    def _generation(self, job: Job, scenario: quadsim.Scenario, budget: int, r: TuneResult) -> None:
        with self._lock:
            if job is not self.job:
                return
            improved = self.last is None or r.best_cost < self.last.best_cost
            self.last = r
            now = time.monotonic()
            due = improved and now - self._last_flown > BEST_EVERY_S
            if due:
                self._last_flown = now
        job.report(r.evaluations / budget)
        if due and job.proceed():
            self._on_best(quadsim.simulate(scenario.with_(gains=r.best_gains)), r)

    # ---- the job's notifications (the scheduler's notifier thread) ----------------------------------

    def _update(self, job: Job) -> None:
        with self._lock:
            if job is not self.job or job.cancelled:
                return
            r = self.last
            if job.state == QUEUED:
                self.status.content = f"{self._heading}: {job.queue_text()}"
            elif r is None:
                self.status.content = self._heading + " …"
            elif self._checking:
                self.progress.value = round(min(100.0, 100.0 * job.progress), 1)
                self.status.content = (f"checking the current and the tuned gains on {PREVIEW_RUNS} fresh runs: "
                                       f"{round(job.progress * PREVIEW_RUNS)} / {PREVIEW_RUNS} …")
            else:
                self.progress.value = round(min(100.0, 100.0 * job.progress), 1)
                self.status.content = (f"{r.evaluations} / {self._budget} candidates · best cost "
                                       f"**{r.best_cost:.4g}** m² (start {r.start_cost:.4g}) · {r.wall_s:.1f} s")

    def _done(self, job: Job) -> None:
        """The job ended: the folder shows the preview (the sliders stay) and is free for the next
        run (`job` is cleared last, so a caller waiting for it sees the final state)."""
        with self._lock:
            if job is not self.job:
                return
            p: Preview | None = job.result if isinstance(job.result, Preview) else None
            self.progress.visible = self.cancel_button.visible = False
            self.start_button.disabled = False
            self._checking = False
            if job.state == FAILED:
                log.warning("auto-tune failed: %s", job.error)
                self.status.content = f"⚠ auto-tune failed: {job.error}"
            elif p is None:
                self.status.content = "auto-tune cancelled before it started" if job.state == CANCELLED else ""
            else:
                res = self.last = p.result
                how = "cancelled; best so far" if res.stopped else "done"
                ratio = res.start_cost / res.best_cost if res.best_cost > 0 else math.inf
                head = (f"{how}: **{res.objective}** {res.best_mse_m2:.4g} m² (cost {res.best_cost:.4g}, "
                        f"{ratio:.3g}× below the start) after {res.evaluations} candidates, {res.runs_flown} runs "
                        f"in {res.wall_s:.1f} s.")
                if p.error is not None:
                    self.status.content = f"⚠ {head} The check on fresh runs failed: {p.error}"
                else:
                    skipped = " The check on fresh runs was skipped." if p.cancelled else ""
                    self.status.content = (f"{head}{skipped} The sliders are unchanged: take the tuned gains or "
                                           "keep the current ones.")
                self.preview = p
                self.table.content = p.markdown()
                warn = p.warnings()
                self.warning.content = "\n\n".join(f"⚠ {w}" for w in warn)
                self.warning.visible = bool(warn)
                self.table.visible = self.take_button.visible = self.keep_button.visible = True
            self.job = None
