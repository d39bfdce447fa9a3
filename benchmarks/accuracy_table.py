"""The fixed-step integrator's accuracy (docs/report.md): the largest position difference of the
kernel (RK4, zero-order hold) from scipy's DOP853 (rtol 1e-10, atol 1e-12, the controller inside
the ODE) over each case, at 1 kHz and 10 kHz.

    python benchmarks/accuracy_table.py      # a Markdown table; ~1 minute
"""

from __future__ import annotations

import numpy as np

import quadsim as q
from quadsim.runtime import limit_blas_threads
from quadsim.simulation.reference import simulate_reference
from quadsim.studies.report import case_scenario

CASES = {
    "PD diamond (0,0,0) → (1,0,0)": case_scenario("pd", "report", "diamond", (0.0, 0.0, 0.0), (1.0, 0.0, 0.0)),
    "PD circle (0,0,0) → (1,0,0)": case_scenario("pd", "report", "circle", (0.0, 0.0, 0.0), (1.0, 0.0, 0.0)),
    "PD circle, own start": case_scenario("pd", "report", "circle", None, None),
    "LQR tuned diamond": case_scenario("lqr", "tuned", "diamond", (0.0, 0.0, 0.0), (1.0, 0.0, 0.0)),
    "LQR tuned circle, own start": case_scenario("lqr", "tuned", "circle", None, None),
}


def main() -> None:
    limit_blas_threads()
    print("| case | 1 kHz | 10 kHz |\n|---|---|---|")
    for name, sc in CASES.items():
        ref = simulate_reference(sc, rtol=1e-10, atol=1e-12)
        cells = []
        for rate in (1000.0, 10000.0):
            r = q.simulate(sc.with_(config=q.SimConfig(physics_rate_hz=rate, outer_rate_hz=rate, inner_rate_hz=rate)))
            n = min(len(r.pos_m), len(ref.pos_m))
            cells.append(f"{float(np.linalg.norm(r.pos_m[:n] - ref.pos_m[:n], axis=1).max()):.2g} m")
        print(f"| {name} | {cells[0]} | {cells[1]} |")


if __name__ == "__main__":
    main()
