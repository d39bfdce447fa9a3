"""The app's limits on what its inputs may hold, in one place, and the check that names a value
beyond them. Finite values outside are refused with the field named (never clamped); the guard
(app.guard) checks every value a tab sends against them first."""

from __future__ import annotations

import math

WEIGHT_MAX = 1e12  # weights in (1e-12, 1e12): Q ≥ 0, R ≥ 1e-12 (a smaller R is numerically singular)
GAIN_MAX = 1e6  # linear gains: typed or loaded values beyond are refused

# trajectory and scenario number inputs: (min, max) or magnitudes
DURATION_RANGE_S = (0.5, 120.0)
SIZE_MAX_M = 20.0  # radius, height, length, corner magnitudes, step sizes
POINT_MAX_M = 50.0  # custom start / stop, hover points, waypoints
SPEED_MAX_MPS = 20.0
ANGLE_MAX_RAD = 2.0 * math.pi
COUNT_MAX = 100.0  # unitless parameters (turns, laps)
UNIT_MAX = {"m": SIZE_MAX_M, "s": DURATION_RANGE_S[1], "m/s": SPEED_MAX_MPS, "rad": ANGLE_MAX_RAD}

# the world
WIND_MAX_MPS = 30.0
NOISE_MAX = {"noise_pos_m": 1.0, "noise_vel_mps": 5.0, "noise_att_rad": 0.5, "noise_rate_rps": 5.0}
LATENCY_MAX_MS = 200.0
ERROR_MAX_PCT = 90.0


def check_limit(name: str, value, lo: float, hi: float, unit: str) -> None:
    """ValueError naming `name` if value is a finite number outside [lo, hi] (anything else is
    left to quadsim's own checks, which also name the field)."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        return
    if not math.isfinite(v):
        return
    unit = f" {unit}" if unit else ""
    if lo == -hi and not -hi <= v <= hi:
        raise ValueError(f"{name}: must be within ±{hi:g}{unit} in the app, got {v:g}")
    if v > hi:
        raise ValueError(f"{name}: must be ≤ {hi:g}{unit} in the app, got {v:g}")
    if v < lo:
        raise ValueError(f"{name}: must be ≥ {lo:g}{unit} in the app, got {v:g}")
