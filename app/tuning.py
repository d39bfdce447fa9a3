"""The Auto-tune folder of a tab: CMA-ES on the current scenario (quadsim.studies.tune), on a thread of its
own, with a progress bar, a cancel and an undo.

"Auto-tune" freezes the scenario the controls describe (trajectory, world, start, the selected
controller's gains as the start point) and tunes that controller's gains for the chosen objective
and budget. After every generation the best-so-far gains are flown (one `simulate` with paths) and
handed to `on_best`, which shows their path and MSE live; nothing is written to the sliders while
it runs. At the end (or on Cancel, with the best so far) the sliders take the best gains through
`apply_gains`, and "Undo auto-tune" gives back the gains from before. A change of the controls
while it runs does not stop it: the tuned scenario is the one frozen at the start, and the status
line says so.

The robust objectives need a disturbance (the Disturbances folder); they fly `runs` Monte-Carlo
runs per candidate. Generations are compiled batches on all cores (numba's OpenMP layer takes
concurrent calls from several tabs; they share the CPU).
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable

import quadsim
from quadsim.model.controllers import label_of
from quadsim.studies.tune import OBJECTIVES, TuneResult, tune

log = logging.getLogger(__name__)

BUDGETS = ("200", "500", "1000", "2000")
ROBUST_RUNS = 8


class TuneJob:
    """One tuning run on its own daemon thread; cancel() stops it after the current generation."""

    def __init__(self, scenario: quadsim.Scenario, objective: str, budget: int, *, on_generation, on_done):
        self.scenario, self.objective, self.budget = scenario, objective, budget
        self.cancelled = threading.Event()
        self._on_generation, self._on_done = on_generation, on_done
        self.thread = threading.Thread(target=self._work, name="quadsim-autotune", daemon=True)

    def start(self) -> TuneJob:
        self.thread.start()
        return self

    def cancel(self) -> None:
        self.cancelled.set()

    def _work(self) -> None:
        try:
            res = tune(self.scenario, objective=self.objective, budget=self.budget, runs=ROBUST_RUNS, seed=0,
                       on_generation=lambda r: self._on_generation(self, r), should_stop=self.cancelled.is_set)
        except Exception as exc:  # never let the job take the server down
            log.exception("auto-tune failed")
            self._on_done(self, None, f"{type(exc).__name__}: {exc}")
            return
        self._on_done(self, res, None)


class TunePanel:
    """Widgets of the Auto-tune folder. scenario(): the Scenario the controls describe (ValueError
    naming the field); apply_gains(gains): show gains on the sliders (and rerun); on_best(result,
    tune_result): the best-so-far flight, to draw (called on the tuning thread)."""

    def __init__(self, gui, *, scenario: Callable[[], quadsim.Scenario], apply_gains: Callable[[object], None],
                 on_best: Callable[[quadsim.Result, TuneResult], None] | None = None, order: float | None = None):
        self._scenario, self._apply, self._on_best = scenario, apply_gains, on_best or (lambda r, t: None)
        self._lock = threading.Lock()
        self.job: TuneJob | None = None
        self.before = None  # the gains before the last auto-tune (for undo)
        self.last: TuneResult | None = None
        self._last_flown = 0.0
        with gui.add_folder("Auto-tune", expand_by_default=False, order=order):
            self.objective = gui.add_dropdown("Objective", OBJECTIVES, initial_value="nominal",
                                              hint="nominal: the MSE in this world; robust-mean / robust-p95: "
                                                   f"mean / 95th percentile over {ROBUST_RUNS} Monte-Carlo runs "
                                                   "of the Disturbances (the same random streams for every "
                                                   "candidate)")
            self.budget = gui.add_dropdown("Budget (candidates)", BUDGETS, initial_value="500")
            self.start_button = gui.add_button("Auto-tune", hint="CMA-ES on the selected controller's gains, from "
                                                                 "the current ones, within the slider ranges")
            self.progress = gui.add_progress_bar(0.0, visible=False, animated=True)
            self.cancel_button = gui.add_button("Cancel", visible=False, color="red")
            self.undo_button = gui.add_button("Undo auto-tune", visible=False,
                                              hint="back to the gains from before the last auto-tune")
            self.status = gui.add_markdown("")
        self.start_button.on_click(lambda _e: self.start())
        self.cancel_button.on_click(lambda _e: self.cancel())
        self.undo_button.on_click(lambda _e: self.undo())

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
            objective = self.objective.value
            if objective != "nominal" and sc.disturbance.calm:
                self.status.content = (f"⚠ **{objective}** needs a disturbance: pick a world in the Disturbances "
                                       "folder (in a calm world every run is the nominal one)")
                return
            self.before = sc.gains
            self.last, self._last_flown = None, 0.0  # the new job's own best-so-far
            self.job = TuneJob(sc, objective, int(self.budget.value), on_generation=self._generation,
                               on_done=self._done)
            self.progress.value = 0.0
            self.progress.visible = self.cancel_button.visible = True
            self.start_button.disabled = True
            self.undo_button.visible = False
            self.status.content = (f"tuning **{label_of(sc.gains.name)}** on the {sc.trajectory.title} for "
                                   f"**{objective}**, {self.budget.value} candidates …")
            self.job.start()

    def cancel(self) -> None:
        with self._lock:
            if self.job is not None:
                self.job.cancel()
                self.status.content += " cancelling after this generation …"

    def undo(self) -> None:
        with self._lock:
            before = self.before
            self.undo_button.visible = False
        if before is not None:
            self._apply(before)
            self.status.content = "gains from before the auto-tune restored"

    def close(self) -> None:
        with self._lock:
            if self.job is not None:
                self.job.cancel()

    # ---- job callbacks (tuning thread) ------------------------------------------------------------

    def _generation(self, job: TuneJob, r: TuneResult) -> None:
        with self._lock:
            if job is not self.job:
                return
            self.progress.value = round(min(100.0, 100.0 * r.evaluations / job.budget), 1)
            self.status.content = (f"{r.evaluations} / {job.budget} candidates · best cost **{r.best_cost:.4g}** m² "
                                   f"(start {r.start_cost:.4g}) · {r.wall_s:.1f} s")
            improved = self.last is None or r.best_cost < self.last.best_cost
            self.last = r
            now = time.monotonic()
            due = improved and now - self._last_flown > 0.25  # at most 4 drawn paths per second
            if due:
                self._last_flown = now
        if due:
            flown = quadsim.simulate(job.scenario.with_(gains=r.best_gains))
            self._on_best(flown, r)

    def _done(self, job: TuneJob, res: TuneResult | None, error: str | None) -> None:
        """The job ended: the sliders take its best gains, then the folder says so and is free for
        the next run (`job` is cleared last, so a caller waiting for it sees the final state)."""
        with self._lock:
            if job is not self.job:
                return
        if res is not None:
            self._apply(res.best_gains)
        with self._lock:
            self.progress.visible = self.cancel_button.visible = False
            self.start_button.disabled = False
            if res is None:
                self.status.content = f"⚠ auto-tune failed: {error}"
            else:
                self.last = res
                how = "cancelled; best so far" if res.stopped else "done"
                ratio = res.start_cost / res.best_cost if res.best_cost > 0 else math.inf
                self.undo_button.visible = True
                self.status.content = (f"{how}: **{res.objective}** {res.best_mse_m2:.4g} m² (cost "
                                       f"{res.best_cost:.4g}, {ratio:.3g}× below the start) after {res.evaluations} "
                                       f"candidates, {res.runs_flown} runs in {res.wall_s:.1f} s. The sliders hold "
                                       "the result; Undo goes back.")
            self.job = None
