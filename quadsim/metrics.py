"""Tracking metrics of a flight (docs/architecture.md §2.5): MSE is the mean over the 0.01 s samples
t = 0, …, t_end - 0.01 of the squared Euclidean position error ‖p - p_des‖² [m²] (summed over
x, y, z, not averaged per axis)."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from quadsim.kernel import (
    A_EFFORT,
    A_FINAL_ERR,
    A_ITER,
    A_MAX_ERR,
    A_N_SAMPLES,
    A_N_SAT,
    A_SSE,
    A_STATUS,
    A_T_END,
    STATUS_NAMES,
)


@dataclass(frozen=True)
class Metrics:
    """mse_m2: mean ‖p - p_des‖² [m²]; mse_axis_m2 (3,): per-axis mean squared error [m²] (they
    sum to mse_m2); rmse_m = √mse; max_error_m, final_error_m: ‖p - p_des‖ max over samples and
    at t_end [m]; goal_distance_m: ‖p(t_end) - stop‖ [m]; iterations (0.05 s each), flight_time_s;
    status: reached_goal | timeout | diverged; rotor_limit_fraction: share of samples with a rotor
    at a thrust limit; control_effort_N2s: ∫ Σ_i (F_i - m·g/4)² dt [N²·s]."""

    mse_m2: float
    mse_axis_m2: tuple[float, float, float]
    rmse_m: float
    max_error_m: float
    final_error_m: float
    goal_distance_m: float
    iterations: int
    flight_time_s: float
    status: str
    rotor_limit_fraction: float
    control_effort_N2s: float
    n_samples: int

    @classmethod
    def from_accumulators(cls, acc: np.ndarray, *, final_pos_m: np.ndarray, stop_m: np.ndarray) -> Metrics:
        """Metrics of the kernel's accumulators acc (N_ACC,), the final position (3,) and the stop (3,) [m]."""
        p = np.asarray(final_pos_m, dtype=float)
        goal_distance_m = float(np.linalg.norm(p - np.asarray(stop_m))) if np.all(np.isfinite(p)) else math.inf
        n = int(acc[A_N_SAMPLES])
        sse = np.asarray(acc[A_SSE:A_SSE + 3], dtype=float)
        axis = tuple(float(x) for x in (sse / n if n else np.full(3, np.nan)))
        mse = float(sum(axis))
        return cls(
            mse_m2=mse, mse_axis_m2=axis, rmse_m=float(np.sqrt(mse)), max_error_m=float(acc[A_MAX_ERR]),
            final_error_m=float(acc[A_FINAL_ERR]), goal_distance_m=float(goal_distance_m),
            iterations=int(acc[A_ITER]), flight_time_s=round(float(acc[A_T_END]), 9),
            status=STATUS_NAMES[int(acc[A_STATUS])],
            rotor_limit_fraction=float(acc[A_N_SAT] / n) if n else 0.0,
            control_effort_N2s=float(acc[A_EFFORT]), n_samples=n,
        )

    def to_dict(self) -> dict:
        d = asdict(self)
        d["mse_axis_m2"] = list(self.mse_axis_m2)
        return d


def mse_from_series(pos_m: np.ndarray, pos_des_m: np.ndarray) -> float:
    """MSE [m²] of sampled positions pos_m (N, 3) against pos_des_m (N, 3)."""
    return float(np.mean(np.sum((np.asarray(pos_m) - np.asarray(pos_des_m)) ** 2, axis=1)))


# --- How a diverged run failed (docs/architecture.md §2.4) -------------------------------------------
# A post-hoc reading of the recorded samples of the partial Result; the kernel only says whether the
# state became non-finite or the tracking error left the bound.
SATURATED_SHARE = 0.5  # "saturated": a rotor at a limit in >= this share of the last second's samples
SATURATED_WINDOW_S = 1.0
OSC_GROWTH = 1.2  # "oscillation": >= OSC_MIN_SWINGS successive swings, each >= OSC_GROWTH × the previous
OSC_MIN_SWINGS = 3
OSC_HYSTERESIS = 0.02  # a turning point counts once the signal has come back by 2 % of its range ...
OSC_HYSTERESIS_FLOOR = 1e-3  # ... and by at least 1 mm or 1 mrad
OSC_MIN_SWING_OF_BOUND = 0.1  # the largest swing of a position error must reach 10 % of the bound ...
OSC_MIN_SWING_RAD = 0.5  # ... and of roll or pitch 0.5 rad peak to peak


@dataclass(frozen=True)
class Oscillation:
    """A growing oscillation of one signal: `swings` successive swings (turning point to turning
    point), each >= OSC_GROWTH × the one before; first_peak and last_peak are half the first and last
    swing (the amplitude) [m or rad]; period_s = 2 × the mean time between its turning points."""

    signal: str
    unit: str
    swings: int
    first_peak: float
    last_peak: float
    period_s: float


@dataclass(frozen=True)
class Failure:
    """kind: 'non-finite' | 'saturated' | 'oscillation' | 'drift'; saturated_share: share of the
    window's samples (the last second, or the whole run if shorter) with a rotor at a limit;
    window_samples: its length; oscillation: the growing oscillation found, if any."""

    kind: str
    saturated_share: float
    window_samples: int
    oscillation: Oscillation | None


def turning_points(s: np.ndarray, hysteresis: float) -> list[int]:
    """Indices of the alternating maxima and minima of s (N,): an extreme counts once s has moved
    back from it by more than `hysteresis` (wiggles smaller than that are ignored)."""
    tps: list[int] = []
    direction = 0  # +1 rising, -1 falling, 0 not yet moved by more than the hysteresis
    ext = 0
    for i in range(1, len(s)):
        if direction == 0:
            if abs(s[i] - s[0]) > hysteresis:
                direction, ext = (1 if s[i] > s[0] else -1), i
        elif direction * (s[i] - s[ext]) > 0.0:
            ext = i
        elif direction * (s[ext] - s[i]) > hysteresis:
            tps.append(ext)
            direction, ext = -direction, i
    return tps


def growing_oscillation(t_s: np.ndarray, s: np.ndarray, *, min_swing: float, signal: str = "",
                        unit: str = "") -> Oscillation | None:
    """The longest run (the latest of equals) of >= OSC_MIN_SWINGS successive swings of s, each
    >= OSC_GROWTH × the previous, whose largest swing is >= min_swing; None if there is none."""
    s = np.asarray(s, dtype=float)
    if s.size < 4 or not np.all(np.isfinite(s)):
        return None
    h = max(OSC_HYSTERESIS_FLOOR, OSC_HYSTERESIS * float(s.max() - s.min()))
    tp = turning_points(s, h)
    swings = np.abs(np.diff(s[tp]))
    best: tuple[int, int] | None = None  # (first, last) swing index of the best run
    start = 0
    for k in range(len(swings)):
        if k > 0 and swings[k] < OSC_GROWTH * swings[k - 1]:
            start = k
        n = k - start + 1
        if n >= OSC_MIN_SWINGS and swings[k] >= min_swing and (best is None or n >= best[1] - best[0] + 1):
            best = (start, k)
    if best is None:
        return None
    a, b = best
    n = b - a + 1
    period = 2.0 * float(t_s[tp[b + 1]] - t_s[tp[a]]) / n
    return Oscillation(signal=signal, unit=unit, swings=n, first_peak=float(swings[a]) / 2.0,
                       last_peak=float(swings[b]) / 2.0, period_s=period)


def classify_failure(nonfinite: bool, *, t_s: np.ndarray, error_m: np.ndarray, euler_rad: np.ndarray,
                     rotor_saturated: np.ndarray, sample_s: float, diverge_error_m: float) -> Failure:
    """How a diverged run failed, from its samples before the divergence (docs/architecture.md §2.4):
    'non-finite' if the state became NaN/inf (`nonfinite`); else 'oscillation' if a position-error
    component or roll/pitch shows a growing oscillation (`growing_oscillation`; the largest swing
    >= 10 % of the bound for positions, >= 0.5 rad for angles), whether or not the rotors then
    saturated; else 'saturated' if a rotor was at a limit in >= 50 % of the last second's samples
    (the whole run if shorter); else 'drift'."""
    sat = np.asarray(rotor_saturated, dtype=bool)
    window = min(len(sat), max(1, round(SATURATED_WINDOW_S / sample_s)))
    share = float(np.mean(sat[len(sat) - window:])) if window else 0.0
    if nonfinite:
        return Failure("non-finite", share, window, None)
    err = np.asarray(error_m, dtype=float).reshape(-1, 3)
    ang = np.asarray(euler_rad, dtype=float).reshape(-1, 3)
    signals = [(f"{axis} error", "m", err[:, i], OSC_MIN_SWING_OF_BOUND * diverge_error_m)
               for i, axis in enumerate("xyz")]
    signals += [("roll", "rad", ang[:, 0], OSC_MIN_SWING_RAD),
                ("pitch", "rad", np.unwrap(ang[:, 1]), OSC_MIN_SWING_RAD)]
    best = None
    for name, unit, s, min_swing in signals:  # the longest run wins; ties go to the first signal
        osc = growing_oscillation(t_s, s, min_swing=min_swing, signal=name, unit=unit)
        if osc is not None and (best is None or osc.swings > best.swings):
            best = osc
    if best is not None:  # the instability is the cause; saturation, if any, its consequence
        return Failure("oscillation", share, window, best)
    if window and share >= SATURATED_SHARE:
        return Failure("saturated", share, window, None)
    return Failure("drift", share, window, None)
