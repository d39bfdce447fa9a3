"""A Monte-Carlo in wind: the report's PD on the diamond helix, 400 runs in a steady 0.5 m/s
headwind with light Dryden turbulence, each run on its own random stream.

    python examples/montecarlo_wind.py        # writes montecarlo_wind.png in the current folder

Prints the summary statistics and draws the histogram of the runs' MSE (against the calm run's).
"""

import matplotlib

matplotlib.use("Agg")  # files only, no window
import matplotlib.pyplot as plt  # noqa: E402

import quadsim as q  # noqa: E402
from quadsim.runtime import limit_blas_threads  # noqa: E402

limit_blas_threads()
windy = q.Disturbance(wind_mps=(-0.5, 0.0, 0.0), turbulence=q.Turbulence("light"), seed=7)
scenario = q.Scenario(trajectory=q.DiamondHelix(), disturbance=windy)
mc = q.montecarlo(scenario, runs=400)
summary = mc.summary()
calm = q.simulate(q.Scenario(trajectory=q.DiamondHelix())).metrics.mse_m2
print(f"{summary['runs']} runs: MSE mean {summary['mse_m2_mean']:.5f} m², median {summary['mse_m2_median']:.5f}, "
      f"p95 {summary['mse_m2_p95']:.5f}, max {summary['mse_m2_max']:.5f} (calm: {calm:.5f} m²)")
print(f"reached the goal: {summary['n_reached_goal']}, timed out: {summary['n_timeout']}, "
      f"diverged: {summary['n_diverged']}")

fig, ax = plt.subplots(figsize=(6.0, 3.2), dpi=100)
ax.hist(mc.mse_m2, bins=40, color="tab:blue")
ax.axvline(calm, color="tab:red", label=f"calm air, {calm:.4f} m²")
ax.set_xlabel("MSE [m²]")
ax.set_ylabel("runs")
ax.set_title("PD on the diamond helix, 0.5 m/s headwind + light turbulence")
ax.legend()
fig.tight_layout()
fig.savefig("montecarlo_wind.png")
print("wrote montecarlo_wind.png")
