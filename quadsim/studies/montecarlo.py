"""Monte-Carlo robustness: one scenario flown N times, each run with its own random stream (seed,
run index) of turbulence and sensor noise, on the compiled batch path over all cores.

    mc = quadsim.montecarlo(scenario, runs=1000, seed=1, keep=5)
    mc.summary()["mse_m2_p95"], mc.success_rate, mc.paths[0].pos_m

Run i is exactly `simulate(scenario with that seed, run_index=i)`: the kept paths are re-flown
that way, and a result never depends on the thread count or on which other runs share the batch."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from quadsim.model.scenario import Scenario
from quadsim.simulation.batch import RunArrays, simulate_batch
from quadsim.simulation.metrics import Metrics
from quadsim.simulation.simulate import Result, simulate

if TYPE_CHECKING:
    from quadsim.studies.sweep import Backend

MAX_RUNS = 1_000_000


@dataclass(frozen=True)
class MonteCarloResult(RunArrays):
    """The runs of a Monte-Carlo study, as `montecarlo` returns it.

    Attributes
    ----------
    scenario : Scenario
        The scenario flown, with the seed used (`seed`).
    metrics : tuple of Metrics
        Per-run metrics, in run order (arrays over them: ``mse_m2``, ``max_error_m``,
        ``iterations``, ``status``).
    paths : dict of int to Result
        A few runs' full paths: run index → Result.
    wall_s : float
        Wall-clock time of the batch [s].
    runs, seed : int
        The number of runs; the disturbance's seed.
    success_rate : float
        Share of runs that reached the goal.

    Examples
    --------
    >>> from quadsim import Disturbance, Hover, Scenario, montecarlo
    >>> sc = Scenario(trajectory=Hover(duration_s=0.5), start_m=(0.1, 0.0, 1.0),
    ...               disturbance=Disturbance.preset("indoor"))
    >>> mc = montecarlo(sc, runs=16, seed=1, keep=2)
    >>> mc.runs, mc.seed, mc.success_rate, sorted(mc.paths)
    (16, 1, 1.0, [0, 1])
    >>> s = mc.summary()
    >>> s["n_reached_goal"], round(s["mse_m2_median"], 6), round(s["mse_m2_p95"], 6)
    (16, 0.005989, 0.006043)
    """

    scenario: Scenario
    metrics: tuple[Metrics, ...]
    paths: dict[int, Result] = field(default_factory=dict)
    wall_s: float = 0.0

    @property
    def runs(self) -> int:
        """The number of runs."""
        return len(self.metrics)

    @property
    def seed(self) -> int:
        """The seed of the random streams (the scenario's disturbance seed)."""
        return self.scenario.disturbance.seed

    @property
    def success_rate(self) -> float:
        """Share of runs that reached the goal (a run that reached it never diverged)."""
        return float(np.mean(self.status == "reached_goal")) if self.runs else float("nan")

    def summary(self) -> dict[str, Any]:
        """JSON-ready statistics: MSE mean, median, p95 and max [m²], success rate, divergences,
        the largest tracking error [m], and the wall time."""
        mse, status = self.mse_m2, self.status
        finite = mse[np.isfinite(mse)]

        def stat(f: Callable[[np.ndarray], Any]) -> float:
            return float(f(finite)) if len(finite) else float("nan")

        return {
            "runs": self.runs, "seed": self.seed,
            "mse_m2_mean": stat(np.mean), "mse_m2_median": stat(np.median),
            "mse_m2_p95": stat(lambda a: np.percentile(a, 95)), "mse_m2_max": stat(np.max),
            "success_rate": float(np.mean(status == "reached_goal")) if self.runs else float("nan"),
            "n_reached_goal": int(np.sum(status == "reached_goal")),
            "n_diverged": int(np.sum(status == "diverged")),
            "n_timeout": int(np.sum(status == "timeout")),
            "max_error_m": float(np.max(self.max_error_m)) if self.runs else float("nan"),
            "wall_s": self.wall_s,
        }


def montecarlo(scenario: Scenario, *, runs: int = 100, seed: int | None = None, keep: int = 0,
               threads: int | None = None, backend: Backend | None = None) -> MonteCarloResult:
    """Fly a scenario many times, each run under its own random stream.

    Run i (run indices 0 … runs−1) is exactly ``simulate(scenario with that seed, run_index=i)``
    (module docstring).

    Parameters
    ----------
    scenario : Scenario
        The flight; its disturbance's turbulence and sensor noise are what vary between runs.
    runs : int, default 100
        How many runs, 1 … MAX_RUNS.
    seed : int, optional
        The random streams' seed (default: the scenario's disturbance seed).
    keep : int, default 0
        How many runs (the first ones) to re-fly with their full paths (at most `runs`).
    threads : int, optional
        Worker threads (default: all cores).
    backend : Backend, optional
        Where the runs go (quadsim.studies.sweep: e.g. a DaskBackend; default: this process).

    Returns
    -------
    MonteCarloResult
        The per-run metrics, the kept paths and the wall time.

    Raises
    ------
    ValueError
        If `scenario` is not a Scenario, `runs` is not an integer in [1, MAX_RUNS], `keep` not
        one in [0, MAX_RUNS] or more than `runs`.

    Examples
    --------
    >>> from quadsim import Disturbance, Hover, Scenario, montecarlo, simulate
    >>> sc = Scenario(trajectory=Hover(duration_s=0.5), start_m=(0.1, 0.0, 1.0),
    ...               disturbance=Disturbance.preset("indoor"))
    >>> mc = montecarlo(sc, runs=16, seed=1)
    >>> mc.status.tolist().count("reached_goal"), round(float(mc.mse_m2.max()), 6)
    (16, 0.006072)
    >>> simulate(mc.scenario, run_index=3).metrics == mc.metrics[3]
    True
    """
    if not isinstance(scenario, Scenario):
        raise ValueError(f"scenario: expected a Scenario, got {type(scenario).__name__}")
    for name, value, lo in (("runs", runs, 1), ("keep", keep, 0)):
        if isinstance(value, bool) or not isinstance(value, int | np.integer) or not lo <= value <= MAX_RUNS:
            raise ValueError(f"{name}: expected an integer in [{lo}, {MAX_RUNS}], got {value!r}")
    if keep > runs:
        raise ValueError(f"keep: at most runs ({runs}), got {keep}")
    sc = scenario if seed is None else scenario.with_(disturbance=scenario.disturbance.with_(seed=seed))
    t0 = time.perf_counter()
    if backend is None:
        metrics = simulate_batch(sc, run_indices=range(int(runs)), threads=threads).metrics
    else:
        metrics = tuple(backend.metrics(sc, [sc.gains] * int(runs), list(range(int(runs)))))
    wall = time.perf_counter() - t0
    paths = {i: simulate(sc, run_index=i) for i in range(int(keep))}
    return MonteCarloResult(scenario=sc, metrics=metrics, paths=paths, wall_s=wall)


__all__ = ["MonteCarloResult", "montecarlo"]
