"""The Robustness section of a tab: Monte-Carlo runs of the drawn scenario under its disturbance.

After every nominal result, a second latest-wins worker flies N runs (run indices 0 … N−1 of the
disturbance's seed, exactly `quadsim.simulate(scenario, run_index=i)`) on two threads (the kernel
releases the GIL). They are drawn as a faint bundle of paths around the nominal one, an envelope
(median and p5–p95 of the tracking error over time) on an error plot, an MSE histogram, and a
summary (mean, p95, success rate). The nominal result never waits for them. A calm world has no
randomness (every run would be the nominal one), so nothing is flown then.

"Run 1000" flies 1000 runs, metrics only, on the compiled batch path in chunks, with a progress
bar and a cancel button; any change of the controls cancels it (it describes another scenario)."""

from __future__ import annotations

import math
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

import quadsim
from quadsim.simulation.batch import simulate_batch

DEFAULT_RUNS = 50
MAX_RUNS = 200
BIG_RUNS = 1000
BIG_CHUNK = 50
ENVELOPE_POINTS = 300
HIST_BINS = 20
_POOL = ThreadPoolExecutor(max_workers=2, thread_name_prefix="quadsim-mc")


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


def fly_bundle(scenario: quadsim.Scenario, runs: int) -> Bundle:
    """Runs 0 … runs−1 of `scenario`, full paths, on two threads."""
    t0 = time.perf_counter()
    results = tuple(_POOL.map(lambda i: quadsim.simulate(scenario, run_index=i), range(runs)))
    return Bundle(scenario, results, time.perf_counter() - t0)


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


def summary_markdown(mc: quadsim.MonteCarloResult, nominal_mse: float) -> str:
    """The summary line of Monte-Carlo runs: MSE mean and p95 (against the nominal run), success."""
    s = mc.summary()
    if not math.isfinite(s["mse_m2_mean"]):
        return f"Monte-Carlo, {mc.runs} runs: no finite MSE."
    ratio = f" ({s['mse_m2_mean'] / nominal_mse:.2g}× nominal)" if nominal_mse > 0 else ""
    return (f"**Monte-Carlo, {mc.runs} runs** ({mc.wall_s:.2f} s): MSE mean **{s['mse_m2_mean']:.4g}**, p95 "
            f"**{s['mse_m2_p95']:.4g}** m²{ratio} · reached goal **{100 * s['success_rate']:.0f} %**")


class BigRun:
    """The 1000-run job: metrics only, in chunks, cancellable (cancel() or a newer scenario)."""

    def __init__(self, scenario: quadsim.Scenario, runs: int, on_progress, on_done):
        self.scenario = scenario
        self.runs = runs
        self.cancelled = threading.Event()
        self._on_progress, self._on_done = on_progress, on_done
        self.thread = threading.Thread(target=self._work, name="quadsim-mc-1000", daemon=True)

    def start(self) -> BigRun:
        self.thread.start()
        return self

    def cancel(self) -> None:
        self.cancelled.set()

    def _work(self) -> None:
        t0 = time.perf_counter()
        metrics = []
        try:
            for start in range(0, self.runs, BIG_CHUNK):
                if self.cancelled.is_set():
                    break
                idx = range(start, min(start + BIG_CHUNK, self.runs))
                metrics += simulate_batch(self.scenario, run_indices=idx, threads=2).metrics
                self._on_progress(len(metrics) / self.runs)
        except Exception as exc:  # never let the job take the server down
            self._on_done(self, None, f"{type(exc).__name__}: {exc}")
            return
        if len(metrics) < self.runs:
            self._on_done(self, None, "cancelled")
            return
        mc = quadsim.MonteCarloResult(scenario=self.scenario, metrics=tuple(metrics), wall_s=time.perf_counter() - t0)
        self._on_done(self, mc, None)
