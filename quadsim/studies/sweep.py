"""Parameter sweeps, and many-run work (Monte-Carlo, tuning generations) spread over processes or
machines with dask.distributed.

A sweep varies gain entries named as in the gains TOML file ("pd.kp_pos[0]": section, field,
index) over a product grid of ranges (`Vary`) or random samples inside them, each flown with
`seeds` random streams (run indices 0 … seeds−1). Results: one row per run, with the swept
values, the seed and the metrics (`SweepResult.write` → Parquet or CSV).

Where the runs go (the backend):
    LocalBackend     this process: compiled batches on all cores (numba prange)
    DaskBackend      a dask.distributed Client: a LocalCluster of worker processes on this machine,
                    or an existing cluster by its scheduler address. Tasks are chunks of
                    `chunk` runs (hundreds: one task costs a few ms of scheduling); each worker
                    runs its chunk single-threaded. Workers warm the numba cache once, one at a
                    time (a cluster-wide distributed.Lock): concurrent compiles into one cache
                    directory are a known source of numba crashes.
Both give identical metrics for identical runs (a run depends on its own gains, start and stream
only).
"""

from __future__ import annotations

import math
import os
import re
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from quadsim.extras import require
from quadsim.model.controllers import gain_fields, spec_of, with_entries
from quadsim.model.scenario import Gains, Scenario
from quadsim.simulation.batch import simulate_batch
from quadsim.simulation.metrics import Metrics

METRIC_COLUMNS = ("status", "mse_m2", "rmse_m", "max_error_m", "final_error_m", "rotor_limit_fraction",
                  "flight_time_s", "iterations", "control_effort_N2s")
"""The metrics of every row of a sweep's table, after the swept values and the seed."""
_FIELD = re.compile(r"^(?:(\w+)\.)?(\w+)\[(\d+)\]$")
MAX_SWEEP_RUNS = 2_000_000


# ------------------------------------------------------------------------------------------ backends


class Backend(Protocol):
    """Where many runs go (LocalBackend, DaskBackend): what `sweep`, `tune` and `montecarlo` call."""

    def metrics(self, scenario: Scenario, gains: Sequence[Gains], run_indices: Sequence[int], *,
                on_progress: Callable[[int], None] | None = None,
                should_stop: Callable[[], bool] | None = None) -> list[Metrics]: ...

    def close(self) -> None: ...


class LocalBackend:
    """Runs batches in this process: compiled batches on all cores (numba prange).

    Parameters
    ----------
    threads : int, optional
        numba worker threads (default: all cores).

    Examples
    --------
    >>> from quadsim import Hover, PDGains, Scenario
    >>> from quadsim.studies.sweep import LocalBackend
    >>> sc = Scenario(trajectory=Hover(duration_s=0.5), start_m=(0.1, 0.0, 1.0))
    >>> done = []
    >>> ms = LocalBackend(threads=1).metrics(sc, [PDGains()] * 3, [0, 1, 2], chunk=2, on_progress=done.append)
    >>> [m.status for m in ms], done
    (['reached_goal', 'reached_goal', 'reached_goal'], [2, 3])
    """

    def __init__(self, threads: int | None = None) -> None:
        self.threads = threads

    def metrics(self, scenario: Scenario, gains: Sequence[Gains], run_indices: Sequence[int], *,
                on_progress: Callable[[int], None] | None = None,
                should_stop: Callable[[], bool] | None = None, chunk: int = 4096) -> list[Metrics]:
        """Metrics of scenario flown with gains[i] on stream run_indices[i], in order (chunked, so
        progress is reported and a stop request is honoured between chunks: the runs done so far
        are returned)."""
        out: list[Metrics] = []
        for a in range(0, len(gains), chunk):
            if should_stop is not None and should_stop():
                break
            b = simulate_batch(scenario, gains=list(gains[a:a + chunk]), run_indices=list(run_indices[a:a + chunk]),
                               threads=self.threads)
            out.extend(b.metrics)
            if on_progress is not None:
                on_progress(len(out))
        return out

    def close(self) -> None:
        pass


def _warm_worker() -> str:
    """On a dask worker: compile or load the kernel, one worker of the cluster at a time."""
    from distributed import Lock  # on a dask worker: the extra is there

    from quadsim.simulation.warmup import warm_up

    with Lock("quadsim-numba-cache"):
        warm_up()
    return "ready"


def _run_chunk(scenario: Scenario, gains: list[Gains], run_indices: list[int]) -> list[Metrics]:
    return list(simulate_batch(scenario, gains=gains, run_indices=run_indices, threads=1).metrics)


class DaskBackend:
    """Runs chunks of `chunk` runs as dask tasks on a dask.distributed cluster.

    Each worker runs its chunks single-threaded and warms the numba cache once, one worker of
    the cluster at a time (module docstring). Needs the `sweep` extra (dask.distributed).

    Parameters
    ----------
    client : distributed.Client, optional
        The client to submit to (then `close` leaves it open).
    scheduler : str, optional
        Without a client: the address of an existing cluster's scheduler, "tcp://host:port".
    workers : int, optional
        With neither: a LocalCluster of this many single-threaded worker processes on this
        machine (default: the cores), closed by `close`.
    chunk : int, default 256
        Runs per task (hundreds: one task costs a few ms of scheduling).

    Raises
    ------
    ValueError
        If `chunk` or `workers` is not an integer ≥ 1, the scheduler cannot be reached, or no
        worker joins the cluster within 60 s.
    quadsim.extras.MissingExtra
        Without dask.distributed.

    Examples
    --------
    Starting a cluster of worker processes takes seconds, so these lines are not run here
    (the tests marked cluster in tests/test_tune.py do):

    >>> from quadsim import Scenario
    >>> from quadsim.studies.sweep import DaskBackend, parse_vary, sweep
    >>> backend = DaskBackend(workers=2, chunk=64)  # doctest: +SKIP
    >>> result = sweep(Scenario(), [parse_vary("pd.kp_pos[0]=2:20:10")], seeds=4, backend=backend)  # doctest: +SKIP
    >>> backend.close()  # doctest: +SKIP

    The arguments are checked before anything starts:

    >>> DaskBackend(chunk=0)
    Traceback (most recent call last):
    ...
    ValueError: chunk: expected an integer ≥ 1, got 0
    """

    def __init__(self, client: Any = None, *, scheduler: str | None = None, workers: int | None = None,
                 chunk: int = 256) -> None:
        distributed = require("distributed", "sweep", "running on a dask cluster")
        Client, LocalCluster = distributed.Client, distributed.LocalCluster

        if isinstance(chunk, bool) or not isinstance(chunk, int) or chunk < 1:
            raise ValueError(f"chunk: expected an integer ≥ 1, got {chunk!r}")
        self.chunk = chunk
        self._own = client is None
        self._cluster = None
        if client is None:
            if scheduler is not None:
                try:
                    client = Client(scheduler, timeout="10s")
                except (OSError, ValueError, TypeError) as exc:  # unreachable, or not an address
                    raise ValueError(f"scheduler: cannot connect to {scheduler!r}: {exc}") from None
            else:
                if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
                    raise ValueError(f"workers: expected an integer ≥ 1, got {workers!r}")
                n = workers or os.cpu_count() or 1
                self._cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                             dashboard_address=None, host="127.0.0.1")
                client = Client(self._cluster)
        self.client = client
        try:
            client.wait_for_workers(1, timeout=60)
        except (TimeoutError, OSError) as exc:
            self.close()
            raise ValueError(f"scheduler: no worker joined the cluster within 60 s ({exc})") from None
        self.warm()

    def warm(self) -> None:
        """A warm-up task on every worker (each waits for the cluster-wide lock)."""
        workers = list(self.client.scheduler_info()["workers"])
        futs = [self.client.submit(_warm_worker, workers=[w], allow_other_workers=False, pure=False) for w in workers]
        self.client.gather(futs)

    def metrics(self, scenario: Scenario, gains: Sequence[Gains], run_indices: Sequence[int], *,
                on_progress: Callable[[int], None] | None = None,
                should_stop: Callable[[], bool] | None = None) -> list[Metrics]:
        """As LocalBackend.metrics, as one task per chunk; a stop request cancels the tasks not yet
        done and returns the chunks finished before it, in order, up to the first missing one."""
        from distributed import as_completed

        futures = [self.client.submit(_run_chunk, scenario, list(gains[a:a + self.chunk]),
                                      list(run_indices[a:a + self.chunk]), pure=False)
                   for a in range(0, len(gains), self.chunk)]
        index = {f.key: i for i, f in enumerate(futures)}
        parts: dict[int, list[Metrics]] = {}
        done = 0
        for fut in as_completed(futures):
            parts[index[fut.key]] = fut.result()
            done += len(parts[index[fut.key]])
            if on_progress is not None:
                on_progress(done)
            if should_stop is not None and should_stop():
                self.client.cancel(futures)
                break
        out: list[Metrics] = []
        for i in range(len(futures)):
            if i not in parts:
                break
            out.extend(parts[i])
        return out

    def close(self) -> None:
        if self._own:
            self.client.close()
            if self._cluster is not None:
                self._cluster.close()


def backend_of(*, scheduler: str | None = None, workers: int | None = None, threads: int | None = None,
              chunk: int = 256) -> LocalBackend | DaskBackend:
    """LocalBackend unless a scheduler address or a worker count is given (then a DaskBackend)."""
    if scheduler is None and workers is None:
        return LocalBackend(threads)
    return DaskBackend(scheduler=scheduler, workers=workers, chunk=chunk)


# ------------------------------------------------------------------------------------------- sweeps


@dataclass(frozen=True)
class Vary:
    """One swept gain entry: field ("pd.kp_pos[0]" or "kp_pos[0]"), n values from lo to hi
    (linear; log: geometric)."""

    field: str
    lo: float
    hi: float
    n: int
    log: bool = False

    def values(self) -> np.ndarray:
        if self.log:
            return np.geomspace(self.lo, self.hi, self.n)
        return np.linspace(self.lo, self.hi, self.n)


def parse_vary(text: str) -> Vary:
    """Parse a sweep range: FIELD=LO:HI:N (N ≥ 1 values, linear) or FIELD=LO:HI:N:log.

    Parameters
    ----------
    text : str
        FIELD names a gain entry as in the gains TOML file ("pd.kp_pos[0]", or "kp_pos[0]" for
        the scenario's controller); LO, HI finite numbers (both > 0 for a log range), N ≥ 1.

    Returns
    -------
    Vary
        The range (the field itself is checked by `sweep`, against the scenario's gains).

    Raises
    ------
    ValueError
        Naming the field, if the text is not of that form.

    Examples
    --------
    >>> from quadsim.studies.sweep import parse_vary
    >>> v = parse_vary("pd.kp_pos[0]=4:8:3")
    >>> v
    Vary(field='pd.kp_pos[0]', lo=4.0, hi=8.0, n=3, log=False)
    >>> v.values().tolist()
    [4.0, 6.0, 8.0]
    >>> parse_vary("lqr.q_pos[0]=1:100:3:log").values().tolist()
    [1.0, 10.0, 100.0]
    >>> parse_vary("pd.kp_pos[0]=0:8:3:log")
    Traceback (most recent call last):
    ...
    ValueError: vary.pd.kp_pos[0]: a log range needs LO, HI > 0, got '0:8:3:log'
    """
    if "=" not in text:
        raise ValueError(f"vary: expected FIELD=LO:HI:N, got {text!r}")
    name, rng = text.split("=", 1)
    parts = rng.split(":")
    log = len(parts) == 4 and parts[3] == "log"
    if len(parts) not in (3, 4) or (len(parts) == 4 and not log):
        raise ValueError(f"vary.{name.strip()}: expected LO:HI:N or LO:HI:N:log, got {rng!r}")
    try:
        lo, hi, n = float(parts[0]), float(parts[1]), int(parts[2])
    except ValueError:
        raise ValueError(f"vary.{name.strip()}: expected numbers LO:HI and an integer N, got {rng!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi)) or n < 1:
        raise ValueError(f"vary.{name.strip()}: LO and HI must be finite and N ≥ 1, got {rng!r}")
    if log and not (lo > 0 and hi > 0):
        raise ValueError(f"vary.{name.strip()}: a log range needs LO, HI > 0, got {rng!r}")
    return Vary(name.strip(), lo, hi, n, log)


def _locate(gains: Gains, spec: str) -> tuple[str, int]:
    """(field, index) of a sweep field name for this gains record; ValueError naming it otherwise."""
    m = _FIELD.match(spec)
    if m is None:
        raise ValueError(f"vary.{spec}: expected SECTION.FIELD[INDEX], e.g. {gains.name}.kp_pos[0]")
    section, fname, idx = m.group(1), m.group(2), int(m.group(3))
    if section is not None and section != gains.name:
        spec_of(section)  # an unknown controller is named as such
        raise ValueError(f"vary.{spec}: the scenario flies {gains.name}, not {section}")
    vec = {f.name: getattr(gains, f.name) for f in gain_fields(gains) if isinstance(getattr(gains, f.name), tuple)}
    if fname not in vec:
        raise ValueError(f"vary.{spec}: {gains.name} has no gain vector {fname!r}; choose from {', '.join(vec)}")
    if idx >= len(vec[fname]):
        raise ValueError(f"vary.{spec}: index {idx} beyond {fname}'s {len(vec[fname])} entries")
    return fname, idx


@dataclass(frozen=True)
class SweepResult:
    """columns: name → array, one entry per run (the swept fields, "seed", METRIC_COLUMNS);
    runs, wall_s; stopped: a stop request ended it early (the rows are the runs done)."""

    columns: dict[str, np.ndarray]
    runs: int
    wall_s: float
    stopped: bool = False

    def best(self) -> dict[str, Any] | None:
        """The row of the lowest MSE among runs that did not diverge (None if every run did)."""
        mse = np.where(self.columns["status"] == "diverged", np.inf, self.columns["mse_m2"])
        if not len(mse) or not np.isfinite(mse.min()):
            return None
        i = int(np.argmin(mse))
        return {k: (v[i].item() if hasattr(v[i], "item") else v[i]) for k, v in self.columns.items()}

    def summary(self) -> dict[str, Any]:
        rate = self.runs / self.wall_s if self.wall_s else None
        return {"runs": self.runs, "wall_s": self.wall_s, "runs_per_s": rate, "stopped": self.stopped,
                "best": self.best()}

    def write(self, path: str | os.PathLike[str]) -> str:
        """Write the rows to path: .parquet (pyarrow) or .csv. Returns the path."""
        from pathlib import Path

        p = Path(path)
        if p.suffix not in (".parquet", ".csv"):
            raise ValueError(f"out: expected a .parquet or .csv file name, got {str(p)!r}")
        try:
            if p.suffix == ".parquet":
                pa = require("pyarrow", "sweep", "writing Parquet")
                pq = require("pyarrow.parquet", "sweep", "writing Parquet")

                pq.write_table(pa.table({k: np.asarray(v) for k, v in self.columns.items()}), p)
            else:
                import csv

                keys = list(self.columns)
                with p.open("w", newline="", encoding="utf-8") as fh:
                    w = csv.writer(fh)
                    w.writerow(keys)
                    for i in range(self.runs):
                        row = [self.columns[k][i] for k in keys]
                        w.writerow([repr(float(x)) if isinstance(x, float | np.floating) else x for x in row])
        except OSError as exc:
            raise ValueError(f"out: cannot write {str(p)!r}: {exc.strerror or exc}") from None
        return str(p)


def sweep(scenario: Scenario, vary: Sequence[Vary], *, seeds: int = 1, random: int | None = None,
          sample_seed: int = 0, backend: Backend | None = None, on_progress: Callable[[int, int], None] | None = None,
          should_stop: Callable[[], bool] | None = None) -> SweepResult:
    """Fly a scenario over a grid (or random samples) of gain values.

    The scenario's gains changed on the `vary` entries: the product grid of their values, or
    `random` uniform samples inside their [lo, hi] (log-uniform for a log range; numpy Generator
    seeded by sample_seed), each on `seeds` streams (run indices 0 … seeds−1).

    Parameters
    ----------
    scenario : Scenario
        The base scenario; its controller's gains are varied.
    vary : sequence of Vary
        The swept gain entries (`parse_vary`), each field at most once.
    seeds : int, default 1
        Random streams per point (≥ 1).
    random : int, optional
        Fly this many random points instead of the grid (≥ 1).
    sample_seed : int, default 0
        Seeds the random points.
    backend : Backend, optional
        LocalBackend (default) or a DaskBackend.
    on_progress : callable, optional
        on_progress(done, total) after each finished chunk.
    should_stop : callable, optional
        Polled between chunks; True ends the sweep (the rows are the runs done).

    Returns
    -------
    SweepResult
        One row per run: the swept values, "seed" and the metrics (METRIC_COLUMNS).

    Raises
    ------
    ValueError
        If `scenario` is not a Scenario, `vary` is empty, names a field twice or a field the
        scenario's gains lack, `seeds` or `random` is not an integer ≥ 1, a value is out of the
        gains' checks, or the runs exceed MAX_SWEEP_RUNS.

    Examples
    --------
    >>> from quadsim import Hover, Scenario
    >>> from quadsim.studies.sweep import parse_vary, sweep
    >>> sc = Scenario(trajectory=Hover(duration_s=0.5), start_m=(0.1, 0.0, 1.0))
    >>> r = sweep(sc, [parse_vary("pd.kp_pos[0]=4:8:3")], seeds=2)
    >>> r.runs, r.stopped, r.columns["pd.kp_pos[0]"].tolist(), r.columns["seed"].tolist()
    (6, False, [4.0, 4.0, 6.0, 6.0, 8.0, 8.0], [0, 1, 0, 1, 0, 1])
    >>> best = r.best()
    >>> best["pd.kp_pos[0]"], best["status"], round(best["mse_m2"], 6)
    (4.0, 'reached_goal', 0.005793)
    """
    if not isinstance(scenario, Scenario):
        raise ValueError(f"scenario: expected a Scenario, got {type(scenario).__name__}")
    vary = list(vary)
    if not vary:
        raise ValueError("vary: give at least one field to vary")
    if isinstance(seeds, bool) or not isinstance(seeds, int) or seeds < 1:
        raise ValueError(f"seeds: expected an integer ≥ 1, got {seeds!r}")
    base = scenario.gains
    located = [_locate(base, v.field) for v in vary]
    names = [f"{base.name}.{f}[{i}]" for f, i in located]
    if len(set(names)) != len(names):
        raise ValueError(f"vary: a field is given twice ({', '.join(names)})")
    if random is not None:
        if isinstance(random, bool) or not isinstance(random, int) or random < 1:
            raise ValueError(f"random: expected an integer ≥ 1, got {random!r}")
    points_n = random if random is not None else math.prod(v.n for v in vary)
    if points_n * seeds > MAX_SWEEP_RUNS:
        raise ValueError(f"sweep: {points_n * seeds} runs exceed the limit of {MAX_SWEEP_RUNS}")
    if random is not None:
        rng = np.random.default_rng(sample_seed)
        cols = []
        for v in vary:
            if v.log:
                cols.append(np.exp(rng.uniform(math.log(v.lo), math.log(v.hi), random)))
            else:
                cols.append(rng.uniform(v.lo, v.hi, random))
        points = np.column_stack(cols)
    else:
        grids = np.meshgrid(*[v.values() for v in vary], indexing="ij")
        points = np.column_stack([g.reshape(-1) for g in grids])
    total = len(points) * seeds
    cands = [with_entries(base, located, p) for p in points]  # each gains record is checked here
    gains = [g for g in cands for _ in range(seeds)]
    run_indices = list(range(seeds)) * len(cands)
    backend = backend or LocalBackend()
    t0 = time.perf_counter()
    metrics = backend.metrics(scenario, gains, run_indices,
                             on_progress=None if on_progress is None else (lambda d: on_progress(d, total)),
                             should_stop=should_stop)
    wall = time.perf_counter() - t0
    n = len(metrics)
    columns = {name: np.repeat(points[:, j], seeds)[:n] for j, name in enumerate(names)}
    columns["seed"] = np.array(run_indices[:n], dtype=np.int64)
    for c in METRIC_COLUMNS:
        columns[c] = np.array([getattr(m, c) for m in metrics])
    return SweepResult(columns=columns, runs=n, wall_s=wall, stopped=n < total)


__all__ = ["METRIC_COLUMNS", "Backend", "DaskBackend", "LocalBackend", "SweepResult", "Vary", "parse_vary",
           "backend_of", "sweep"]
