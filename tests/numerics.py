"""Tolerances from what is computed, not from one machine's round-off.

A Riccati solve (or any solver) returns its answer with an error set by the problem's conditioning
and the solver's backward error, which change with the LAPACK build, the CPU and the library
versions. `roundoff_spread` measures it where the test runs: the same computation on inputs moved
by a few hundred ulps, whose answers differ by what the solver cannot resolve (plus a negligible
first-order change). A comparison of two mathematically equal results then allows a fixed multiple
of that spread."""

from __future__ import annotations

import dataclasses

import numpy as np

EPS = np.finfo(float).eps
REL_NUDGE = 1e-13  # relative size of the input nudges (~450 ulp): far below any physical meaning
SAFETY = 10.0      # allowed error = SAFETY x the measured spread


def roundoff_spread(compute, nudge, *, probes: int = 4, seed: int = 0) -> float:
    """max over `probes` seeded nudges of max|compute(nudged) - compute(base)| / max|compute(base)|.
    nudge(rng) returns the nudged input; compute(None) is the base result."""
    rng = np.random.default_rng(seed)
    base = np.asarray(compute(None), dtype=float)
    scale = max(float(np.abs(base).max()), np.finfo(float).tiny)
    spread = 0.0
    for _ in range(probes):
        got = np.asarray(compute(nudge(rng)), dtype=float)
        spread = max(spread, float(np.abs(got - base).max()) / scale)
    return spread


def lqr_gain_tolerance(gains, vehicle, yaw_rad: float = 0.0) -> float:
    """Absolute tolerance on K (max-norm) for two designs of the same LQR problem: SAFETY x the
    round-off spread of `gains.design` under nudges of the Q and R weights, at least 100 eps."""

    def compute(g):
        return (gains if g is None else g).design(vehicle, yaw_rad).K

    def nudge(rng):
        def f(w):
            w = np.asarray(w, dtype=float)
            return tuple(w * (1.0 + REL_NUDGE * rng.uniform(-1.0, 1.0, w.shape)))

        return dataclasses.replace(gains, q_diag=f(gains.q_diag), r_diag=f(gains.r_diag))

    scale = float(np.abs(compute(None)).max())
    return SAFETY * max(roundoff_spread(compute, nudge), 10.0 * EPS) * scale
