"""Many flights in one call, spread over the cores (numba prange), metrics only: what tuning and
sweeps call. Each run varies the gains and/or start and stop points of a base scenario."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from quadsim import kernel
from quadsim.kernel.jit import worker_threads
from quadsim.kernel.layout import N_ACC, N_STATE, no_recorder
from quadsim.model.disturbance import rng_stream
from quadsim.model.scenario import Gains, Scenario, check_start
from quadsim.simulation.metrics import Metrics
from quadsim.simulation.packing import kernel_args, variant_of


class RunArrays:
    """Arrays (B,) over the `metrics` (a tuple of Metrics) of many runs, for quick filtering."""

    metrics: tuple[Metrics, ...]

    @property
    def mse_m2(self) -> np.ndarray:
        return np.array([m.mse_m2 for m in self.metrics])

    @property
    def max_error_m(self) -> np.ndarray:
        return np.array([m.max_error_m for m in self.metrics])

    @property
    def iterations(self) -> np.ndarray:
        return np.array([m.iterations for m in self.metrics])

    @property
    def status(self) -> np.ndarray:
        return np.array([m.status for m in self.metrics])

    def __len__(self) -> int:
        return len(self.metrics)


@dataclass(frozen=True)
class BatchResult(RunArrays):
    """Per-run metrics of B flights, in input order."""

    metrics: tuple[Metrics, ...]
    final_state: np.ndarray  # (B, N_STATE)


def _points(name: str, pts: npt.ArrayLike | None, n: int, default: tuple[float, float, float]) -> np.ndarray:
    if pts is None:
        return np.tile(np.asarray(default, dtype=float), (n, 1))
    arr = np.asarray(pts, dtype=float)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f"{name}: expected shape (B, 3), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: must be finite")
    return arr


def simulate_batch(base: Scenario, *, gains: Sequence[Gains] | None = None,
                   starts: Sequence[Sequence[float]] | np.ndarray | None = None,
                   stops: Sequence[Sequence[float]] | np.ndarray | None = None,
                   run_indices: Sequence[int] | None = None, threads: int | None = None) -> BatchResult:
    """Fly B variations of one scenario in one compiled batch, metrics only.

    Fly base with each of `gains` and/or each start/stop point and/or each run index; the
    sequences given must agree in length B (none given: one run, B = 1). Run b is flown exactly
    as ``simulate(base.with_(gains=gains[b], start_m=starts[b], stop_m=stops[b]),
    run_index=run_indices[b])`` would fly it, whatever B and the thread count.

    Parameters
    ----------
    base : Scenario
        The scenario every run starts from.
    gains : sequence of gains records, optional
        One per run, all of one controller type (default: base.gains for every run).
    starts, stops : (B, 3) array_like, optional
        Start and stop points [m] in W (default: base's own).
    run_indices : sequence of int, optional
        The random stream of each run (of a disturbed scenario); default 0, 1, …, B−1.
    threads : int, optional
        numba worker threads (None or 0: all, one per core; at most numba's NUMBA_NUM_THREADS).

    Returns
    -------
    BatchResult
        The per-run metrics in input order (``.metrics``; arrays over them: ``.mse_m2``,
        ``.max_error_m``, ``.iterations``, ``.status``) and the final states (B, N_STATE).

    Raises
    ------
    ValueError
        If the sequences differ in length or are empty, the gains are of several controller
        types, a point array is not (B, 3) or not finite, or a start is beyond the divergence
        bound (as `Scenario` checks start_m).

    Examples
    --------
    >>> from quadsim import Hover, Scenario
    >>> from quadsim.simulation.batch import simulate_batch
    >>> base = Scenario(trajectory=Hover(duration_s=0.5))
    >>> b = simulate_batch(base, starts=[(0.1, 0.0, 1.0), (0.0, 0.2, 1.0)])
    >>> len(b), b.iterations.tolist(), b.status.tolist()
    (2, [21, 29], ['reached_goal', 'reached_goal'])
    >>> [round(float(m), 6) for m in b.mse_m2]
    [0.005918, 0.014873]
    """
    lengths = {len(x) for x in (gains, starts, stops, run_indices) if x is not None}
    if len(lengths) > 1:
        raise ValueError(f"batch: gains, starts and stops must have one length, got {sorted(lengths)} "
                         "(run_indices too)")
    n = lengths.pop() if lengths else 1
    if n == 0:
        raise ValueError("batch: no runs given")
    gains_list = list(gains) if gains is not None else [base.gains] * n
    if any(type(g) is not type(gains_list[0]) for g in gains_list):
        raise ValueError("gains: every run of a batch must use the same controller type")
    first = base.with_(gains=gains_list[0])
    args = kernel_args(first)
    psi0 = first.trajectory.initial_yaw_rad
    gains_rows = np.array([g.packed(base.design_vehicle, design_yaw_rad=psi0) for g in gains_list])
    start_rows = _points("starts", starts, n, base.start)
    if starts is not None:  # as Scenario.start_m: a start beyond the divergence bound would end at once
        for i, p in enumerate(start_rows):
            check_start(f"starts[{i}]", p, base.trajectory, base.config)
    x0s = np.array([base.initial_state(p) for p in start_rows])
    stop_rows = _points("stops", stops, n, base.stop)
    idx = range(n) if run_indices is None else [int(i) for i in run_indices]
    streams = np.array([rng_stream(base.disturbance.seed, i) for i in idx], dtype=np.int64).reshape(n, 2)
    x_final = np.empty((n, N_STATE))
    accs = np.empty((n, N_ACC))
    del args["gains"], args["stop"], args["stream"]
    if threads is not None and (isinstance(threads, bool) or not isinstance(threads, int) or threads < 0):
        raise ValueError(f"threads: expected a whole number ≥ 0 (0: one per core), got {threads!r}")
    with worker_threads(threads):
        kernel.load().run_batch(x0s, **args, gains_rows=gains_rows, stops=stop_rows, streams=streams,
                                rec=no_recorder(), x_final=x_final, accs=accs)
    metrics = tuple(Metrics.from_accumulators(accs[b], final_pos_m=x_final[b, 0:3], stop_m=stop_rows[b])
                    for b in range(n))
    return BatchResult(metrics=metrics, final_state=x_final)


def batch_ready(scenario: Scenario) -> bool:
    """True when the compiled batch variant that `simulate_batch(scenario, …)` runs is loaded in
    this process, so its first run starts at once; False when that call will first compile it (its
    one-run variant, if not loaded, and the parallel loop around it: ~15 s on a 2-core machine, once
    per machine) or load it from the disk cache. Loads numba (not the variant)."""
    loop = kernel.load()
    return loop.is_built(loop.batch_run(variant_of(scenario)))


__all__ = ["BatchResult", "batch_ready", "simulate_batch"]
