#!/usr/bin/env python
"""The firmware's controllers against quadsim's on every identified Crazyflie: the firmware PID
cascade's defaults, the firmware Mellinger's defaults, the SE(3) preset and the report's PD, in the
calm, indoor and outdoor-light worlds, on a circle (radius 1 m, 10 s) and a figure-8 (half-width 1 m,
one 10 s lap): the 95th percentile and the RMS of the position error ‖p − p_des‖ over every sample of
the RUNS flights that did not diverge (one flight in calm air, whose runs are all equal), and how
many diverged.

    python scripts/firmware_table.py [--runs 20] [--json]

Each controller flies at its own loop rates (ControllerSpec.rates_hz: the PID at 100/500 Hz, the
Mellinger at 500/500 Hz; PD and SE(3) at the defaults, 1 kHz). Runs are seeded (the world's seed,
run index 0..RUNS-1): the table is the same on every run of the script on one machine.
"""

from __future__ import annotations

import argparse
import json
import math
import sys

import numpy as np

import quadsim as q
from quadsim.model.controllers import REGISTRY

VEHICLES = ("cf2x_L250", "cf2x_P250", "cf2x_T350", "cf21B_500")
WORLDS = ("calm", "indoor", "outdoor-light")
TRAJECTORIES = {"circle": dict(duration_s=10.0), "figure8": dict(period_s=10.0)}  # Crazyflie-sized
CONTROLLERS = (("pid", None), ("mellinger", None), ("se3", None), ("pd", "report"))


def cell(vehicle_name: str, ctrl: str, preset: str | None, world: str, trajectory: str, runs: int) -> dict:
    spec = REGISTRY[ctrl]
    vehicle = q.Vehicle.preset(vehicle_name)
    gains = spec.preset(preset) if preset else spec.preset_for(vehicle)
    cfg = q.SimConfig() if spec.rates_hz is None else q.SimConfig(outer_rate_hz=spec.rates_hz[0],
                                                                  inner_rate_hz=spec.rates_hz[1])
    sc = q.Scenario(trajectory=q.make_trajectory(trajectory, **TRAJECTORIES[trajectory]), gains=gains,
                    vehicle=vehicle, config=cfg, disturbance=q.Disturbance.preset(world))
    n = 1 if world == "calm" else runs
    errors, diverged = [], 0
    for i in range(n):
        r = q.simulate(sc, run_index=i)
        if r.status == "diverged":
            diverged += 1
        else:
            errors.append(np.linalg.norm(r.error_m, axis=1))
    e = np.concatenate(errors) if errors else np.array([np.nan])
    name = preset or spec.own_preset(vehicle_name) or spec.presets[-1]  # what preset_for chose
    return {"vehicle": vehicle_name, "controller": ctrl, "gains": name, "world": world,
            "trajectory": trajectory, "runs": n, "diverged": diverged, "p95_m": float(np.percentile(e, 95)),
            "rms_m": float(math.sqrt(np.mean(e * e)))}


def _cm(x_m: float) -> str:
    cm = 100.0 * x_m
    return f"{cm:.0f}" if cm >= 10 else f"{cm:.2g}"


def markdown(rows: list[dict]) -> str:
    heads = [f"{REGISTRY[c].label} {t}" for c, _ in CONTROLLERS for t in TRAJECTORIES]
    out = ["| vehicle | world | " + " | ".join(heads) + " |", "|---|---|" + "---|" * len(heads)]
    by = {(r["vehicle"], r["world"], r["controller"], r["trajectory"]): r for r in rows}
    for v in VEHICLES:
        for w in WORLDS:
            cells = []
            for c, _ in CONTROLLERS:
                for t in TRAJECTORIES:
                    r = by[(v, w, c, t)]
                    crash = f" ({r['diverged']}/{r['runs']} diverged)" if r["diverged"] else ""
                    cells.append(f"{_cm(r['p95_m'])} / {_cm(r['rms_m'])}{crash}"
                                 if math.isfinite(r["rms_m"]) else f"diverged ({r['diverged']}/{r['runs']})")
            out.append(f"| {v} | {w} | " + " | ".join(cells) + " |")
    return "\n".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=20, help="flights per cell in the noisy worlds (default 20)")
    ap.add_argument("--json", action="store_true", help="print the rows as JSON")
    ns = ap.parse_args(argv)
    rows = [cell(v, c, p, w, t, ns.runs) for v in VEHICLES for w in WORLDS for c, p in CONTROLLERS
            for t in TRAJECTORIES]
    print(json.dumps(rows, indent=1) if ns.json else markdown(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
