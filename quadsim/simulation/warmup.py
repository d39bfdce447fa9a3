"""Build kernel variants ahead of their first real run (compile them, or load them from numba's
disk cache), so that run starts at once. Cheap to call twice; safe from a background thread.

The kernel compiles one variant per feature set (docs/internals.md §3.3): the controller, and
ideal motors, motor dynamics or identified rotors (the same variant flies calm and disturbed
worlds, and records a flight or not), and a parallel loop around each for batches. A process builds
a variant on its first use anyway; warming up moves that wait to a moment of the caller's choosing,
the default scenario's variant first.
"""

from __future__ import annotations

import itertools
import threading
from typing import TYPE_CHECKING

from quadsim.model.config import SimConfig
from quadsim.model.controllers import REGISTRY
from quadsim.model.vehicle import Vehicle

if TYPE_CHECKING:
    from quadsim.model.scenario import Scenario

_lock = threading.Lock()
_done: set[tuple[str, str, str]] = set()

MOTORS = ("ideal", "lag", "rotors")  # rotors: an identified vehicle's (the firmware's laws fly those only)
_VEHICLES = {"ideal": Vehicle(), "lag": Vehicle(motor_lag_per_s=20.0), "rotors": Vehicle.preset("cf2x_L250")}


def _cases(every_variant: bool) -> list[tuple[str, str]]:
    """(controller, motors) of every variant the registry's laws can fly (a law that refuses a vehicle,
    `ControllerSpec.flies`, has no variant for its motors)."""
    cases = [(c, m) for c, m in itertools.product(REGISTRY, MOTORS) if REGISTRY[c].flies(_VEHICLES[m])]
    return cases if every_variant else [(c, m) for c, m in cases if m == "ideal"]


def _scenario(controller: str, motors: str) -> Scenario:
    from quadsim.model.scenario import Scenario

    spec = REGISTRY[controller]
    return Scenario(gains=spec.preset_for(_VEHICLES[motors]), config=SimConfig(max_time_s=0.05),
                    vehicle=_VEHICLES[motors])


def _todo(every_variant: bool, part: tuple[int, int]) -> list[tuple[str, str]]:
    """The variants warm_up(every_variant, part) builds, in order: the default scenario's first."""
    i, n = part
    if isinstance(i, bool) or isinstance(n, bool) or not (isinstance(i, int) and isinstance(n, int) and 0 <= i < n):
        raise ValueError(f"part: expected (i, n) with 0 ≤ i < n, got {part!r}")
    return _cases(every_variant)[i::n]


def warm_up(*, batch: bool = True, every_variant: bool = False, part: tuple[int, int] = (0, 1)) -> list[str]:
    """Build kernel variants by flying 0.05 s runs: first the default scenario's (PD, ideal motors),
    then LQR's and SE(3)'s with ideal motors; with batch, each one's parallel batch loop too, right
    after it in the same process. every_variant=True builds every variant (PD, LQR, SE(3) × ideal
    motors, motor dynamics, identified rotors, and the firmware Mellinger and PID on identified rotors:
    11, ~15 s
    each with its batch loop on the 2-core machine, once per machine). part=(i, n): only every n-th
    of them from the i-th, so that n processes can build them side by side (`quadsim warmup --jobs
    n`; numba's cache keeps each variant in its own entry). Returns what this call built
    ('pd_ideal', 'pd_ideal_batch', …), in the order built."""
    todo = _todo(every_variant, part)
    built = []
    with _lock:
        from quadsim.simulation.batch import simulate_batch
        from quadsim.simulation.simulate import simulate

        for case in todo:
            sc = _scenario(*case)
            for kind in ("record", "batch") if batch else ("record",):
                if (*case, kind) in _done:
                    continue
                if kind == "record":
                    simulate(sc)
                else:
                    simulate_batch(sc, gains=[sc.gains])
                _done.add((*case, kind))
                built.append("_".join(case) + ("_batch" if kind == "batch" else ""))
    return built


def warm_up_in_background(*, batch: bool = True) -> threading.Thread:
    """Start warm_up(batch=batch) on a daemon thread and return it."""
    t = threading.Thread(target=warm_up, kwargs={"batch": batch}, name="quadsim-warmup", daemon=True)
    t.start()
    return t
