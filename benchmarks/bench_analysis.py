"""Linear-analysis benchmark: one JSON line per case with the median and minimum wall time of
`quadsim.analysis.analyze` (PD report, LQR tuned and report presets) and of
`margins_under_errors` with 200 plant draws (target: one analysis of one gain set <= 20 ms;
never asserted in tests).

    python benchmarks/bench_analysis.py          # ~8 s

Times are over repeated calls in this process after one warm-up call (the LQR design is cached by
`LQRGains.design`, so the LQR figures are the margins and poles alone, as in the app, where the
gains change less often than the plant). The machine is shared: medians move by ±30 %.
"""

from __future__ import annotations

import json
import os
import statistics
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import quadsim as q  # noqa: E402
from quadsim import analysis as an  # noqa: E402


def timed(fn, n: int) -> tuple[float, float]:
    """(median, min) wall time [ms] of fn() over n calls after one warm-up call."""
    fn()
    ts = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return 1e3 * statistics.median(ts), 1e3 * min(ts)


def main() -> None:
    cases = {
        "pd_report": q.Scenario(),
        "lqr_tuned": q.Scenario(gains=q.LQRGains.preset("tuned")),
        "lqr_report": q.Scenario(gains=q.LQRGains.preset("report")),
        "pd_report_motor_lag": q.Scenario(vehicle=q.Vehicle(motor_lag_per_s=50.0)),
    }
    for name, sc in cases.items():
        med, lo = timed(lambda sc=sc: an.analyze(sc), 51)
        print(json.dumps({"case": f"analyze {name}", "median_ms": round(med, 2), "min_ms": round(lo, 2),
                          "loops": len(an.analyze(sc).loops)}))
    for name in ("pd_report", "lqr_tuned"):
        sc = cases[name]
        med, lo = timed(lambda sc=sc: an.margins_under_errors(sc, n=200, seed=0), 3)
        print(json.dumps({"case": f"margins_under_errors {name} n=200", "median_ms": round(med, 1),
                          "min_ms": round(lo, 1), "per_draw_ms": round(med / 200, 2)}))


if __name__ == "__main__":
    main()
