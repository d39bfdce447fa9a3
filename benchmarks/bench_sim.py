"""Simulator benchmark: prints one JSON object (targets: docs/internals.md §4.4; never asserted in tests).

    python benchmarks/bench_sim.py            # ~1-2 minutes on the 2-core machine

CPU times are medians (and minima) of time.thread_time() over 31 runs in this process (compiled
kernel loaded from numba's cache); ratios are measured in the same run. The machine is shared:
medians move by ±30 % between runs.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

import quadsim as q  # noqa: E402
from quadsim.simulation.batch import simulate_batch  # noqa: E402
from quadsim.studies.report import case_scenario  # noqa: E402

CIRCLE = case_scenario("pd", "report", "circle", (0.0, 0.0, 0.0), (1.0, 0.0, 0.0))  # 30 s, timeout
DIAMOND = case_scenario("pd", "report", "diamond", (0.0, 0.0, 0.0), (1.0, 0.0, 0.0))  # 9 s
MODERATE_INDOOR = q.Disturbance.preset("indoor").with_(turbulence=q.Turbulence("moderate"), seed=1)


def cpu_ms(sc: q.Scenario, n: int = 31) -> tuple[float, float, int]:
    """(median, min) CPU time [ms] of simulate(sc) on this thread, and the RK4 steps of the run."""
    q.simulate(sc)
    ts = []
    for _ in range(n):
        t0 = time.thread_time()
        r = q.simulate(sc)
        ts.append(time.thread_time() - t0)
    steps = round(r.metrics.flight_time_s * sc.config.physics_rate_hz)
    return 1e3 * statistics.median(ts), 1e3 * min(ts), steps


def median_thread_ms(fn, n: int = 31, clock=time.thread_time) -> float:
    """Median CPU time [ms] of fn() on this thread (clock=time.process_time: of the process, for
    work on numba's worker threads) over n calls, after one warm call."""
    fn()
    ts = []
    for _ in range(n):
        t0 = clock()
        fn()
        ts.append(clock() - t0)
    return 1e3 * statistics.median(ts)


def interleaved_ns(cases: dict, steps: int, rounds: int = 41, clock=time.thread_time) -> dict:
    """Median ns per step of each case (name -> zero-argument callable), timed in interleaved rounds
    (one call of every case per round, after one warm call each): the shared machine's drift then
    moves all cases alike, and differences between them are what the table reports."""
    for fn in cases.values():
        fn()
    ts: dict = {name: [] for name in cases}
    for _ in range(rounds):
        for name, fn in cases.items():
            t0 = clock()
            fn()
            ts[name].append(clock() - t0)
    return {name: 1e9 * statistics.median(v) / steps for name, v in ts.items()}


def floor_figures(out: dict) -> None:
    """The floor kernel (benchmarks/floor_kernel.py) on the 30 s circle, checked to fly quadsim's
    trajectory bit for bit, and beside it, in interleaved rounds: simulate, the kernel variant
    without the recorder and with it, batch (1 thread, per run), and the variants that price each
    part of the loop (`price_*`: the part's ns per step)."""
    from floor_kernel import floor_case, fly

    from quadsim.kernel import loop
    from quadsim.kernel.layout import N_ACC, Recorder, no_recorder
    from quadsim.simulation.packing import kernel_args, world_of

    args, cap = floor_case(CIRCLE)
    r = q.simulate(CIRCLE)
    mse, n, steps, pos = fly(args, cap)
    out["floor_same_trajectory"] = bool(np.array_equal(pos, r.pos_m) and mse == r.metrics.mse_m2)
    out["floor_max_pos_diff_m"] = float(np.abs(pos - r.pos_m).max())
    kargs = kernel_args(CIRCLE)
    x0 = CIRCLE.initial_state()
    acc = np.zeros(N_ACC)
    n_max = CIRCLE.config.max_iterations * CIRCLE.config.samples_per_iteration
    rec = Recorder(True, np.empty((n_max, 17)), np.empty((n_max, 12)), np.empty((n_max, 4)), np.empty((n_max, 4)),
                   np.zeros(n_max, dtype=np.bool_), np.zeros((n_max, 3)), np.zeros((n_max, 12)))
    v = loop.features(kargs["ctrl_id"], kargs["veh"], kargs["veh_model"])

    def variant(fn, recorder=None):
        return lambda: fn(x0.copy(), **kargs, rec=recorder or no_recorder(), acc=acc)

    cases = {
        "floor": lambda: fly(args, cap),
        "bare": variant(loop.one_run(v, world=False, checks=False, extras=False)),
        "checks": variant(loop.one_run(v, world=False, extras=False)),
        "no_world": variant(loop.one_run(v, world=False)),
        "kernel": variant(loop.one_run(v)),
        "recorder": variant(loop.one_run(v), rec),
        "simulate": lambda: q.simulate(CIRCLE),
    }
    # the same variant on the same circle with one disturbance at a time: what each costs
    worlds = {
        "noise": q.Disturbance.preset("indoor").with_(latency_s=0.0),
        "latency": q.Disturbance(latency_s=0.005),
        "turbulence": q.Disturbance(turbulence=q.Turbulence("moderate"), seed=1),
    }
    for name, d in worlds.items():
        w_args = dict(kargs, world=world_of(CIRCLE.with_(disturbance=d)))
        fn = loop.one_run(v)
        cases[f"world_{name}"] = (lambda fn=fn, w_args=w_args:
                                  fn(x0.copy(), **w_args, rec=no_recorder(), acc=acc))
    ns = interleaved_ns(cases, steps)
    runs = 32
    batch = median_thread_ms(lambda: simulate_batch(CIRCLE, starts=np.zeros((runs, 3)), threads=1), n=11,
                             clock=time.process_time)
    floor = ns["floor"]
    out["floor_ns_per_step"] = floor
    out["simulate_ns_per_step"] = ns["simulate"]
    out["kernel_ns_per_step"] = ns["kernel"]
    out["batch_ns_per_step"] = batch * 1e6 / (steps * runs)
    for key in ("simulate", "kernel", "batch"):
        out[f"{key}_vs_floor"] = out[f"{key}_ns_per_step"] / floor
    out["price_bookkeeping"] = ns["bare"] - floor  # rate counters, controller-update and sample bookkeeping
    out["price_divergence_checks"] = ns["checks"] - ns["bare"]
    out["price_extra_accumulators"] = ns["no_world"] - ns["checks"]
    out["price_disturbance_paths_in_a_calm_world"] = ns["kernel"] - ns["no_world"]  # tested at run time
    out["price_recorder"] = ns["recorder"] - ns["kernel"]
    out["price_python_around_the_kernel"] = ns["simulate"] - ns["recorder"]
    for name in worlds:
        out[f"price_{name}"] = ns[f"world_{name}"] - ns["kernel"]


def batch_rate(threads: int, n: int = 400) -> float:
    gains = [q.PDGains(kp_pos=(k, 9.0, 18.5)) for k in np.linspace(4.0, 9.0, n)]
    simulate_batch(DIAMOND, gains=gains[:4], threads=threads)
    best = []
    for _ in range(3):
        t0 = time.perf_counter()
        simulate_batch(DIAMOND, gains=gains, threads=threads)
        best.append(time.perf_counter() - t0)
    return n / statistics.median(best)


def subprocess_json(code: str, env: dict | None = None, timeout: float = 300) -> dict:
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=timeout,
                         env={**os.environ, **(env or {})}, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


COLD = """
import json, time
t0 = time.perf_counter()
import quadsim
from quadsim.studies.report import case_scenario
quadsim.simulate(case_scenario('pd', 'report', 'diamond', (0.0, 0.0, 0.0), (1.0, 0.0, 0.0)))
print(json.dumps({'s': time.perf_counter() - t0}))
"""

# Peak RSS of a fresh process doing only this work (PD: python-control, ~80 MB, is not loaded),
# and what the work adds over the baseline of the imported package with its kernel loaded
# (numba/llvmlite take most of that baseline).
# VmHWM, not ru_maxrss: the latter carries over the parent's peak across fork + exec.
HWM = """
def hwm_mb():
    for line in open('/proc/self/status'):
        if line.startswith('VmHWM:'):
            return int(line.split()[1]) / 1024
"""

PEAK_RUN = HWM + """
import json, tracemalloc
import quadsim
from quadsim.studies.report import case_scenario
sc = case_scenario('pd', 'report', 'circle', (0.0, 0.0, 0.0), (1.0, 0.0, 0.0))
quadsim.simulate(sc.with_(config=quadsim.SimConfig(max_time_s=0.05)))  # load the compiled kernel
base = hwm_mb()
tracemalloc.start()
quadsim.simulate(sc)
alloc = tracemalloc.get_traced_memory()[1] / 2**20
peak = hwm_mb()
print(json.dumps({'mb': peak, 'base': base, 'alloc': alloc}))
"""

PEAK_BATCH = HWM + """
import json, tracemalloc
import numpy as np, quadsim
from quadsim.simulation.batch import simulate_batch
from quadsim.studies.report import case_scenario
sc = case_scenario('pd', 'report', 'diamond', (0.0, 0.0, 0.0), (1.0, 0.0, 0.0))
simulate_batch(sc.with_(config=quadsim.SimConfig(max_time_s=0.05)), starts=np.zeros((2, 3)))  # load kernel
base = hwm_mb()
starts = np.random.default_rng(0).uniform(-0.2, 0.2, size=(10000, 3))
tracemalloc.start()
b = simulate_batch(sc, starts=starts)
alloc = tracemalloc.get_traced_memory()[1] / 2**20
assert len(b) == 10000
peak = hwm_mb()
print(json.dumps({'mb': peak, 'base': base, 'alloc': alloc}))
"""

PLAIN = """
import json, time, quadsim
from quadsim.studies.report import case_scenario
sc = case_scenario('pd', 'report', 'diamond', (0.0, 0.0, 0.0), (1.0, 0.0, 0.0))
t0 = time.process_time(); quadsim.simulate(sc); print(json.dumps({'s': time.process_time() - t0}))
"""


def main() -> None:
    from quadsim.simulation.reference import simulate_reference
    out: dict = {}
    floor_figures(out)
    out["circle_1khz_cpu_ms"], out["circle_1khz_cpu_ms_min"], circle_steps = cpu_ms(CIRCLE)
    cfg500 = q.SimConfig(physics_rate_hz=500.0, outer_rate_hz=500.0, inner_rate_hz=500.0)
    out["circle_500hz_cpu_ms"], _, _ = cpu_ms(CIRCLE.with_(config=cfg500))
    out["diamond_1khz_cpu_ms"], out["diamond_1khz_cpu_ms_min"], _ = cpu_ms(DIAMOND)
    out["lqr_circle_1khz_cpu_ms"], _, _ = cpu_ms(CIRCLE.with_(gains=q.LQRGains.preset("tuned")))
    out["ns_per_step"] = out["circle_1khz_cpu_ms"] * 1e6 / circle_steps
    # the same 30 s circle under moderate Dryden turbulence plus indoor sensor noise and latency
    disturbed_ms, _, _ = cpu_ms(CIRCLE.with_(disturbance=MODERATE_INDOOR))
    out["disturbed_ns_per_step"] = disturbed_ms * 1e6 / circle_steps
    out["disturbed_vs_nominal"] = out["disturbed_ns_per_step"] / out["ns_per_step"]
    mc_sc = DIAMOND.with_(disturbance=MODERATE_INDOOR)
    q.montecarlo(mc_sc, runs=8, threads=2)  # compiled batch loaded
    mcs = [q.montecarlo(mc_sc, runs=1000, threads=2) for _ in range(3)]
    out["mc_1000_diamond_moderate_s"] = statistics.median(m.wall_s for m in mcs)
    summary = mcs[0].summary()
    out["mc_1000_mean_flight_s"] = float(np.mean([m.flight_time_s for m in mcs[0].metrics]))
    out["mc_1000_success_rate"] = summary["success_rate"]
    mc_steps = sum(round(m.flight_time_s * 1000) for m in mcs[0].metrics)
    out["mc_1000_ns_per_step_2cores"] = 1e9 * out["mc_1000_diamond_moderate_s"] / mc_steps
    # per-core cost of a Monte-Carlo step against one run of the same world on one thread (the
    # kernel variant the batch calls, metrics only; run 0 times out at 30 s as most runs do)
    threads = min(2, os.cpu_count() or 1)
    out["mc_1000_per_core_ns_per_step"] = threads * out["mc_1000_ns_per_step_2cores"]
    from quadsim.kernel.layout import N_ACC, no_recorder
    from quadsim.kernel.loop import run_one
    from quadsim.simulation.packing import kernel_args
    kargs, acc, x0 = kernel_args(mc_sc), np.zeros(N_ACC), mc_sc.initial_state()
    single_ms = median_thread_ms(lambda: run_one(x0.copy(), **kargs, rec=no_recorder(), acc=acc), n=11)
    single_steps = round(q.simulate(mc_sc).metrics.flight_time_s * 1000)
    out["mc_single_run_ns_per_step"] = single_ms * 1e6 / single_steps
    out["mc_per_core_vs_single_run"] = out["mc_1000_per_core_ns_per_step"] / out["mc_single_run_ns_per_step"]
    out["batch_runs_per_s_1core"] = batch_rate(1)
    out["batch_runs_per_s_2cores"] = batch_rate(2)
    out["batch_speedup_2cores"] = out["batch_runs_per_s_2cores"] / out["batch_runs_per_s_1core"]
    out["cold_start_cached_s"] = statistics.median(subprocess_json(COLD)["s"] for _ in range(3))
    with tempfile.TemporaryDirectory() as cache:
        out["cold_start_uncached_s"] = subprocess_json(COLD, env={"NUMBA_CACHE_DIR": cache})["s"]
    for key, code in (("run", PEAK_RUN), ("batch_10k", PEAK_BATCH)):
        m = subprocess_json(code)
        out[f"{key}_peak_mb"] = m["mb"]
        out[f"{key}_added_rss_mb"] = m["mb"] - m["base"]
        out[f"{key}_alloc_peak_mb"] = m["alloc"]
    out["import_baseline_rss_mb"] = m["base"]
    plain_s = subprocess_json(PLAIN, env={"QUADSIM_NO_JIT": "1"})["s"]
    out["uncompiled_diamond_cpu_ms"] = 1e3 * plain_s
    out["ratio_vs_uncompiled"] = 1e3 * plain_s / out["diamond_1khz_cpu_ms"]
    t0 = time.process_time()
    ref = simulate_reference(DIAMOND, rtol=1e-9, atol=1e-11)
    ivp_s = time.process_time() - t0
    r = q.simulate(DIAMOND)
    out["solve_ivp_diamond_cpu_ms"] = 1e3 * ivp_s
    out["ratio_vs_solve_ivp"] = 1e3 * ivp_s / out["diamond_1khz_cpu_ms"]
    out["max_pos_diff_vs_solve_ivp_m"] = float(np.linalg.norm(ref.pos_m - r.pos_m, axis=1).max())
    print(json.dumps({k: (float(f"{v:.4g}") if isinstance(v, float) else v) for k, v in out.items()}, indent=1))


if __name__ == "__main__":
    main()
