"""Automatic tuning of one controller's gains against a simulated mission, with CMA-ES (the `cmaes`
package, ask/tell with bounds).

The search space is every numeric gain of the controller's record (`controllers.gain_fields`),
inside the ranges its metadata declares: linear for the PD gains, log₁₀ for the LQR weights and
the SE(3) gains (ControllerSpec.tune_log). Booleans and choices (LQR input units, feedforward
flags) keep the starting gains' values.

Objectives (lower is better), each a cost per candidate:
    nominal      the candidate's cost in the scenario's own world (run index 0)
    robust-mean  the mean cost over `runs` Monte-Carlo runs (run indices 0 … runs−1)
    robust-p95   their 95th percentile
Every candidate flies the same random streams (common random numbers), so candidates differ by
their gains only. The cost of one run is its MSE [m²] times (1 + SAT_WEIGHT · the share of samples
with a rotor at a limit); a diverged run costs DIVERGED_COST, more than any run that stays within
the divergence bound can cost. Each generation is one compiled batch
(`batch.simulate_batch`) on all cores.

    import quadsim
    from quadsim.studies.tune import tune
    res = tune(quadsim.Scenario(), budget=2000)
    res.best_gains, res.best_cost

(`tune` has a smaller example that runs.)
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from quadsim.extras import require
from quadsim.model.controllers import gain_fields, spec_of, with_entries
from quadsim.simulation.batch import simulate_batch
from quadsim.simulation.metrics import Metrics
from quadsim.simulation.simulate import Gains, Scenario

if TYPE_CHECKING:
    from quadsim.studies.sweep import Backend

OBJECTIVES = ("nominal", "robust-mean", "robust-p95")
METHODS = ("cma-es", "random")
SAT_WEIGHT = 20.0  # cost = MSE·(1 + SAT_WEIGHT·share of samples with a rotor at a limit)
DIVERGED_COST = 1e4  # [m²]: above any flown run's cost, at most (1 + SAT_WEIGHT)·(10 m bound)² = 2100
LOG_FLOOR = 1e-3  # a log-space gain's lower bound, as a fraction of its upper bound, when the metadata says 0


@dataclass(frozen=True)
class Dimension:
    """One searched gain: gains field, index in its vector, bounds [lo, hi] (physical), log: searched
    as log₁₀."""

    field: str
    index: int
    lo: float
    hi: float
    log: bool

    @property
    def name(self) -> str:
        return f"{self.field}[{self.index}]"


def search_space(gains: Gains, *, log: bool | None = None) -> list[Dimension]:
    """The searched dimensions of a gains record: every entry of its numeric vector fields, bounded
    by the field metadata (lo, hi); log (default: the controller's ControllerSpec.tune_log, or the
    field's 'log' scale) searches log₁₀."""
    spec = spec_of(gains.name)
    use_log = spec.tune_log if log is None else log
    dims: list[Dimension] = []
    for f in gain_fields(gains):
        val = getattr(gains, f.name)
        if not isinstance(val, tuple):
            continue
        meta = f.metadata
        is_log = meta["scale"] == "log" or use_log
        hi = float(meta["hi"])
        lo = float(meta["lo"])
        if is_log and lo <= 0.0:
            lo = hi * LOG_FLOOR
        dims.extend(Dimension(f.name, i, lo, hi, is_log) for i in range(len(val)))
    return dims


def _to_search(dims: Sequence[Dimension], gains: Gains) -> np.ndarray:
    x = []
    for d in dims:
        v = min(max(float(getattr(gains, d.field)[d.index]), d.lo), d.hi)
        x.append(math.log10(v) if d.log else v)
    return np.array(x)


def _bounds(dims: Sequence[Dimension]) -> np.ndarray:
    return np.array([[math.log10(d.lo), math.log10(d.hi)] if d.log else [d.lo, d.hi] for d in dims])


def gains_at(dims: Sequence[Dimension], base: Gains, x: Sequence[float] | np.ndarray) -> Gains:
    """The gains record `base` with the searched entries set from the search point x."""
    return with_entries(base, [(d.field, d.index) for d in dims],
                        [10.0 ** float(xi) if d.log else float(xi) for d, xi in zip(dims, x, strict=True)])


def run_cost(metrics: Metrics) -> float:
    """The cost of one run (module docstring)."""
    if metrics.status == "diverged" or not math.isfinite(metrics.mse_m2):
        return DIVERGED_COST
    return metrics.mse_m2 * (1.0 + SAT_WEIGHT * metrics.rotor_limit_fraction)


def _metrics(scenario: Scenario, gains: Sequence[Gains], run_indices: Sequence[int], backend: Backend | None,
             threads: int | None) -> Sequence[Metrics]:
    if backend is None:
        return simulate_batch(scenario, gains=gains, run_indices=run_indices, threads=threads).metrics
    return backend.metrics(scenario, gains, run_indices)


def costs(scenario: Scenario, candidates: Sequence[Gains], *, objective: str = "nominal", runs: int = 16,
          threads: int | None = None, backend: Backend | None = None) -> np.ndarray:
    """The objective's cost of each gains record in `candidates` (one batch on all cores, or on
    `backend`: a quadsim.studies.sweep backend, e.g. a DaskBackend)."""
    _check_objective(objective)
    return _costs_and_mse(scenario, candidates, objective, runs, threads, backend)[0]


def _costs_and_mse(scenario: Scenario, candidates: Sequence[Gains], objective: str, runs: int, threads: int | None,
                   backend: Backend | None) -> tuple[np.ndarray, np.ndarray]:
    """(cost, the same statistic of the plain MSE) per candidate, from one batch: nominal flies
    run 0, the robust objectives runs 0 … runs−1 (mean or 95th percentile over them)."""
    n, r = len(candidates), 1 if objective == "nominal" else runs
    gains = [g for g in candidates for _ in range(r)]
    ms = _metrics(scenario, gains, list(range(r)) * n, backend, threads)
    c = np.array([run_cost(m) for m in ms]).reshape(n, r)
    mse = np.array([m.mse_m2 for m in ms]).reshape(n, r)
    if objective == "robust-p95":
        return np.percentile(c, 95, axis=1), np.percentile(mse, 95, axis=1)
    return c.mean(axis=1), mse.mean(axis=1)


def _check_objective(objective: str) -> None:
    if objective not in OBJECTIVES:
        raise ValueError(f"objective: {objective!r} is not one of {', '.join(OBJECTIVES)}")


@dataclass(frozen=True)
class TuneResult:
    """The outcome of a tuning, as `tune` returns it (and passes to on_generation).

    Attributes
    ----------
    best_gains : gains record
        The best gains found (the starting gains if nothing beat them).
    best_cost : float
        The objective's cost of best_gains (module docstring).
    best_mse_m2 : float
        The objective's statistic of the plain MSE of the best gains [m²] (nominal: the run's
        MSE, what `quadsim run` prints; robust-mean / -p95: the mean / 95th percentile over the
        runs, what `quadsim montecarlo --runs` prints); equal to best_cost when no rotor
        saturates and no run diverges.
    start_cost : float
        The cost of the starting gains.
    evaluations : int
        Candidates flown, the start included; at most the budget (CMA-ES flies whole
        generations).
    runs_flown : int
        evaluations × runs.
    wall_s : float
        Wall-clock time [s].
    objective : str
        'nominal', 'robust-mean' or 'robust-p95'.
    runs : int
        Monte-Carlo runs per candidate (1 for nominal).
    method : str
        'cma-es' or 'random'.
    history : tuple of (int, float)
        (evaluations, best cost) after each generation.
    stopped : bool
        True if should_stop ended it early.

    Examples
    --------
    >>> from quadsim import Hover, Scenario
    >>> from quadsim.studies.tune import tune
    >>> res = tune(Scenario(trajectory=Hover(duration_s=0.5), start_m=(0.1, 0.0, 1.0)), budget=9, method="random")
    >>> res.evaluations, res.runs_flown, res.stopped, res.best_gains.name
    (9, 9, False, 'pd')
    >>> [(n, round(c, 6)) for n, c in res.history]
    [(1, 0.005918), (9, 0.00476)]
    >>> res.summary()["gains"] == res.best_gains.to_dict()
    True
    """

    best_gains: Gains
    best_cost: float
    best_mse_m2: float
    start_cost: float
    evaluations: int
    runs_flown: int
    wall_s: float
    objective: str
    runs: int
    method: str
    history: tuple[tuple[int, float], ...] = field(default=())
    stopped: bool = False

    def summary(self) -> dict[str, Any]:
        """JSON-ready: best_mse_m2, best_cost, evaluations, wall_s, objective, gains (the TOML gains
        dict) and the rest."""
        return {"best_mse_m2": self.best_mse_m2, "best_cost": self.best_cost, "start_cost": self.start_cost,
                "evaluations": self.evaluations,
                "runs_flown": self.runs_flown, "wall_s": self.wall_s, "objective": self.objective, "runs": self.runs,
                "method": self.method, "stopped": self.stopped, "controller": self.best_gains.name,
                "gains": self.best_gains.to_dict(), "history": [list(h) for h in self.history]}


def _check(scenario: Scenario, budget: int, runs: int, popsize: int | None, seed: int, sigma: float | None) -> None:
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or not 0 <= seed < 2**32:
        raise ValueError(f"seed: expected an integer in [0, 2³² − 1], got {seed!r}")
    if sigma is not None and (isinstance(sigma, bool) or not isinstance(sigma, int | float)
                              or not math.isfinite(sigma) or not 0.0 < sigma <= 1.0):
        raise ValueError(f"sigma: expected a number in (0, 1] (a share of the search box), got {sigma!r}")
    if not isinstance(scenario, Scenario):
        raise ValueError(f"scenario: expected a Scenario, got {type(scenario).__name__}")
    for name, value, lo in (("budget", budget, 2), ("runs", runs, 1)):
        if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < lo:
            raise ValueError(f"{name}: expected an integer ≥ {lo}, got {value!r}")
    if popsize is not None and (isinstance(popsize, bool) or not isinstance(popsize, int) or popsize < 2):
        raise ValueError(f"popsize: expected an integer ≥ 2, got {popsize!r}")


def tune(scenario: Scenario, *, objective: str = "nominal", budget: int = 2000, runs: int = 16, seed: int = 0,
         popsize: int | None = None, sigma: float | None = None, method: str = "cma-es",
         on_generation: Callable[[TuneResult], None] | None = None,
         should_stop: Callable[[], bool] | None = None, threads: int | None = None,
         backend: Backend | None = None) -> TuneResult:
    """Tune a scenario's gains against a simulated mission (module docstring: costs, objectives).

    The start point is scenario.gains; the search space is every numeric gain of its record
    (`search_space`). on_generation(best so far) is called after every generation; should_stop()
    is polled before each one (Ctrl-C, a cancel button): the result then holds the best so far.

    Parameters
    ----------
    scenario : Scenario
        The mission; its gains are the start point, its controller the one tuned.
    objective : {"nominal", "robust-mean", "robust-p95"}, default "nominal"
        What a candidate's cost is (module docstring).
    budget : int, default 2000
        At most this many candidate evaluations, the start included (≥ 2).
    runs : int, default 16
        Monte-Carlo runs per candidate for the robust objectives (≥ 1).
    seed : int, default 0
        Seeds CMA-ES or the random search, in [0, 2³² − 1].
    popsize : int, optional
        CMA-ES's population (≥ 2; default 4 + ⌊3 ln n⌋ doubled, n the number of gains searched).
    sigma : float, optional
        CMA-ES's initial step as a share of the search box, in (0, 1] (default ¼).
    method : {"cma-es", "random"}, default "cma-es"
        Seeded CMA-ES (the `cmaes` package: the `tune` extra), or uniform samples in the search
        box with the same budget (the baseline; no extra needed).
    on_generation : callable, optional
        Called with the TuneResult so far after every generation.
    should_stop : callable, optional
        Polled before each generation; True ends the tuning.
    threads : int, optional
        Worker threads of the batches run here (default: all cores).
    backend : Backend, optional
        Where the batches run (quadsim.studies.sweep; default: this process, `threads` cores).

    Returns
    -------
    TuneResult
        The best gains, their cost, the history.

    Raises
    ------
    ValueError
        For an unknown objective or method, a scenario that is not a Scenario, or a budget,
        runs, seed, popsize or sigma out of its range.
    quadsim.extras.MissingExtra
        For method "cma-es" without the cmaes package (before anything is flown).

    Examples
    --------
    >>> from quadsim import Hover, Scenario
    >>> from quadsim.studies.tune import tune
    >>> sc = Scenario(trajectory=Hover(duration_s=0.5), start_m=(0.1, 0.0, 1.0))
    >>> res = tune(sc, budget=9, popsize=4, seed=0)
    >>> res.method, res.evaluations, res.best_cost < res.start_cost
    ('cma-es', 9, True)
    >>> round(res.start_cost, 6), round(res.best_cost, 6)
    (0.005918, 0.002794)
    """
    _check_objective(objective)
    _check(scenario, budget, runs, popsize, seed, sigma)
    if method not in METHODS:
        raise ValueError(f"method: {method!r} is not one of {', '.join(METHODS)}")
    base = scenario.gains
    dims = search_space(base)
    bounds = _bounds(dims)
    CMA: Any = None
    if method == "cma-es":  # a missing extra is named before anything is flown
        CMA = require("cmaes", "tune", "auto-tuning with CMA-ES (--method random needs no extra)").CMA
    n_runs = 1 if objective == "nominal" else int(runs)
    t0 = time.perf_counter()
    c0, m0 = _costs_and_mse(scenario, [base], objective, n_runs, threads, backend)
    start_cost = float(c0[0])
    best_cost, best_gains, best_mse = start_cost, base, float(m0[0])
    evals, history, stopped = 1, [(1, start_cost)], False
    rng = np.random.default_rng(seed)
    lam = popsize or 2 * (4 + int(3 * math.log(len(dims))))
    opt = None
    if method == "cma-es":
        width = bounds[:, 1] - bounds[:, 0]
        x0 = np.clip(_to_search(dims, base), bounds[:, 0] + 1e-9 * width, bounds[:, 1] - 1e-9 * width)
        # a per-dimension scale through the bounds: CMA's sigma is relative to the box
        opt = CMA(mean=(x0 - bounds[:, 0]) / width, sigma=0.25 if sigma is None else float(sigma),
                  bounds=np.column_stack([np.zeros(len(dims)), np.ones(len(dims))]), seed=int(seed),
                  population_size=lam)

    def snapshot() -> TuneResult:
        return TuneResult(best_gains=best_gains, best_cost=best_cost, best_mse_m2=best_mse, start_cost=start_cost,
                          evaluations=evals, runs_flown=evals * n_runs, wall_s=time.perf_counter() - t0,
                          objective=objective,
                          runs=n_runs, method=method, history=tuple(history), stopped=stopped)

    while evals < budget:
        if should_stop is not None and should_stop():
            stopped = True
            break
        k = min(lam, budget - evals)
        if opt is not None and k < lam:
            break  # CMA-ES learns from whole generations only: the budget is an upper bound
        if opt is not None:
            unit = [opt.ask() for _ in range(opt.population_size)]
            pts = [bounds[:, 0] + u * (bounds[:, 1] - bounds[:, 0]) for u in unit]
        else:
            unit = None
            pts = [rng.uniform(bounds[:, 0], bounds[:, 1]) for _ in range(k)]
        cands = [gains_at(dims, base, p) for p in pts]
        c, mse = _costs_and_mse(scenario, cands, objective, n_runs, threads, backend)
        if opt is not None and unit is not None:  # unit: the generation CMA-ES asked for
            opt.tell(list(zip(unit, c.tolist(), strict=True)))
        evals += len(cands)
        i = int(np.argmin(c))
        if c[i] < best_cost:
            best_cost, best_gains, best_mse = float(c[i]), cands[i], float(mse[i])
        history.append((evals, best_cost))
        if on_generation is not None:
            on_generation(snapshot())
    return snapshot()


__all__ = ["DIVERGED_COST", "METHODS", "OBJECTIVES", "SAT_WEIGHT", "Dimension", "TuneResult", "costs", "gains_at",
           "run_cost", "search_space", "tune"]
