"""Compile (or load from numba's cache) every kernel entry point, so the first real run is fast.
Cheap to call twice; safe from a background thread."""

from __future__ import annotations

import threading

from quadsim.params import SimConfig

_lock = threading.Lock()
_done = False


def warm_up() -> None:
    """Run a tiny flight with each controller through `simulate` and the batch API."""
    global _done
    with _lock:
        if _done:
            return
        from quadsim.batch import simulate_batch
        from quadsim.controllers import LQRGains, PDGains
        from quadsim.simulate import Scenario, simulate

        cfg = SimConfig(max_time_s=0.05)
        for gains in (PDGains(), LQRGains.preset("tuned")):
            sc = Scenario(controller=gains, config=cfg)
            simulate(sc)
            simulate_batch(sc, gains=[gains])
        _done = True


def warm_up_in_background() -> threading.Thread:
    """Start warm_up() on a daemon thread and return it."""
    t = threading.Thread(target=warm_up, name="quadsim-warmup", daemon=True)
    t.start()
    return t
