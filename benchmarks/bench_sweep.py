"""Sweep benchmark (never asserted in tests): runs/s of the same sweep in this process,
on a dask LocalCluster of 2 worker processes, and through a scheduler address (a `dask scheduler`
and two `dask worker` processes started here on loopback); the per-task overhead from the same
sweep cut into small and large chunks. Prints one JSON object.

    python benchmarks/bench_sweep.py          # ~1-2 minutes on the 2-core machine
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import quadsim as q  # noqa: E402
from quadsim.simulation.warmup import warm_up  # noqa: E402
from quadsim.studies.sweep import DaskBackend, LocalBackend, parse_vary, sweep  # noqa: E402

SC = q.Scenario(trajectory=q.DiamondHelix())  # 9 s flights
VARY = [parse_vary("pd.kp_pos[0]=2:20:20"), parse_vary("pd.kd_pos[0]=2:20:20")]  # 400 points
SEEDS = 5  # 2000 runs


def timed(backend) -> dict:
    sweep(SC, VARY[:1], backend=backend)  # warm path
    r = sweep(SC, VARY, seeds=SEEDS, backend=backend)
    return {"runs": r.runs, "wall_s": r.wall_s, "runs_per_s": r.runs / r.wall_s}


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def main() -> None:
    warm_up()
    doc = {"cores": os.cpu_count(), "sweep": "PD diamond, 20 × 20 grid × 5 seeds"}
    doc["in_process"] = timed(LocalBackend())
    local = DaskBackend(workers=2, chunk=256)
    try:
        doc["local_cluster_2_workers"] = timed(local)
        small = DaskBackend(local.client, chunk=8)
        t8 = timed(small)
        t256 = doc["local_cluster_2_workers"]
        tasks8, tasks256 = -(-t8["runs"] // 8), -(-t256["runs"] // 256)
        doc["local_cluster_chunk_8"] = t8
        # two workers run tasks side by side: overhead per task on one worker = 2 × Δwall / Δtasks
        doc["per_task_overhead_ms"] = 2e3 * (t8["wall_s"] - t256["wall_s"]) / (tasks8 - tasks256)
    finally:
        local.close()
    port = _port()
    addr = f"tcp://127.0.0.1:{port}"
    procs = [subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
                               "--port", str(port), "--no-dashboard"], stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL)]
    try:
        time.sleep(2.0)
        for _ in range(2):
            procs.append(subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", addr, "--nthreads", "1",
                                           "--no-dashboard", "--host", "127.0.0.1"], stdout=subprocess.DEVNULL,
                                          stderr=subprocess.DEVNULL))
        remote = DaskBackend(scheduler=addr, chunk=256)
        try:
            remote.client.wait_for_workers(2, timeout=60)
            remote.warm()
            doc["scheduler_address_2_workers"] = timed(remote)
        finally:
            remote.close()
    finally:
        for p in procs:
            p.terminate()
        for p in procs:
            p.wait(timeout=30)
    base = doc["in_process"]["runs_per_s"]
    for k in ("local_cluster_2_workers", "scheduler_address_2_workers"):
        doc[k]["vs_in_process"] = doc[k]["runs_per_s"] / base
    json.dump(doc, sys.stdout, indent=1)
    print()


if __name__ == "__main__":
    main()
