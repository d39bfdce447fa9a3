"""The kernel's compiled variants: what each costs to compile and what its specialisation buys.

    python benchmarks/bench_variants.py          # ~4 minutes on the 2-core machine

For every variant `quadsim warmup --all` builds (quadsim.kernel.loop.Variant: the control law x
ideal motors, motor dynamics or identified rotors) it prints

- its compile time: one fresh process with an empty kernel cache, one variant at a time (nothing
  else of this benchmark runs meanwhile);
- its cost per physics step [ns] on a flight of its kind (a 30 s circle; on identified rotors the
  default gains' flight, however long it lasts), CPU time of this thread, median of interleaved
  rounds;
- the same flight on the *generic* variant of the same rotor model, in which every law is compiled
  in and chosen at run time (what one variant per motor model would cost instead of one per law),
  and the speed-up of the specialised variant over it;

and then what the parts decided at run time cost in a calm world: the world's paths (wind, gust,
turbulence, noise, latency, held position: each tested per step) against the pricing variant
without them, and the recorder. A part whose specialisation buys under 3 % is decided at run time.

Then one JSON object with every figure. Ratios are from this one run; the machine is shared, so
single figures move by ±10 % between runs.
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

import numba  # noqa: E402
import numpy as np  # noqa: E402

import quadsim as q  # noqa: E402
from quadsim.kernel import loop  # noqa: E402
from quadsim.kernel.jit import specialise  # noqa: E402
from quadsim.kernel.laws import lqr_inner, pd_inner, pd_outer, se3_inner  # noqa: E402
from quadsim.kernel.layout import (  # noqa: E402
    CTRL_LQR,
    CTRL_MEL,
    CTRL_PD,
    CTRL_PID,
    CTRL_SE3,
    N_ACC,
    N_GAINS,
    Recorder,
    no_recorder,
)
from quadsim.kernel.mellinger_law import mellinger_inner, mellinger_outer  # noqa: E402
from quadsim.kernel.pid_law import pid_inner, pid_outer  # noqa: E402
from quadsim.simulation.packing import kernel_args  # noqa: E402
from quadsim.simulation.warmup import _cases  # noqa: E402
from quadsim.studies.report import case_scenario  # noqa: E402

TAG = N_GAINS - 1  # the generic variant reads the controller id from the gains vector's last slot (unused by every law)
CIRCLE = case_scenario("pd", "report", "circle", (0.0, 0.0, 0.0), (1.0, 0.0, 0.0))  # 30 s, timeout
MOTORS = {"ideal": q.Vehicle(), "lag": q.Vehicle(motor_lag_per_s=30.0), "rotors": q.Vehicle.preset("cf2x_L250")}


@numba.njit(inline="always", error_model="numpy")
def generic_outer(ref, k, m, gains, veh, cmd, mem, dt):
    """Every law's outer stage, chosen at run time by gains[TAG]."""
    if gains[TAG] == CTRL_PD:
        return pd_outer(ref, k, m, gains, veh, cmd, mem, dt)
    if gains[TAG] == CTRL_PID:
        return pid_outer(ref, k, m, gains, veh, cmd, mem, dt)
    return mellinger_outer(ref, k, m, gains, veh, cmd, mem, dt) if gains[TAG] == CTRL_MEL else cmd


@numba.njit(inline="always", error_model="numpy")
def generic_inner(ref, k, cmd, m, gains, veh, mem, dt):
    """Every law's inner stage, chosen at run time by gains[TAG]."""
    c = gains[TAG]
    if c == CTRL_PD:
        return pd_inner(ref, k, cmd, m, gains, veh, mem, dt)
    if c == CTRL_LQR:
        return lqr_inner(ref, k, cmd, m, gains, veh, mem, dt)
    if c == CTRL_SE3:
        return se3_inner(ref, k, cmd, m, gains, veh, mem, dt)
    if c == CTRL_PID:
        return pid_inner(ref, k, cmd, m, gains, veh, mem, dt)
    return mellinger_inner(ref, k, cmd, m, gains, veh, mem, dt)


def generic(motors: str):
    """The generic variant of one rotor model (every law compiled in)."""
    return specialise(loop._run_one, f"generic_{motors}_bench", OUTER=generic_outer, INNER=generic_inner,
                      LAG=motors != "ideal", ROTORS=motors == "rotors")


COMPILE = """
import json, sys, time
import quadsim
from quadsim.simulation.warmup import _scenario
sc = _scenario(*sys.argv[1].split("/"))
t0 = time.perf_counter()
quadsim.simulate(sc)
print(json.dumps({"s": time.perf_counter() - t0}))
"""

COMPILE_GENERIC = """
import json, sys, time
sys.path.insert(0, sys.argv[2])
import numpy as np
from bench_variants import TAG, generic
from quadsim.kernel.layout import N_ACC, no_recorder
from quadsim.simulation.packing import kernel_args
from quadsim.simulation.warmup import _scenario
sc = _scenario("pd", sys.argv[1])
kargs = kernel_args(sc)
kargs["gains"][TAG] = 0.0
t0 = time.perf_counter()
generic(sys.argv[1])(sc.initial_state(), **kargs, rec=no_recorder(), acc=np.zeros(N_ACC))
print(json.dumps({"s": time.perf_counter() - t0}))
"""


def compile_s(code: str, *args: str) -> float:
    """Seconds to build one variant in a fresh process with an empty kernel cache."""
    with tempfile.TemporaryDirectory() as cache:
        out = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, check=True,
                             env={**os.environ, "NUMBA_CACHE_DIR": cache}, timeout=600)
    return json.loads(out.stdout.strip().splitlines()[-1])["s"]


def flight(ctrl: str, motors: str) -> q.Scenario:
    gains = q.default_gains(ctrl, "firmware-cf2x_L250" if ctrl in ("mellinger", "pid") else None)
    return CIRCLE.with_(gains=gains, vehicle=MOTORS[motors])


def interleaved_ns(cases: dict, rounds: int = 21) -> dict:
    """Median ns per physics step of each case (name -> (callable, steps)), in interleaved rounds."""
    for fn, _ in cases.values():
        fn()
    ts: dict = {name: [] for name in cases}
    for _ in range(rounds):
        for name, (fn, _) in cases.items():
            t0 = time.thread_time()
            fn()
            ts[name].append(time.thread_time() - t0)
    return {name: 1e9 * statistics.median(ts[name]) / steps for name, (_, steps) in cases.items()}


def main() -> None:
    here = os.path.dirname(os.path.abspath(__file__))
    variants = _cases(every_variant=True)
    compile_times = {f"{c}_{m}": compile_s(COMPILE, f"{c}/{m}") for c, m in variants}
    generic_compile = {m: compile_s(COMPILE_GENERIC, m, here) for m in MOTORS}
    cases: dict = {}
    for c, m in variants:
        sc = flight(c, m)
        kargs = kernel_args(sc)
        x0, acc = sc.initial_state(), np.zeros(N_ACC)
        steps = round(q.simulate(sc).metrics.flight_time_s * sc.config.physics_rate_hz)
        v = loop.features(kargs["ctrl_id"], kargs["veh"], kargs["veh_model"])
        tagged = dict(kargs, gains=kargs["gains"].copy())
        tagged["gains"][TAG] = float(v.ctrl)
        for tag, fn, args in (("own", loop.one_run(v), kargs), ("generic", generic(m), tagged)):
            cases[(f"{c}_{m}", tag)] = (lambda fn=fn, args=args, x0=x0, acc=acc:
                                        fn(x0.copy(), **args, rec=no_recorder(), acc=acc), steps)
    # the parts decided at run time, priced on the PD circle with ideal motors
    kargs = kernel_args(CIRCLE)
    x0, acc = CIRCLE.initial_state(), np.zeros(N_ACC)
    v = loop.features(kargs["ctrl_id"], kargs["veh"], kargs["veh_model"])
    steps = round(q.simulate(CIRCLE).metrics.flight_time_s * 1000.0)
    n = CIRCLE.config.max_iterations * CIRCLE.config.samples_per_iteration
    rec = Recorder(True, np.empty((n, 17)), np.empty((n, 12)), np.empty((n, 4)), np.empty((n, 4)),
                        np.zeros(n, dtype=np.bool_), np.zeros((n, 3)), np.zeros((n, 12)))
    for tag, fn, r in (("without the world's paths", loop.one_run(v, world=False), no_recorder()),
                       ("kernel", loop.one_run(v), no_recorder()), ("recording", loop.one_run(v), rec)):
        cases[("parts", tag)] = (lambda fn=fn, r=r: fn(x0.copy(), **kargs, rec=r, acc=acc), steps)
    ns = interleaved_ns(cases)

    print(f"{'variant':18s} {'compile [s]':>11s} {'ns/step':>8s} {'generic ns/step':>15s} {'speed-up':>8s}")
    table = {}
    for c, m in variants:
        name = f"{c}_{m}"
        own, gen = ns[(name, "own")], ns[(name, "generic")]
        table[name] = {"compile_s": compile_times[name], "ns_per_step": own, "generic_ns_per_step": gen,
                       "speedup_over_generic": gen / own}
        print(f"{name:18s} {compile_times[name]:11.1f} {own:8.1f} {gen:15.1f} {gen / own:7.2f}x")
    for m, s in generic_compile.items():
        print(f"{'generic_' + m:18s} {s:11.1f}")
    base = ns[("parts", "kernel")]
    world = base / ns[("parts", "without the world's paths")] - 1.0
    recording = ns[("parts", "recording")] / base - 1.0
    print(f"run-time parts on the PD circle, ideal motors ({base:.1f} ns/step): the world's paths in a calm world "
          f"{100 * world:+.1f} %, the recorder {100 * recording:+.1f} %")
    print(json.dumps({"variants": table, "generic_compile_s": generic_compile,
                      "total_compile_s": sum(compile_times.values()),
                      "world_paths_in_calm_air_rel": world, "recorder_rel": recording}, indent=1))


if __name__ == "__main__":
    main()
