"""ns per RK4 step of this tree against an earlier commit, measured in one run (printed, never
asserted): the report's PD on the 30 s circle through `simulate`, and the same scenario per run
inside a 1-thread `simulate_batch` of 64 runs.

    python benchmarks/bench_before_after.py [--base REV] [--rounds 5]

The earlier commit is checked out into a temporary git worktree; each tree is measured in its own
child process (`PYTHONPATH=<tree>`), alternately, `--rounds` times, so that both see the same
machine load; each child reports the median of 21 timed calls after its warm-up (its kernel is
compiled on first use: the base tree's first round can take minutes). Printed: the median of the
rounds' medians per tree and their ratio.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
BASE = "94358aa"  # main before the restructuring into packages

CHILD = r"""
import json, os, statistics, sys, time
# only the tree on PYTHONPATH: an editable install's finder would supply modules of the checkout
# it was installed from wherever the tree lacks them
sys.meta_path = [f for f in sys.meta_path if "editable" not in repr(f).lower()]
import quadsim as q
assert os.path.dirname(q.__file__) == os.path.join(os.environ["PYTHONPATH"], "quadsim"), q.__file__
if os.path.isdir(os.path.join(os.path.dirname(q.__file__), "studies")):
    from quadsim.studies.report import case_scenario
    from quadsim.simulation.batch import simulate_batch
else:  # the flat layout of earlier commits
    from quadsim.report import case_scenario
    from quadsim.batch import simulate_batch
sc = case_scenario("pd", "report", "circle", (0.0, 0.0, 0.0), (1.0, 0.0, 0.0))
steps = round(q.simulate(sc).metrics.flight_time_s * sc.config.physics_rate_hz)
def med(fn, n=21):
    fn()
    ts = []
    for _ in range(n):
        t0 = time.thread_time(); fn(); ts.append(time.thread_time() - t0)
    return statistics.median(ts)
sim = med(lambda: q.simulate(sc)) / steps * 1e9
runs = 64
batch = med(lambda: simulate_batch(sc, run_indices=range(runs), threads=1), n=7) / (runs * steps) * 1e9
print(json.dumps({"simulate_ns_per_step": sim, "batch_ns_per_step": batch, "mse": q.simulate(sc).metrics.mse_m2}))
"""


def measure(tree: Path) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree), OPENBLAS_NUM_THREADS="1", NUMBA_NUM_THREADS="1")
    p = subprocess.run([sys.executable, "-c", CHILD], cwd=tree, env=env, capture_output=True, text=True,
                       timeout=1800)
    if p.returncode != 0:
        raise SystemExit(f"bench_before_after: the child in {tree} failed:\n{p.stderr}")
    return json.loads(p.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--base", default=BASE, help=f"the earlier commit (default {BASE})")
    ap.add_argument("--rounds", type=int, default=5)
    ns = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="quadsim-base-") as tmp:
        base = Path(tmp) / "base"
        subprocess.run(["git", "worktree", "add", "--detach", "-q", str(base), ns.base], cwd=REPO, check=True)
        try:
            rounds = {"base": [], "this": []}
            for _ in range(ns.rounds):
                rounds["base"].append(measure(base))
                rounds["this"].append(measure(REPO))
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(base)], cwd=REPO, check=False)
    out = {"base": ns.base, "rounds": ns.rounds}
    for key in ("simulate_ns_per_step", "batch_ns_per_step"):
        b = statistics.median(r[key] for r in rounds["base"])
        t = statistics.median(r[key] for r in rounds["this"])
        out[key] = {"base": round(b, 1), "this": round(t, 1), "this_over_base": round(t / b, 3)}
    out["same_mse"] = rounds["base"][0]["mse"] == rounds["this"][0]["mse"]
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
