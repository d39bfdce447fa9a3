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
The robust objectives fly each run r on a plant drawn around the scenario's vehicle (`plant_draws`:
mass ±10 %, inertia ±10 %, kF ±5 %, motor dynamics ±30 %, uniform; the controller keeps the
scenario's model) with the world's run-r random streams. The draws are fixed by the tune seed and
every candidate flies the same streams and plants (common random numbers), so candidates differ by
their gains only. The cost of one run is its MSE [m²] times (1 + SAT_WEIGHT · the share of samples
with a rotor at a limit); a diverged run costs DIVERGED_COST, more than any run that stays within
the divergence bound can cost. Each generation is one compiled batch
(`batch.simulate_batch`) on all cores per plant (nominal: one).

Constraints (`Constraints`, on by default; None: unconstrained): per loop of the linear analysis
on the scenario's vehicle (`quadsim.analysis.loop_margins`: the numbers of `analyze` the
constraints read), a disk margin α ≥ 0.35 and a delay margin ≥ 2 × (the loop's delay + 5 ms of
latency the gains must survive), the sampled closed loop stable, and at most 5 % of samples with
a rotor at a limit in the flights. A point that breaks one
costs INFEASIBLE_COST + VIOLATION_SCALE · (its violation, a sum of relative shortfalls), so every
feasible point beats every infeasible one and the infeasible ones are ordered by how far they
are from the feasible set. The analysis (2-5 ms) is run only for candidates whose flight cost
could beat the incumbent, cheapest first, and cached by `quadsim.analysis.depends_on`.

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
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from quadsim.extras import require
from quadsim.model.controllers import gain_fields, spec_of, with_entries
from quadsim.model.scenario import Gains, Scenario
from quadsim.model.vehicle import Vehicle
from quadsim.simulation.batch import simulate_batch
from quadsim.simulation.metrics import Metrics

if TYPE_CHECKING:
    from quadsim.analysis import MarginSummary
    from quadsim.studies.sweep import Backend

OBJECTIVES = ("nominal", "robust-mean", "robust-p95")
"""The objectives: one flight's cost, or the mean or 95th percentile over plants drawn around the vehicle."""
METHODS = ("cma-es", "random")
"""The search methods: CMA-ES (the cmaes package) or uniform random points in the search box."""
SAT_WEIGHT = 20.0
"""A run's cost is MSE·(1 + SAT_WEIGHT·the share of its samples with a rotor at a limit)."""
DIVERGED_COST = 1e4
"""A diverged run's cost [m²]: above any flown run's, at most (1 + SAT_WEIGHT)·(10 m bound)² = 2100."""
INFEASIBLE_COST = 1e5
"""The least cost of a candidate that breaks a constraint: above any feasible cost (≤ DIVERGED_COST)."""
VIOLATION_SCALE = 1e4
"""The cost of one unit of constraint violation, above INFEASIBLE_COST (graded, so a search walks back)."""
IMPROVE_REL = 1e-3  # improved: best_cost < (1 − IMPROVE_REL)·start_cost
PLANT_SPREAD_PCT = {"mass": 10.0, "inertia": 10.0, "k_f": 5.0, "motor": 30.0}
"""The robust objectives' plants: each parameter drawn uniform within ± these [%] of the vehicle's."""
POSITION_LINK = (("kp_pos", (0, 1)), ("kd_pos", (0, 1)), ("kx", (0, 1)), ("kv", (0, 1)))  # x = y
WARM_START = 1000
"""The robust objectives' nominal pre-stage: its candidates, one flight each."""
WARM_SIGMA = 0.1
"""CMA-ES's step after a warm start, a share of the search box (0.25 from a cold start)."""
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
    also: tuple[int, ...] = ()  # linked entries of the same field, set to the same value

    @property
    def name(self) -> str:
        return f"{self.field}[{self.index}]"

    @property
    def names(self) -> tuple[str, ...]:
        return (self.name, *(f"{self.field}[{i}]" for i in self.also))


def search_space(gains: Gains, *, log: bool | None = None, link: bool = False) -> list[Dimension]:
    """The searched dimensions of a gains record: every entry of its numeric vector fields, bounded
    by the field metadata (lo, hi); log (default: the controller's ControllerSpec.tune_log, or the
    field's 'log' scale) searches log₁₀. link: the pairs of ControllerSpec.link (roll = pitch) and
    the position gains' x = y are one dimension each (for a vehicle with Ixx = Iyy)."""
    spec = spec_of(gains.name)
    use_log = spec.tune_log if log is None else log
    pairs: dict[str, list[tuple[int, ...]]] = {}
    if link:
        for name, idx in (*spec.link, *POSITION_LINK):
            pairs.setdefault(name, []).append(tuple(idx))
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
        linked = {j: tuple(p[1:]) for p in pairs.get(f.name, ()) for j in p[:1]}
        skipped = {j for p in pairs.get(f.name, ()) for j in p[1:]}
        dims.extend(Dimension(f.name, i, lo, hi, is_log, linked.get(i, ())) for i in range(len(val))
                    if i not in skipped)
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
    keys, vals = [], []
    for d, xi in zip(dims, x, strict=True):
        val = 10.0 ** float(xi) if d.log else float(xi)
        for i in (d.index, *d.also):
            keys.append((d.field, i))
            vals.append(val)
    return with_entries(base, keys, vals)


def plant_draws(vehicle: Vehicle, runs: int, seed: int = 0) -> tuple[Vehicle, ...]:
    """`runs` plants drawn around `vehicle`, uniform: mass ±10 %, inertia ±10 % (all three axes
    alike), kF ±5 % (kM with it), motor dynamics ±30 % (the motor lag k of a report-rotor
    vehicle with one, every rotor_dynamics coefficient of an identified one; ideal motors stay
    ideal) — PLANT_SPREAD_PCT. The same seed gives the same draws.

    Examples
    --------
    >>> from quadsim import Vehicle
    >>> a = plant_draws(Vehicle(motor_lag_per_s=30.0), 3, seed=1)
    >>> a == plant_draws(Vehicle(motor_lag_per_s=30.0), 3, seed=1), a == plant_draws(Vehicle(motor_lag_per_s=30.0), 3)
    (True, False)
    >>> all(0.027 <= v.mass_kg <= 0.033 and 21 <= v.motor_lag_per_s <= 39 for v in a)
    True
    """
    u = np.random.default_rng([int(seed), 0x9E3779B9]).uniform(-1.0, 1.0, (int(runs), 4))
    sp = PLANT_SPREAD_PCT
    out = []
    for m, i, k, mot in u:
        v = vehicle.with_errors(mass_pct=sp["mass"] * m, inertia_pct=sp["inertia"] * i, k_f_pct=sp["k_f"] * k)
        f = 1.0 + sp["motor"] / 100.0 * mot
        if v.rotor_model == "report":
            if v.motor_lag_per_s is not None:
                v = replace(v, motor_lag_per_s=v.motor_lag_per_s * f)
        else:
            v = replace(v, rotor_dynamics=tuple(c * f for c in v.rotor_dynamics))
        out.append(v)
    return tuple(out)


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
          threads: int | None = None, backend: Backend | None = None, seed: int = 0) -> np.ndarray:
    """The objective's flight cost of each gains record in `candidates` (no constraints; one batch
    per plant on all cores, or on `backend`: a quadsim.studies.sweep backend, e.g. a DaskBackend);
    seed: the plant draws' of the robust objectives (`plant_draws`)."""
    _check_objective(objective)
    plants = None if objective == "nominal" else plant_draws(scenario.vehicle, runs, seed)
    return _costs_and_mse(scenario, candidates, objective, runs, threads, backend, plants)[0]


def robust_scenarios(scenario: Scenario, runs: int, seed: int = 0) -> tuple[Scenario, ...]:
    """The scenarios the robust objectives fly, run r on the r-th plant of `plant_draws` (with the
    world's run-r streams: fly run_index=r): the controller keeps the scenario's model."""
    return tuple(scenario.with_(vehicle=v, controller_vehicle=scenario.design_vehicle)
                 for v in plant_draws(scenario.vehicle, runs, seed))


def _costs_and_mse(scenario: Scenario, candidates: Sequence[Gains], objective: str, runs: int, threads: int | None,
                   backend: Backend | None, plants: Sequence[Vehicle] | None = None,
                   sat: list[float] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(cost, the same statistic of the plain MSE) per candidate: nominal flies run 0 (one
    batch), the robust objectives runs 0 … runs−1 (mean or 95th percentile over them), run r on
    plants[r] when given (one batch per plant, over the candidates; else one batch). sat, when
    given, receives the mean rotor-limit share per candidate."""
    n, r = len(candidates), 1 if objective == "nominal" else runs
    if plants is None:
        gains = [g for g in candidates for _ in range(r)]
        ms = _metrics(scenario, gains, list(range(r)) * n, backend, threads)
    else:
        by_run = [_metrics(scenario.with_(vehicle=v, controller_vehicle=scenario.design_vehicle), list(candidates),
                           [k] * n, backend, threads) for k, v in enumerate(plants[:r])]
        ms = [by_run[k][i] for i in range(n) for k in range(r)]
    c = np.array([run_cost(m) for m in ms]).reshape(n, r)
    mse = np.array([m.mse_m2 for m in ms]).reshape(n, r)
    if sat is not None:
        sat.extend(np.array([m.rotor_limit_fraction for m in ms]).reshape(n, r).mean(axis=1).tolist())
    if objective == "robust-p95":
        return np.percentile(c, 95, axis=1), np.percentile(mse, 95, axis=1)
    return c.mean(axis=1), mse.mean(axis=1)


FRESH_SEED = 987_654
"""The fresh checks' default seed (a tune seeds its plants with its own seed, 0 by default)."""


@dataclass(frozen=True)
class FreshCheck:
    """How one gain set flies on plants and world streams never used in tuning (`fresh_check`).

    A diverged flight is a crash, not a large error: it makes mean_mse_m2 infinite, and p95_mse_m2
    too when more than 5 % of the runs diverge; mean_flown_mse_m2 is the mean over the others.

    Attributes
    ----------
    runs, seed : int
        The runs flown and the seed of their plants and streams (`fresh_scenarios`).
    mean_mse_m2, p95_mse_m2 : float
        Mean and 95th percentile of the runs' MSE [m²] (∞ for a diverged run).
    mean_flown_mse_m2 : float
        The mean MSE of the runs that did not diverge [m²] (NaN when all did).
    success_share : float
        The share of runs that did not diverge.
    reached_goal_share : float
        The share that reached the goal (status 'reached_goal').
    rotor_limit_share : float
        The mean share of samples with a rotor at a limit.
    """

    runs: int
    seed: int
    mean_mse_m2: float
    p95_mse_m2: float
    mean_flown_mse_m2: float
    success_share: float
    reached_goal_share: float
    rotor_limit_share: float

    @classmethod
    def of(cls, metrics: Sequence[Metrics], seed: int = FRESH_SEED) -> FreshCheck:
        """The statistics of the metrics of the runs of `fresh_scenarios` (run order)."""
        if not metrics:
            raise ValueError("metrics: expected the metrics of at least one run")
        div = np.array([m.status == "diverged" or not math.isfinite(m.mse_m2) for m in metrics])
        mse = np.where(div, np.inf, [m.mse_m2 for m in metrics])
        flown = mse[~div]
        return cls(runs=len(metrics), seed=int(seed), mean_mse_m2=float(np.mean(mse)),
                   p95_mse_m2=float(np.percentile(mse, 95, method="higher")),
                   mean_flown_mse_m2=float(np.mean(flown)) if flown.size else math.nan,
                   success_share=float(1.0 - div.mean()),
                   reached_goal_share=float(np.mean([m.status == "reached_goal" for m in metrics])),
                   rotor_limit_share=float(np.mean([m.rotor_limit_fraction for m in metrics])))

    def to_dict(self) -> dict[str, float | str]:
        """JSON-ready (∞ and NaN as the strings 'inf' and 'nan')."""
        return {k: (v if math.isfinite(v) else str(v)) for k, v in self.__dict__.items()}


def fresh_scenarios(scenario: Scenario, runs: int, seed: int = FRESH_SEED) -> tuple[Scenario, ...]:
    """The scenarios of a check on fresh runs (fly scenario r at run index r): run r on the r-th
    plant of `plant_draws(scenario.vehicle, runs, seed)`, in the scenario's world with its seed
    shifted by `seed` (its run-r streams), the controller keeping the scenario's model — the
    robust objectives' flights (`robust_scenarios`) on plants and streams a tune with another seed
    never flies."""
    if isinstance(runs, bool) or not isinstance(runs, int | np.integer) or runs < 1:
        raise ValueError(f"runs: expected an integer ≥ 1, got {runs!r}")
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or not 0 <= seed < 2**32:
        raise ValueError(f"seed: expected an integer in [0, 2³² − 1], got {seed!r}")
    d = scenario.disturbance
    return robust_scenarios(scenario.with_(disturbance=d.with_(seed=(d.seed + int(seed)) % 2**63)), int(runs),
                            int(seed))


def fresh_check(scenario: Scenario, gains: Sequence[Gains], *, runs: int = 400, seed: int = FRESH_SEED,
                threads: int | None = None, backend: Backend | None = None) -> tuple[FreshCheck, ...]:
    """Fly each gains record in `gains` on the `runs` scenarios of `fresh_scenarios(scenario, runs,
    seed)` (one batch per plant, every gain set on the same plants and streams) and summarise each
    (`FreshCheck`).

    Examples
    --------
    >>> from quadsim import Hover, PDGains, Scenario
    >>> from quadsim.studies.tune import fresh_check
    >>> a, = fresh_check(Scenario(trajectory=Hover(duration_s=0.5), start_m=(0.1, 0.0, 1.0)), [PDGains()], runs=4)
    >>> a.runs, a.success_share, a.mean_mse_m2 == a.mean_flown_mse_m2
    (4, 1.0, True)
    """
    n = len(gains)
    by_run = [_metrics(sc, list(gains), [k] * n, backend, threads)
              for k, sc in enumerate(fresh_scenarios(scenario, runs, seed))]
    return tuple(FreshCheck.of([r[i] for r in by_run], seed) for i in range(n))


def _check_objective(objective: str) -> None:
    if objective not in OBJECTIVES:
        raise ValueError(f"objective: {objective!r} is not one of {', '.join(OBJECTIVES)}")


@dataclass(frozen=True)
class Constraints:
    """What a tuned gain set must satisfy (`tune(constraints=...)`; None: nothing).

    One margin rule, the loop-at-a-time disk margin α, rather than GM and PM: α is one number per
    loop that stays meaningful when a loop crosses 0 dB several times (where the PM at one
    crossover says little, see quadsim.analysis) and it varies continuously with the gains, so its
    shortfall grades the penalty. α ≥ 0.35 guarantees ±3.1 dB of gain and ±19.7° of phase at once
    (a symmetric disk: GM = (2 + α)/(2 − α)); the report's PD has α ≥ 0.79 on every loop, in a
    calm and in an outdoor world.

    Attributes
    ----------
    disk_margin : float, default 0.35
        The least disk margin α of every loop (on the scenario's vehicle, with its delays).
    delay_factor : float, default 2.0
        Each loop's delay margin dm_s (the delay it tolerates on top of its own) ≥
        delay_factor × (the loop's delay, hold and the world's latency, + latency_s).
    latency_s : float, default 0.005
        A latency [s] the gains must tolerate beyond the scenario's own (a radio link, a slower
        estimator): the tuned-in-a-calm-world gains whose pitch loop tolerates 3.4 ms fail it.
    stable : bool, default True
        The sampled closed loop's poles inside the unit circle (`Analysis.stable`).
    rotor_limit_share : float, default 0.05
        The largest share of samples with a rotor at a limit (the flights' mean over the runs).

    Examples
    --------
    >>> from quadsim import Scenario
    >>> from quadsim.studies.tune import Constraints, check_constraints
    >>> feasible, violation, messages, margins = check_constraints(Scenario(), Constraints())
    >>> feasible, violation, messages, round(margins["roll"]["disk_margin"], 3)
    (True, 0.0, [], 1.552)
    """

    disk_margin: float = 0.35
    delay_factor: float = 2.0
    latency_s: float = 0.005
    stable: bool = True
    rotor_limit_share: float = 0.05

    def __post_init__(self) -> None:
        for name in ("disk_margin", "delay_factor", "latency_s", "rotor_limit_share"):
            val = getattr(self, name)
            if isinstance(val, bool) or not isinstance(val, int | float) or not math.isfinite(val) or val < 0:
                raise ValueError(f"constraints.{name}: expected a finite number ≥ 0, got {val!r}")


def _shortfall(value: float, need: float) -> float:
    """max(0, 1 − value/need), 1 for NaN (0 when nothing is needed)."""
    if need <= 0.0:
        return 0.0
    if math.isnan(value):
        return 1.0
    return max(0.0, 1.0 - value / need)


_ANALYSES: dict[Any, Any] = {}  # depends_on key -> MarginSummary (bounded: cleared when it grows past _CACHE_MAX)
_CACHE_MAX = 4096


def _analysis(scenario: Scenario) -> MarginSummary:
    """`quadsim.analysis.loop_margins` of the scenario (what the constraints read of `analyze`:
    the same numbers, without the delay-free margins and the MIMO disk margin), cached."""
    from quadsim import analysis as an

    key = an.depends_on(scenario)
    a = _ANALYSES.get(key)
    if a is None:
        if len(_ANALYSES) >= _CACHE_MAX:
            _ANALYSES.clear()
        a = _ANALYSES[key] = an.loop_margins(scenario)
    return a


def analysable(gains: Gains) -> bool:
    """Whether the controller has a linear analysis (the margin constraints need one)."""
    return spec_of(gains.name).linearised is not None


def check_constraints(scenario: Scenario, constraints: Constraints, *,
                      rotor_limit_share: float = 0.0) -> tuple[bool, float, list[str], dict[str, Any]]:
    """(feasible, violation, messages, margins) of scenario.gains: violation is the sum of the
    relative shortfalls (0 when feasible; an unstable sampled loop adds 1 + a measure of how
    unstable); messages name the loop and the constraint; margins per loop (disk_margin, dm_s,
    dm_required_s, delay_s, pm_deg, gm_db; 'closed_loop': stable, max_abs_pole_z). A controller
    without a linear analysis is checked on its rotor-limit share only."""
    c = constraints
    v, msgs = 0.0, []
    margins: dict[str, Any] = {}
    if analysable(scenario.gains):
        a = _analysis(scenario)
        for name, m in a.loops.items():
            need = c.delay_factor * (m["delay_s"] + c.latency_s)
            margins[name] = {**m, "dm_required_s": need}
            s_disk = _shortfall(m["disk_margin"], c.disk_margin)
            if s_disk > 0.0:
                v += s_disk
                msgs.append(f"{name}: disk margin {m['disk_margin']:.3g} < {c.disk_margin:g}")
            s_dm = _shortfall(m["dm_s"], need)
            if s_dm > 0.0:
                v += s_dm
                msgs.append(f"{name}: delay margin {1e3 * m['dm_s']:.3g} ms < {c.delay_factor:g} × "
                            f"({1e3 * m['delay_s']:.3g} + {1e3 * c.latency_s:.3g}) ms = {1e3 * need:.3g} ms")
        margins["closed_loop"] = {"stable": bool(a.stable), "max_abs_pole_z": a.max_abs_pole_z}
        if c.stable and not a.stable:
            re = max(0.0, a.pole_re_per_s) if math.isfinite(a.pole_re_per_s) else 1e3
            v += 1.0 + re / (re + 10.0)
            msgs.append(f"closed loop: unstable as sampled (largest pole |z| {a.max_abs_pole_z:.6g})")
    margins["rotor_limit_share"] = rotor_limit_share
    if rotor_limit_share > c.rotor_limit_share:
        v += (rotor_limit_share - c.rotor_limit_share) / max(c.rotor_limit_share, 1e-3)
        msgs.append(f"rotors: {100 * rotor_limit_share:.3g} % of samples at a limit > "
                    f"{100 * c.rotor_limit_share:.3g} %")
    return v == 0.0, v, msgs, margins


def penalised(cost: float, violation: float) -> float:
    """The constrained cost: the flight cost when feasible, else INFEASIBLE_COST + VIOLATION_SCALE ·
    violation (above every feasible cost, ordered by violation)."""
    return cost if violation <= 0.0 else INFEASIBLE_COST + VIOLATION_SCALE * violation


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
    warm_start_evaluations : int
        The candidates of the nominal pre-stage (`tune(warm_start=...)`; not in evaluations, one
        flight each, in runs_flown).
    stopped : bool
        True if should_stop ended it early.
    constrained : bool
        Whether constraints were enforced (best_cost then includes the penalty).
    feasible : bool
        best_gains satisfy every constraint (True when unconstrained).
    violations : tuple of str
        The constraints best_gains break, each naming the loop.
    margins : dict
        best_gains' margins per loop (`check_constraints`; {} for a controller without a linear
        analysis).
    at_bounds : tuple of str
        The searched gains of best_gains at a bound of the search box.
    improved : bool
        best_cost < (1 − IMPROVE_REL) · start_cost.
    message : str
        One line: improved or not, feasible or not, the gains at a bound.

    Examples
    --------
    >>> from quadsim import Hover, Scenario
    >>> from quadsim.studies.tune import tune
    >>> res = tune(Scenario(trajectory=Hover(duration_s=0.5), start_m=(0.1, 0.0, 1.0)), budget=9, method="random")
    >>> res.evaluations, res.runs_flown, res.stopped, res.best_gains.name
    (9, 9, False, 'pd')
    >>> [(n, round(c, 6)) for n, c in res.history], res.improved, res.feasible
    ([(1, 0.005918), (9, 0.005918)], False, True)
    >>> print(res.message)
    no improvement: no candidate beat the start's cost 0.005918 by 0.1 %; the start's gains are returned; feasible
    >>> free = tune(Scenario(trajectory=Hover(duration_s=0.5), start_m=(0.1, 0.0, 1.0)), budget=9, method="random",
    ...             constraints=None, link=False)
    >>> [(n, round(c, 6)) for n, c in free.history]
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
    warm_start_evaluations: int = 0
    stopped: bool = False
    constrained: bool = False
    feasible: bool = True
    violations: tuple[str, ...] = ()
    margins: dict[str, Any] = field(default_factory=dict)
    at_bounds: tuple[str, ...] = ()
    improved: bool = False
    message: str = ""

    def summary(self) -> dict[str, Any]:
        """JSON-ready: best_mse_m2, best_cost, evaluations, wall_s, objective, gains (the TOML gains
        dict) and the rest."""
        return {"best_mse_m2": self.best_mse_m2, "best_cost": self.best_cost, "start_cost": self.start_cost,
                "evaluations": self.evaluations,
                "runs_flown": self.runs_flown, "wall_s": self.wall_s, "objective": self.objective, "runs": self.runs,
                "method": self.method, "warm_start_evaluations": self.warm_start_evaluations,
                "stopped": self.stopped, "controller": self.best_gains.name,
                "gains": self.best_gains.to_dict(), "history": [list(h) for h in self.history],
                "constrained": self.constrained, "feasible": self.feasible, "violations": list(self.violations),
                "margins": self.margins, "at_bounds": list(self.at_bounds), "improved": self.improved,
                "message": self.message}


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


_DEFAULT: Any = Constraints()


def tune(scenario: Scenario, *, objective: str = "nominal", budget: int = 2000, runs: int = 16, seed: int = 0,
         popsize: int | None = None, sigma: float | None = None, method: str = "cma-es",
         on_generation: Callable[[TuneResult], None] | None = None,
         should_stop: Callable[[], bool] | None = None, threads: int | None = None,
         backend: Backend | None = None, constraints: Constraints | None = _DEFAULT,
         link: bool = True, warm_start: int | None = None) -> TuneResult:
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
        CMA-ES's initial step as a share of the search box, in (0, 1] (default ¼; WARM_SIGMA = 0.1
        after a warm start).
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
    constraints : Constraints or None, default Constraints()
        What the result must satisfy (module docstring); None: unconstrained, the flight cost
        alone.
    link : bool, default True
        For a vehicle with Ixx = Iyy (plant and model): roll = pitch gains and x = y position
        gains, one searched dimension each (`search_space(link=True)`); False searches them
        apart.
    warm_start : int, optional
        For the robust objectives: first tune the nominal objective (one flight per candidate,
        the same constraints, seed and link) with this many candidates, then start the robust
        search from its best gains with the narrower WARM_SIGMA, unless the start's own gains
        cost less (both are flown first). A robust candidate costs `runs` flights, so the
        pre-stage finds the basin at 1/runs of the price. Default WARM_START (1000) for the
        robust objectives; 0 (and always for nominal): none.

    Returns
    -------
    TuneResult
        The best gains, their cost, the history.

    Raises
    ------
    ValueError
        For an unknown objective or method, a scenario that is not a Scenario, or a budget,
        runs, seed, popsize, sigma or warm_start out of its range.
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
    >>> round(res.start_cost, 6), res.feasible, res.margins["roll"]["disk_margin"] > 0.35
    (0.005918, True, True)
    """
    _check_objective(objective)
    _check(scenario, budget, runs, popsize, seed, sigma)
    if method not in METHODS:
        raise ValueError(f"method: {method!r} is not one of {', '.join(METHODS)}")
    if warm_start is not None and (isinstance(warm_start, bool) or not isinstance(warm_start, int | np.integer)
                                   or warm_start < 0 or warm_start == 1):
        raise ValueError(f"warm_start: expected 0 or an integer ≥ 2 (candidates), got {warm_start!r}")
    n_warm = 0 if objective == "nominal" else int(WARM_START if warm_start is None else warm_start)
    search = _Search(scenario, objective, runs, seed, method, threads, backend, constraints, link)
    CMA: Any = None
    if method == "cma-es":  # a missing extra is named before anything is flown
        CMA = require("cmaes", "tune", "auto-tuning with CMA-ES (--method random needs no extra)").CMA
    warm: Gains | None = None
    if n_warm:  # the nominal pre-stage: its best gains are a second start
        pre = tune(scenario, objective="nominal", budget=n_warm, seed=seed, popsize=popsize, sigma=sigma,
                   method=method, should_stop=should_stop, threads=threads, backend=backend, constraints=constraints,
                   link=link)
        search.pre_runs = pre.evaluations
        warm = pre.best_gains if pre.best_gains != search.base else None
        if sigma is None and warm is not None:
            sigma = WARM_SIGMA
    search.start([search.base] if warm is None else [search.base, warm])
    rng = np.random.default_rng(seed)
    lam = popsize or 2 * (4 + int(3 * math.log(len(search.dims))))
    opt = None if CMA is None else search.optimizer(CMA, seed, sigma, lam)
    bounds = search.bounds
    while search.evals < budget:
        if should_stop is not None and should_stop():
            search.stopped = True
            break
        k = min(lam, budget - search.evals)
        if opt is not None and k < lam:
            break  # CMA-ES learns from whole generations only: the budget is an upper bound
        if opt is not None:
            unit = [opt.ask() for _ in range(opt.population_size)]
            pts = [bounds[:, 0] + u * (bounds[:, 1] - bounds[:, 0]) for u in unit]
        else:
            unit = None
            pts = [rng.uniform(bounds[:, 0], bounds[:, 1]) for _ in range(k)]
        c = search.generation([gains_at(search.dims, search.base, p) for p in pts])
        if opt is not None and unit is not None:  # unit: the generation CMA-ES asked for
            opt.tell(list(zip(unit, c.tolist(), strict=True)))
        if on_generation is not None:
            on_generation(search.snapshot())
    return search.snapshot()


class _Search:
    """One tuning's state (`tune`): its search space, the flights' and margins' checks done, the
    best so far and the history; `tune` drives the optimiser over it."""

    def __init__(self, scenario: Scenario, objective: str, runs: int, seed: int, method: str, threads: int | None,
                 backend: Backend | None, constraints: Constraints | None, link: bool):
        self.scenario, self.objective, self.method = scenario, objective, method
        self.threads, self.backend, self.constraints = threads, backend, constraints
        self.base = scenario.gains
        sym = all(v.inertia_kgm2[0] == v.inertia_kgm2[1] for v in (scenario.vehicle, scenario.design_vehicle))
        self.dims = search_space(self.base, link=bool(link) and sym)
        self.bounds = _bounds(self.dims)
        self.n_runs = 1 if objective == "nominal" else int(runs)
        self.plants = None if objective == "nominal" else plant_draws(scenario.vehicle, self.n_runs, seed)
        self.t0 = time.perf_counter()
        self.checked: dict[Any, tuple[bool, float, list[str], dict[str, Any]]] = {}  # gains -> check_constraints
        self.shares: dict[Any, float] = {}  # gains -> its flights' rotor-limit share
        self.pre_runs = 0  # the warm start's evaluations
        self.stopped = False

    def check(self, g: Gains, share: float) -> tuple[bool, float, list[str], dict[str, Any]]:
        assert self.constraints is not None
        out = check_constraints(self.scenario.with_(gains=g), self.constraints, rotor_limit_share=share)
        self.checked[g] = out
        return out

    def evaluate(self, cands: Sequence[Gains], incumbent: float) -> tuple[np.ndarray, np.ndarray]:
        """The (penalised) costs and MSE of a generation: the rotor-limit share from the flights for
        all, the margins only for the candidates that could beat the incumbent, cheapest first,
        until one is feasible (the rest cost at least its cost: they keep their flight cost)."""
        sat: list[float] = []
        c, mse = _costs_and_mse(self.scenario, cands, self.objective, self.n_runs, self.threads, self.backend,
                                self.plants, sat)
        limits = self.constraints
        if limits is None:
            return c, mse
        c = c.copy()
        for g, sh in zip(cands, sat, strict=True):
            self.shares[g] = sh
        for i in np.argsort(c, kind="stable"):
            over = sat[i] > limits.rotor_limit_share
            if c[i] >= incumbent and not over:
                continue
            if over and c[i] >= incumbent:  # infeasible whatever its margins: the rotors grade it
                c[i] = penalised(c[i], (sat[i] - limits.rotor_limit_share) / max(limits.rotor_limit_share, 1e-3))
                continue
            ok, viol, _, _ = self.check(cands[i], sat[i])
            c[i] = penalised(c[i], viol)
            if ok:
                incumbent = min(incumbent, c[i])
        return c, mse

    def start(self, first: list[Gains]) -> None:
        """Fly the start points (the scenario's gains, and a warm start's best): the start cost and
        the best so far."""
        c0, m0 = self.evaluate(first, math.inf)
        self.start_cost = float(c0[0])
        i0 = int(np.argmin(c0))
        self.best_cost, self.best_gains, self.best_mse = float(c0[i0]), first[i0], float(m0[i0])
        self.evals, self.history = len(first), [(len(first), self.best_cost)]

    def optimizer(self, CMA: Any, seed: int, sigma: float | None, lam: int) -> Any:
        """CMA-ES from the best start, in the unit box of the bounds (its sigma is relative to the box)."""
        bounds, n = self.bounds, len(self.dims)
        width = bounds[:, 1] - bounds[:, 0]
        x0 = np.clip(_to_search(self.dims, self.best_gains), bounds[:, 0] + 1e-9 * width, bounds[:, 1] - 1e-9 * width)
        return CMA(mean=(x0 - bounds[:, 0]) / width, sigma=0.25 if sigma is None else float(sigma),
                   bounds=np.column_stack([np.zeros(n), np.ones(n)]), seed=int(seed), population_size=lam)

    def generation(self, cands: list[Gains]) -> np.ndarray:
        """Fly one generation: its penalised costs; the best so far and the history updated."""
        c, mse = self.evaluate(cands, self.best_cost)
        self.evals += len(cands)
        i = int(np.argmin(c))
        if c[i] < self.best_cost:
            self.best_cost, self.best_gains, self.best_mse = float(c[i]), cands[i], float(mse[i])
        self.history.append((self.evals, self.best_cost))
        return c

    def snapshot(self) -> TuneResult:
        """The TuneResult of the best so far: its constraints checked, the search bounds it sits at."""
        best, start = self.best_gains, self.start_cost
        feasible: bool = True
        violations: tuple[str, ...] = ()
        margins: dict[str, Any] = {}
        if self.constraints is not None:
            got = self.checked.get(best)
            feasible, _, msgs, margins = got if got is not None else self.check(best, self.shares[best])
            violations = tuple(msgs)
        x = _to_search(self.dims, best)
        tol = 1e-6 * (self.bounds[:, 1] - self.bounds[:, 0])
        at = tuple(n for d, xi, (lo, hi), t in zip(self.dims, x, self.bounds, tol, strict=True)
                   if xi <= lo + t or xi >= hi - t for n in d.names)
        improved = self.best_cost < (1.0 - IMPROVE_REL) * start
        if improved:
            msg = f"improved: cost {start:.4g} → {self.best_cost:.4g} ({start / self.best_cost:.3g}× lower)"
        else:
            msg = (f"no improvement: no candidate beat the start's cost {start:.4g} by "
                   f"{100 * IMPROVE_REL:g} %; the start's gains are returned")
        if self.constraints is not None:
            msg += "; feasible" if feasible else f"; INFEASIBLE: {'; '.join(violations)}"
            if not analysable(best):
                msg += " (no linear analysis for this controller: rotor-limit share only)"
        if at:
            msg += f"; at a search bound: {', '.join(at)}"
        return TuneResult(best_gains=best, best_cost=self.best_cost, best_mse_m2=self.best_mse, start_cost=start,
                          evaluations=self.evals, runs_flown=self.evals * self.n_runs + self.pre_runs,
                          wall_s=time.perf_counter() - self.t0, objective=self.objective, runs=self.n_runs,
                          method=self.method, history=tuple(self.history), warm_start_evaluations=self.pre_runs,
                          stopped=self.stopped, constrained=self.constraints is not None, feasible=feasible,
                          violations=violations, margins=margins, at_bounds=at, improved=improved, message=msg)

__all__ = ["DIVERGED_COST", "FRESH_SEED", "INFEASIBLE_COST", "METHODS", "OBJECTIVES", "PLANT_SPREAD_PCT",
           "SAT_WEIGHT", "VIOLATION_SCALE", "WARM_SIGMA", "WARM_START", "Constraints", "Dimension", "FreshCheck",
           "TuneResult", "analysable", "check_constraints", "costs", "fresh_check", "fresh_scenarios", "gains_at",
           "penalised", "plant_draws", "robust_scenarios", "run_cost", "search_space", "tune"]
