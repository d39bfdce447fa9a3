"""Golden vectors from the Crazyflie firmware's own code: its PID cascade, its Mellinger and its
power distribution driven with seeded inputs, the outputs written as JSON for the tests.

    python scripts/firmware_vectors.py --firmware PATH [--out tests/data/firmware_vectors.json]

PATH is a crazyflie-firmware work tree or a git directory of one (quadsim.firmware.build compiles
the needed files with gcc; nothing of the firmware is kept). Each case runs in a fresh copy of the
library (the firmware keeps its controllers' state in file-scope variables). The inputs are rounded
to float32 before they are run and written with 9 significant digits (np.float32 reads each back
exactly), so that the firmware (float32) and the port (float64) read the same numbers;
tests/test_firmware_vectors.py flies the port through them step by step.

Cases: hover with position steps (the integrators at work), large errors (the roll/pitch and
velocity limits, thrust at its cap, the rate commands at ±32767, the integrals at their limits),
yaw across ±180°, the 2.1 Brushless platform's defaults, the Mellinger, and the power distribution
alone (the cap, the idle floor, int16 truncation).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

from quadsim.firmware import Firmware, build, firmware_inputs
from quadsim.kernel.layout import REF_ACC, REF_COLS, REF_POS, REF_VEL, REF_YAW

ROOT = Path(__file__).resolve().parents[1]


def _f32(a) -> np.ndarray:
    return np.asarray(a, dtype=np.float32).astype(np.float64)


def _short(x: float) -> float:
    """x with 9 significant digits: a float32 read back exactly by np.float32 (the JSON stays short)."""
    return float(f"{x:.9g}")


def _quat_zyx(roll, pitch, yaw):
    """q_wb (w, x, y, z) of Z-Y-X Euler angles [rad]."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy)


def _case(rng, n, *, pos_amp, att_amp_deg, rate_amp_dps, yaw0_deg=0.0, yaw_rate_dps=0.0, sp_steps=(),
          sp_yaw_deg=0.0, sp_far=False, gyro_noise_dps=0.05):
    """Seeded inputs of one case: the reference rows (n, REF_COLS) and measurements (n, 13)."""
    t = np.arange(n) / 1000.0
    ref = np.zeros((n, REF_COLS))
    ref[:, REF_POS + 2] = 1.0
    for t0, dx, dy, dz in sp_steps:
        on = t >= t0
        ref[on, REF_POS] += dx
        ref[on, REF_POS + 1] += dy
        ref[on, REF_POS + 2] += dz
    ref[:, REF_VEL:REF_VEL + 3] = rng.normal(0.0, 0.2, (n, 3)) * (0.0 if sp_far else 1.0)
    ref[:, REF_ACC:REF_ACC + 3] = rng.normal(0.0, 0.5, (n, 3))
    ref[:, REF_YAW] = math.radians(sp_yaw_deg)
    if sp_far:
        ref[:, REF_POS:REF_POS + 3] += (4.0, -3.0, 2.0)
    walk = np.cumsum(rng.normal(0.0, 1.0, (n, 3)), axis=0) / math.sqrt(n)
    p = np.array([0.0, 0.0, 1.0]) + pos_amp * walk
    v = np.gradient(p, 0.001, axis=0) * 0.05 + rng.normal(0.0, 0.02, (n, 3))
    phase = rng.uniform(0, 2 * math.pi, 3)
    att = np.radians(att_amp_deg) * np.sin(2 * math.pi * np.array([1.3, 0.9, 0.4]) * t[:, None] + phase)
    att[:, 2] += np.radians(yaw0_deg + yaw_rate_dps * t)
    s = np.zeros((n, 13))
    s[:, 0:3], s[:, 3:6] = p, v
    for k in range(n):
        s[k, 6:10] = _quat_zyx(*att[k])
    s[:, 10:13] = np.radians(rate_amp_dps) * np.sin(2 * math.pi * np.array([7.0, 5.0, 3.0]) * t[:, None] + phase)
    s[:, 10:13] += rng.normal(0.0, math.radians(gyro_noise_dps), (n, 3))
    return _f32(ref), _f32(s)


CASES = {  # name -> (controller, platform, seed, ticks, inputs' parameters)
    "pid_cf2_steps": ("pid", "cf2", 1, 1000, dict(pos_amp=0.05, att_amp_deg=3.0, rate_amp_dps=20.0,
                                                  sp_steps=((0.2, 0.5, 0.0, 0.0), (0.6, 0.0, -0.5, 0.3)))),
    "pid_cf2_saturation": ("pid", "cf2", 2, 600, dict(pos_amp=0.5, att_amp_deg=40.0, rate_amp_dps=900.0,
                                                       sp_far=True, gyro_noise_dps=5.0)),
    "pid_cf2_yaw_wrap": ("pid", "cf2", 3, 600, dict(pos_amp=0.05, att_amp_deg=2.0, rate_amp_dps=10.0,
                                                     yaw0_deg=170.0, yaw_rate_dps=25.0, sp_yaw_deg=-175.0)),
    "pid_cf21bl_steps": ("pid", "cf21bl", 4, 500, dict(pos_amp=0.05, att_amp_deg=3.0, rate_amp_dps=20.0,
                                                        sp_steps=((0.2, -0.3, 0.4, -0.2),))),
    "mellinger_cf2_steps": ("mellinger", "cf2", 5, 500, dict(pos_amp=0.05, att_amp_deg=3.0, rate_amp_dps=20.0,
                                                              sp_steps=((0.3, 0.3, 0.0, 0.2),))),
}


def _power_inputs(rng) -> np.ndarray:
    rows = [(36000.0, 0, 0, 0), (65000.0, 3000, -2000, 500), (64000.0, 32767, 32767, 32767),
            (1000.0, -32767, 20000, -15000), (0.0, 0, 0, 0), (36000.5, 1, -1, 1), (36000.7, -3, 3, -3)]
    rows += [(float(rng.uniform(0, 65535)), *(int(x) for x in rng.integers(-32767, 32768, 3))) for _ in range(40)]
    return _f32(np.array(rows, dtype=float))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--firmware", required=True, help="a crazyflie-firmware work tree or git directory")
    ap.add_argument("--out", default=str(ROOT / "tests" / "data" / "firmware_vectors.json"))
    ns = ap.parse_args(argv)
    builds = {p: build(ns.firmware, p) for p in ("cf2", "cf21bl")}
    out = {"firmware_commit": builds["cf2"].commit,
           "made_by": "python scripts/firmware_vectors.py --firmware PATH",
           "inputs": "ref: rows of pos (3), vel (3), acc (3), yaw [rad]; s: p, v, q_wb (w, x, y, z), omega_b [rad/s]",
           "outputs": "per 1 kHz tick: control_t thrust, roll, pitch, yaw; motors m1..m4 [PWM] after the cap; capped",
           "cases": {}}
    for name, (controller, platform, seed, n, params) in CASES.items():
        ref, s = _case(np.random.default_rng(seed), n, **params)
        fw = Firmware(builds[platform], controller)
        outs = [fw.step(k, firmware_inputs(ref[k], s[k])) for k in range(n)]
        out["cases"][name] = {
            "controller": controller, "platform": platform, "seed": seed,
            "ref": [[_short(x) for x in r[[REF_POS, REF_POS + 1, REF_POS + 2, REF_VEL, REF_VEL + 1, REF_VEL + 2,
                                           REF_ACC, REF_ACC + 1, REF_ACC + 2, REF_YAW]]] for r in ref],
            "s": [[_short(x) for x in row] for row in s], "out": [[_short(x) for x in o] for o in outs]}
    rows = _power_inputs(np.random.default_rng(6))
    fw = Firmware(builds["cf2"], "pid")
    out["power"] = {"in": [[_short(x) for x in r] for r in rows], "out": [fw.power(*r).tolist() for r in rows]}
    Path(ns.out).write_text(json.dumps(out, separators=(",", ":")) + "\n")
    print(f"wrote {ns.out}: {len(CASES)} cases and {len(rows)} power-distribution rows from firmware "
          f"{out['firmware_commit'][:12]}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
