"""Pinned results: a fixed set of flights whose every bit is recorded, so that a change meant to
leave behaviour alone (a restructuring, a faster kernel) can be shown to.

Each controller's default or best preset x circle, diamond, figure-8, minimum-snap x calm, indoor,
outdoor-light; a 16-run Monte-Carlo; a small sweep. A case's fingerprint is a SHA-256 over every
time series of the result (or the batch's per-run arrays) and every metric, floats as their exact
bytes. `python tests/pinned.py --write` records them in tests/data/pinned_results.json with the
machine and library versions they were made with; tests/test_pinned.py recomputes them. Bit-for-bit
equality holds where the numerics fingerprint is the recorded one (the CPU, the kernel's compile
target, the BLAS libraries and their kernel family, the library versions: compiled code uses FMA
where the target has it, and LAPACK's last bits follow OpenBLAS's kernel family); elsewhere the test
compares every metric within a tolerance measured from nudged re-runs (tests/numerics.py) and says
which mode ran."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import sys
from pathlib import Path

import numpy as np

import quadsim
from quadsim.model.controllers import REGISTRY

PATH = Path(__file__).resolve().parent / "data" / "pinned_results.json"
CONTROLLERS = {"pd": "report", "lqr": "tuned", "se3": None}  # None: the default preset
TRAJECTORIES = ("circle", "diamond", "figure8", "minsnap")
WORLDS = ("calm", "indoor", "outdoor-light")


def environment() -> dict:
    """The numerics fingerprint the pins are recorded with (quadsim.runtime.numerics_fingerprint)."""
    from numerics import fingerprint

    return fingerprint()


def _hash_arrays(h, arrays) -> None:
    for a in arrays:
        a = np.ascontiguousarray(a)
        h.update(str(a.dtype).encode() + str(a.shape).encode())
        h.update(a.tobytes())


def _metrics_dict(m) -> dict:
    out = {}
    for f in dataclasses.fields(m):
        v = getattr(m, f.name)
        out[f.name] = float(v).hex() if isinstance(v, float) else v
    return out


def result_fingerprint(r) -> dict:
    h = hashlib.sha256()
    _hash_arrays(h, [r.t_s, r.pos_m, r.vel_mps, r.quat_wb, r.euler_rad, r.omega_b, r.wrench, r.rotor_thrust_N,
                     r.rotor_speed_rpm, r.rotor_saturated, r.final_state, r.ref.pos_m,
                     r.wind_mps if r.wind_mps is not None else np.zeros(0),
                     r.measured if r.measured is not None else np.zeros(0)])
    return {"sha256": h.hexdigest(), "metrics": _metrics_dict(r.metrics), "reason": r.reason, "failure": r.failure}


def flight_record(sc: quadsim.Scenario) -> dict:
    """What the tolerance mode compares of one flight: its metrics, reason and failure, as pinned."""
    r = quadsim.simulate(sc)
    return json.loads(json.dumps({"metrics": _metrics_dict(r.metrics), "reason": r.reason, "failure": r.failure}))


def flight_cases() -> dict[str, quadsim.Scenario]:
    cases = {}
    for ctrl, preset in CONTROLLERS.items():
        gains = REGISTRY[ctrl].preset(preset)
        for traj in TRAJECTORIES:
            for world in WORLDS:
                cases[f"{ctrl}/{traj}/{world}"] = quadsim.Scenario(
                    trajectory=quadsim.make_trajectory(traj), gains=gains,
                    disturbance=quadsim.Disturbance.preset(world))
    return cases


MONTECARLO = quadsim.Scenario(trajectory=quadsim.DiamondHelix(), gains=quadsim.PDGains(),
                              disturbance=quadsim.Disturbance.preset("outdoor-light"))
SWEEP = quadsim.Scenario(trajectory=quadsim.DiamondHelix(), gains=quadsim.PDGains(),
                         disturbance=quadsim.Disturbance.preset("indoor"))


def montecarlo_case(sc: quadsim.Scenario = MONTECARLO) -> dict:
    mc = quadsim.montecarlo(sc, runs=16, seed=5, keep=2)
    return {"metrics": [_metrics_dict(m) for m in mc.metrics],
            "kept": {str(i): result_fingerprint(p)["sha256"] for i, p in sorted(mc.paths.items())}}


def sweep_case(sc: quadsim.Scenario = SWEEP) -> dict:
    from quadsim.studies.sweep import Vary, sweep

    table = sweep(sc, [Vary("pd.kp_pos[0]", 4.0, 8.0, 3)], seeds=2)
    cols = {k: np.asarray(v) for k, v in sorted(table.columns.items())}
    h = hashlib.sha256()
    _hash_arrays(h, [v if v.dtype != object else v.astype(str) for v in cols.values()])
    return {"sha256": h.hexdigest(), "mse_m2": [float(x).hex() for x in cols["mse_m2"]]}


def compute() -> dict:
    flights = {name: result_fingerprint(quadsim.simulate(sc)) for name, sc in flight_cases().items()}
    return {"flights": flights, "montecarlo": montecarlo_case(), "sweep": sweep_case()}


def main() -> int:
    if sys.argv[1:] != ["--write"]:
        print("usage: python tests/pinned.py --write", file=sys.stderr)
        return 2
    from quadsim.runtime import limit_blas_threads

    limit_blas_threads()
    data = {"environment": environment(), **compute()}
    PATH.write_text(json.dumps(data, indent=1, sort_keys=True) + "\n", encoding="utf-8")
    print(f"wrote {PATH} ({len(data['flights'])} flights, a Monte-Carlo, a sweep)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
