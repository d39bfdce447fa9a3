"""Tune the report's PD controller robustly on the report's Crazyflie in the indoor world.

    python examples/tune_pd_robustly.py

The objective is the mean MSE over 8 plants drawn around the vehicle (mass and inertia ±10 %, kF
±5 %) flying the indoor world (motion capture at 100 Hz, 11 ms of latency), and every candidate must
keep a disk margin α ≥ 0.35 on every loop and a delay margin of twice its delay plus 5 ms
(`Constraints()`). Then both gain sets fly 64 plants and world streams no tune has seen. A few
seconds on 2 cores; the docs' tuning guide has the long runs.
"""

import quadsim as q
from quadsim.runtime import limit_blas_threads
from quadsim.studies.tune import Constraints, fresh_check, tune

limit_blas_threads()
scenario = q.Scenario(trajectory=q.DiamondHelix(), disturbance=q.Disturbance.preset("indoor"))
result = tune(scenario, objective="robust-mean", runs=8, budget=96, warm_start=64, seed=1,
              constraints=Constraints())
print(result.message)
print("tuned gains:", result.best_gains)
before, after = fresh_check(scenario, [scenario.gains, result.best_gains], runs=64)
for name, check in (("report's gains", before), ("tuned gains", after)):
    print(f"{name:15s} on 64 fresh runs: mean MSE {check.mean_mse_m2:.5f} m², p95 {check.p95_mse_m2:.5f} m², "
          f"no crash {100 * check.success_share:.0f} %")
