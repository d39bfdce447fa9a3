"""The Robustness folder of a tab: Monte-Carlo runs of the drawn scenario under its disturbance.

After every drawn result the folder hands a bundle job to the scheduler (latest-wins: a newer one
replaces it, taking its place in the queue): N runs (run indices 0 … N−1 of the disturbance's
seed, exactly `quadsim.simulate(scenario, run_index=i)`), on the job's cores (`Job.map`), with a
pause for interactive runs between them. They are drawn as a faint bundle of paths around the nominal one,
an envelope (median and p5–p95 of the tracking error over time) on an error plot
(`add_envelope`), an MSE histogram, and a summary (mean, p95, success rate) in the Result folder
(`add_summary`). The nominal result never waits for them. A calm world has no randomness (every run
would be the nominal one), so nothing is flown then.

"Run 1000" is a job too: 1000 runs, metrics only, on the compiled batch path in chunks
(`Job.batch`), with its place in the queue, a progress bar and a cancel button; any change of the
controls cancels it (it describes another scenario)."""

from __future__ import annotations

import collections
import html
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

import quadsim
from quadsim_app.job import CANCELLED, FAILED, QUEUED, RUNNING, Job
from quadsim_app.jobs import TabJobs
from quadsim_app.plots import PADDING, x_axis, y_axis
from quadsim_app.viser_internals import widget_id

DEFAULT_RUNS = 50
MAX_RUNS = 200
BIG_RUNS = 1000
ENVELOPE_POINTS = 300
HIST_BINS = 20


@dataclass(frozen=True)
class Bundle:
    """Monte-Carlo runs of one scenario: their Results (run order); `mc` holds the statistics."""

    scenario: quadsim.Scenario
    results: tuple[quadsim.Result, ...]
    wall_s: float

    @property
    def mc(self) -> quadsim.MonteCarloResult:
        """The runs as a MonteCarloResult (the statistics of `quadsim.studies.montecarlo`, one source)."""
        return quadsim.MonteCarloResult(scenario=self.scenario, metrics=tuple(r.metrics for r in self.results),
                                        wall_s=self.wall_s)

    @property
    def mse_m2(self) -> np.ndarray:
        return self.mc.mse_m2

    def envelope(self, points: int = ENVELOPE_POINTS):
        """(t (K,), median, p5, p95 (K,)) of the tracking error norm [m] over the runs, on the
        sample times up to the longest run (a run that ended counts with its last error)."""
        n = max(len(r.t_s) for r in self.results)
        dt = self.scenario.config.sample_s
        idx = np.unique(np.linspace(0, max(n - 1, 0), min(points, max(n, 1))).astype(int))
        err = np.empty((len(self.results), len(idx)))
        for k, r in enumerate(self.results):
            e = np.linalg.norm(r.error_m, axis=1) if len(r.t_s) else np.zeros(1)
            err[k] = e[np.minimum(idx, len(e) - 1)]
        p5, med, p95 = np.percentile(err, [5, 50, 95], axis=0)
        return idx * dt, med, p5, p95


def fly_bundle(job: Job, scenario: quadsim.Scenario, runs: int) -> Bundle | None:
    """Runs 0 … runs−1 of `scenario`, full paths, on the job's cores (None once the job is cancelled)."""
    t0 = time.perf_counter()
    results = job.map(lambda i: quadsim.simulate(scenario, run_index=i), range(runs))
    return None if results is None else Bundle(scenario, tuple(results), time.perf_counter() - t0)


def fly_many(job: Job, scenario: quadsim.Scenario, runs: int) -> quadsim.MonteCarloResult | None:
    """Runs 0 … runs−1 of `scenario`, metrics only, in the job's batch chunks (None once cancelled)."""
    t0 = time.perf_counter()
    metrics = job.batch(scenario, run_indices=range(runs), on_chunk=lambda n: job.report(n / runs))
    if len(metrics) < runs:
        return None
    return quadsim.MonteCarloResult(scenario=scenario, metrics=tuple(metrics), wall_s=time.perf_counter() - t0)


def histogram_series(mse_m2: np.ndarray, bins: int = HIST_BINS):
    """(x, counts) of a step-line histogram of finite MSEs (uPlot has no bars without JavaScript)."""
    v = mse_m2[np.isfinite(mse_m2)]
    if not len(v):
        return np.zeros(2), np.zeros(2)
    lo, hi = float(v.min()), float(v.max())
    if hi <= lo:
        hi = lo + max(abs(lo) * 1e-3, 1e-12)
    counts, edges = np.histogram(v, bins=bins, range=(lo, hi))
    x = np.repeat(edges, 2)[1:-1]
    y = np.repeat(counts.astype(float), 2)
    return np.r_[edges[0], x, edges[-1]], np.r_[0.0, y, 0.0]


_SUPERSCRIPT = str.maketrans("-0123456789", "⁻⁰¹²³⁴⁵⁶⁷⁸⁹")


def histogram_display(mse_m2: np.ndarray, bins: int = HIST_BINS):
    """(x, counts, exponent) of the histogram as drawn: x in units of 10^exponent m², the exponent
    that of the histogram's span, so the tick labels (uPlot's, 3 decimals at most) stay distinct."""
    x, y = histogram_series(mse_m2, bins)
    span = float(x.max() - x.min()) if len(x) else 0.0
    e = math.floor(math.log10(span)) if span > 0 and math.isfinite(span) else 0
    return x / 10.0 ** e, y, e


def mse_axis_label(exponent: int) -> str:
    """"MSE [m²]", or "MSE [10⁻³ m²]" for values in units of 10⁻³ m²."""
    return "MSE [m²]" if exponent == 0 else f"MSE [10{str(exponent).translate(_SUPERSCRIPT)} m²]"


def summary_markdown(mc: quadsim.MonteCarloResult, nominal_mse: float) -> str:
    """The summary line of Monte-Carlo runs: MSE mean and p95 (against the nominal run), success."""
    s = mc.summary()
    if not math.isfinite(s["mse_m2_mean"]):
        return f"Monte-Carlo, {mc.runs} runs: no finite MSE."
    ratio = f" ({s['mse_m2_mean'] / nominal_mse:.2g}× nominal)" if nominal_mse > 0 else ""
    return (f"**Monte-Carlo, {mc.runs} runs** ({mc.wall_s:.2f} s): MSE mean **{s['mse_m2_mean']:.4g}**, p95 "
            f"**{s['mse_m2_p95']:.4g}** m²{ratio} · reached goal **{100 * s['success_rate']:.0f} %**")


class MonteCarloFolder:
    """The Robustness folder under `gui` (module docstring). It draws into the tab's `scene` with the
    tab's `lock` held and inside `client.atomic()`; shown() is the drawn run (None: none),
    closed() whether the tab is gone; its jobs go to `jobs` (the tab's share of the scheduler)."""

    def __init__(self, gui, *, jobs: TabJobs, scene, client, lock: threading.RLock,
                 shown: Callable[[], quadsim.Result | None], closed: Callable[[], bool], order: float = 13.0):
        self._jobs, self._scene, self._client, self._lock = jobs, scene, client, lock
        self._shown, self._closed = shown, closed
        self.bundle: Bundle | None = None  # the Monte-Carlo runs on screen (of the drawn scenario)
        self.bundle_job: Job | None = None
        self.big_job: Job | None = None  # the running or queued 1000-run job
        self.big_result: quadsim.MonteCarloResult | None = None  # the last finished one
        self._big_finished = ""  # when it finished (HH:MM:SS, for the histogram's label)
        self._big_scenario: quadsim.Scenario | None = None
        self.latencies_s: collections.deque[float] = collections.deque(maxlen=2000)  # event → bundle drawn
        self.summary = self.envelope = None
        with gui.add_folder("Robustness", order=order, expand_by_default=True):  # open in the World tab
            self.enabled = gui.add_checkbox("Monte-Carlo runs", True,
                                            hint="fly the scenario N more times under its random disturbance "
                                                 "(turbulence, noise) after each change")
            self.runs = gui.add_number("Runs N", DEFAULT_RUNS, step=1, hint=f"2 … {MAX_RUNS}; each run its own "
                                                                             "random stream")
            self.big_button = gui.add_button(f"Run {BIG_RUNS}", hint=f"{BIG_RUNS} runs, metrics only: "
                                             "histogram and statistics")
            self.big_progress = gui.add_progress_bar(0.0, visible=False, animated=True)
            self.big_cancel = gui.add_button("Cancel", visible=False, color="red")
            self.big_md = gui.add_markdown("", visible=False)
            self.histogram = gui.add_uplot(
                (np.zeros(2), np.zeros(2)), ({"label": "MSE [m²]"}, {"label": "runs", "stroke": "#1f77b4",
                                                                     "fill": "rgba(31,119,180,0.25)"}),
                title="MSE histogram of the Monte-Carlo runs", scales={"x": {"time": False, "auto": True}},
                axes=(x_axis(mse_axis_label(0)), y_axis("runs")), padding=PADDING, height=170, visible=False)
        self.limits = {widget_id(self.runs): (2, MAX_RUNS)}
        self.enabled.on_update(lambda _e: self._settings_changed())
        self.runs.on_update(lambda _e: self._settings_changed())
        self.big_button.on_click(lambda _e: self.start_big())
        self.big_cancel.on_click(lambda _e: self.cancel_big())

    def add_summary(self, gui) -> None:
        """The summary line, beside the drawn run's MSE (in the Result folder)."""
        self.summary = gui.add_markdown("", visible=False)

    def add_envelope(self, gui, *, height: int) -> None:
        """The envelope plot: the nominal error, the Monte-Carlo median and p5–p95 (beside the plots)."""
        self.envelope = gui.add_uplot(
            (np.zeros(2),) * 5,
            ({"label": "t [s]"}, {"label": "nominal", "stroke": "#d62728", "width": 1.5},
             {"label": "MC median", "stroke": "#1f77b4", "width": 1.2},
             {"label": "p5", "stroke": "rgba(31,119,180,0.4)", "width": 0.5},
             {"label": "p95", "stroke": "rgba(31,119,180,0.4)", "width": 0.5}),
            bands=({"series": (4, 3), "fill": "rgba(31,119,180,0.15)"},),
            title="Tracking error ‖p − p_des‖ [mm]: nominal, Monte-Carlo median and p5–p95",
            scales={"x": {"time": False, "auto": True}}, cursor={"sync": {"key": "quadsim-time"}},
            axes=(x_axis("t [s]"), y_axis("‖error‖ [mm]")), padding=PADDING, height=height, visible=False)

    def wait_idle(self, timeout: float = 60.0) -> bool:
        """Block until the newest bundle job has finished and been drawn (True) or the timeout passes."""
        deadline = time.monotonic() + timeout
        while True:
            job = self.bundle_job
            if job is None:
                return True
            if not job.wait(max(0.0, deadline - time.monotonic())):
                return False
            if job is self.bundle_job or self.bundle_job is None:
                return True

    # ---- the drawn run (the tab's lock held, inside client.atomic()) ----------------------------

    def follow(self, result: quadsim.Result, t_event: float) -> None:
        """A run was drawn: fly its Monte-Carlo bundle, or say why not. t_event: the GUI event it
        answers (bundle latency is measured from it)."""
        sc = result.scenario
        if self.big_job is not None and self._big_scenario != sc:
            self.cancel_big()  # it describes another scenario now
        if self.big_result is not None and self.big_result.scenario != sc:
            self.big_result = None
            self.big_md.visible = False
        if not self.enabled.value:
            self._drop_bundle("")
            return
        if not sc.disturbance.random:
            self._drop_bundle("<small>Monte-Carlo: the world is deterministic (no turbulence or noise), so every "
                              "run is the nominal one. Pick a disturbance to see the spread.</small>")
            return
        n = self.runs.value
        if not float(n).is_integer():
            self._drop_bundle(f"<small>Monte-Carlo: Runs N must be a whole number, got {n:g}.</small>")
            return
        n = int(n)
        self.summary.content = f"<small>Monte-Carlo: flying {n} runs…</small>"
        self.summary.visible = True
        job = Job(lambda job: fly_bundle(job, sc, n), name="monte-carlo",
                  on_update=lambda job: self._bundle_update(job, n),
                  on_done=lambda job: self._bundle_done(job, sc, t_event))
        self.bundle_job = self._jobs.submit(job, replace=self.bundle_job)

    def clear(self) -> None:
        """No run is drawn: no bundle, no 1000-run job."""
        self._drop_bundle("")
        self.cancel_big()

    # ---- the bundle ------------------------------------------------------------------------------

    def _drop_bundle(self, text: str) -> None:
        if self.bundle_job is not None:
            self.bundle_job.cancel()
            self.bundle_job = None
        self._show(None, text)

    def _bundle_update(self, job: Job, runs: int) -> None:
        with self._lock:
            if job is not self.bundle_job or self._closed():
                return
            text = (f"<small>Monte-Carlo: {runs} runs, {job.queue_text()}</small>" if job.state == QUEUED
                    else f"<small>Monte-Carlo: flying {runs} runs…</small>")
            if self.summary.content != text:
                self.summary.content = text

    def _bundle_done(self, job: Job, scenario: quadsim.Scenario, t_event: float) -> None:
        with self._lock:
            if self._closed() or job is not self.bundle_job:
                return  # superseded
            self.bundle_job = None
            shown = self._shown()
            if shown is None or scenario != shown.scenario or not self.enabled.value or job.state == CANCELLED:
                return  # stale: the controls describe another run now
            with self._client.atomic():
                if job.state == FAILED:
                    self._show(None, f"<small>Monte-Carlo failed: {html.escape(job.error)}</small>")
                else:
                    self._show(job.result, summary_markdown(job.result.mc, shown.metrics.mse_m2))
            self._client.flush()
            self.latencies_s.append(time.time() - t_event)

    def _show(self, bundle: Bundle | None, text: str) -> None:
        """Draw a bundle (None: clear it) and the summary line (lock held)."""
        self.bundle = bundle
        self.summary.content = text
        self.summary.visible = bool(text)
        self._scene.show_bundle(bundle.results if bundle is not None else None)
        if bundle is None:
            self.envelope.visible = False
            if self.big_result is None:
                self.histogram.visible = False
            return
        t, med, p5, p95 = bundle.envelope()
        shown = self._shown()
        nominal = np.linalg.norm(shown.error_m, axis=1) if shown is not None else np.zeros(1)
        nom = nominal[np.minimum(np.round(t / bundle.scenario.config.sample_s).astype(int), len(nominal) - 1)]
        self.envelope.data = (t, 1e3 * nom, 1e3 * med, 1e3 * p5, 1e3 * p95)
        self.envelope.visible = True
        if self.big_result is None:
            self._draw_histogram(bundle.mse_m2)
            self._label_histogram(f"the {len(bundle.results)} Monte-Carlo runs of the drawn run")
            self.histogram.visible = True

    def _settings_changed(self) -> None:
        with self._lock:
            shown = self._shown()
            if shown is not None and not self._closed():
                self.follow(shown, time.time())

    # ---- Run 1000 --------------------------------------------------------------------------------

    def start_big(self) -> None:
        with self._lock:
            shown = self._shown()
            if shown is None:
                self.big_md.content = "Nothing to fly: the controls describe no valid run."
                self.big_md.visible = True
                return
            self.cancel_big()
            sc = shown.scenario
            self.big_progress.value = 0.0
            self.big_progress.visible = self.big_cancel.visible = True
            self.big_button.disabled = True
            self.big_md.content = f"Flying {BIG_RUNS} runs…" + self._previous_note()
            self.big_md.visible = True
            self._big_scenario = sc
            self.big_job = self._jobs.submit(Job(lambda job: fly_many(job, sc, BIG_RUNS), name=f"run-{BIG_RUNS}",
                                                 on_update=self._big_update, on_done=self._big_done))

    def cancel_big(self) -> None:
        job = self.big_job
        if job is not None:
            job.cancel()

    def _big_update(self, job: Job) -> None:
        with self._lock:
            if self._closed() or job is not self.big_job:
                return
            if job.state == QUEUED:
                text = f"{BIG_RUNS} runs: {job.queue_text()}"
            else:
                done = round(job.progress * BIG_RUNS)
                text = f"Flying {BIG_RUNS} runs… {done} done" + (f"<br><small>{html.escape(job.note)}</small>"
                                                                 if job.note else "")
                if job.state == RUNNING:
                    self.big_progress.value = round(100.0 * job.progress, 1)
            text += self._previous_note()
            if self.big_md.content != text:
                self.big_md.content = text

    def _previous_note(self) -> str:
        """What the histogram shows while a newer Run 1000 flies or after it was cancelled (lock held)."""
        if self.big_result is None or not self.histogram.visible:
            return ""
        return (f"<br><small>The histogram shows the previous {BIG_RUNS} runs of this scenario (finished "
                f"{self._big_finished}).</small>")

    def _draw_histogram(self, mse_m2: np.ndarray) -> None:
        x, y, e = histogram_display(mse_m2)
        axes = (x_axis(mse_axis_label(e)), y_axis("runs"))
        if self.histogram.axes != axes:
            self.histogram.axes = axes
        self.histogram.data = (x, y)

    def _label_histogram(self, what: str) -> None:
        title = f"MSE histogram: {what}"
        if self.histogram.title != title:
            self.histogram.title = title

    def _big_done(self, job: Job) -> None:
        with self._lock:
            if self._closed() or job is not self.big_job:
                return
            try:
                self.big_progress.visible = self.big_cancel.visible = False
                self.big_button.disabled = False
                if job.state == CANCELLED:
                    done = round(job.progress * BIG_RUNS)
                    self.big_md.content = (f"{BIG_RUNS}-run job cancelled after {done} runs (not kept)."
                                           + self._previous_note())
                    return
                if job.state == FAILED:
                    self.big_md.content = f"{BIG_RUNS}-run job failed: {html.escape(job.error)}."
                    return
                mc = self.big_result = job.result
                shown = self._shown()
                self.big_md.content = summary_markdown(mc, shown.metrics.mse_m2 if shown is not None else math.nan)
                self._big_finished = time.strftime("%H:%M:%S")
                self._draw_histogram(mc.mse_m2)
                self._label_histogram(f"Run {BIG_RUNS} of the drawn scenario (finished {self._big_finished})")
                self.histogram.visible = True
            finally:
                self.big_job = None  # last: whoever sees the job gone sees what it left on the panel
