"""Compile (or load from numba's cache) the kernel entry points, so the first real run is fast.
Cheap to call twice; safe from a background thread."""

from __future__ import annotations

import threading

from quadsim.model.config import SimConfig

_lock = threading.Lock()
_done: set[str] = set()


def warm_up(*, batch: bool = True) -> None:
    """Run a tiny flight with each controller through `simulate` and, with batch, the batch API
    (its parallel kernel is a separate compile: the app, which never batches, skips it)."""
    parts = ("simulate", "batch") if batch else ("simulate",)
    with _lock:
        if _done.issuperset(parts):
            return
        from quadsim.model.controllers import LQRGains, PDGains
        from quadsim.simulation.batch import simulate_batch
        from quadsim.simulation.simulate import Scenario, simulate

        cfg = SimConfig(max_time_s=0.05)
        for gains in (PDGains(), LQRGains.preset("tuned")):
            sc = Scenario(gains=gains, config=cfg)
            simulate(sc)
            if batch:
                simulate_batch(sc, gains=[gains])
        _done.update(parts)


def warm_up_in_background(*, batch: bool = True) -> threading.Thread:
    """Start warm_up(batch=batch) on a daemon thread and return it."""
    t = threading.Thread(target=warm_up, kwargs={"batch": batch}, name="quadsim-warmup", daemon=True)
    t.start()
    return t
