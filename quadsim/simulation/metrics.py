"""Tracking metrics of a flight (docs/internals.md §2.5): MSE is the mean over the 0.01 s samples
t = 0, …, t_end - 0.01 of the squared Euclidean position error ‖p - p_des‖² [m²] (summed over
x, y, z, not averaged per axis)."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from quadsim.kernel.layout import (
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
    """The tracking metrics of one flight (module docstring: how the MSE is taken).

    Attributes
    ----------
    mse_m2 : float
        Mean ‖p - p_des‖² over the samples [m²] (NaN for a run without samples).
    mse_axis_m2 : (3,) tuple of float
        Per-axis mean squared error [m²] (they sum to mse_m2).
    rmse_m : float
        √mse [m].
    max_error_m, final_error_m : float
        ‖p - p_des‖ max over samples and at t_end [m].
    goal_distance_m : float
        ‖p(t_end) - stop‖ [m] (inf when the final position is not finite).
    iterations : int
        Iterations flown (0.05 s each by default: config.iteration_s).
    flight_time_s : float
        t_end [s].
    status : str
        'reached_goal', 'timeout' or 'diverged'.
    rotor_limit_fraction : float
        Share of samples with a rotor at a thrust limit.
    control_effort_N2s : float
        ∫ Σ_i (F_i - m·g/4)² dt [N²·s].
    n_samples : int
        The number of samples the means are taken over.

    Examples
    --------
    >>> from quadsim import Hover, Scenario, simulate
    >>> m = simulate(Scenario(trajectory=Hover(duration_s=0.5), start_m=(0.1, 0.0, 1.0))).metrics
    >>> m.status, m.iterations, m.flight_time_s, m.n_samples
    ('reached_goal', 21, 1.05, 105)
    >>> round(m.mse_m2, 6), round(m.rmse_m, 4), round(m.max_error_m, 3)
    (0.005918, 0.0769, 0.1)
    >>> sum(m.mse_axis_m2) == m.mse_m2
    True
    >>> m.to_dict()["mse_axis_m2"] == list(m.mse_axis_m2)
    True
    """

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
        ax, ay, az = (float(x) for x in (sse / n if n else np.full(3, np.nan)))
        axis = (ax, ay, az)
        mse = float(sum(axis))
        return cls(
            mse_m2=mse, mse_axis_m2=axis, rmse_m=float(np.sqrt(mse)), max_error_m=float(acc[A_MAX_ERR]),
            final_error_m=float(acc[A_FINAL_ERR]), goal_distance_m=float(goal_distance_m),
            iterations=int(acc[A_ITER]), flight_time_s=round(float(acc[A_T_END]), 9),
            status=STATUS_NAMES[int(acc[A_STATUS])],
            rotor_limit_fraction=float(acc[A_N_SAT] / n) if n else 0.0,
            control_effort_N2s=float(acc[A_EFFORT]), n_samples=n,
        )

    def to_dict(self) -> dict[str, Any]:
        """Every field, JSON-ready (mse_axis_m2 as a list)."""
        d = asdict(self)
        d["mse_axis_m2"] = list(self.mse_axis_m2)
        return d


def mse_from_series(pos_m: np.ndarray, pos_des_m: np.ndarray) -> float:
    """MSE [m²] of sampled positions pos_m (N, 3) against pos_des_m (N, 3)."""
    return float(np.mean(np.sum((np.asarray(pos_m) - np.asarray(pos_des_m)) ** 2, axis=1)))


# --- How a diverged run failed (docs/internals.md §2.4) -------------------------------------------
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
    """How a diverged run failed, from its samples before the divergence (docs/internals.md §2.4):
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


def step_metrics(t_s: npt.ArrayLike, y: npt.ArrayLike, *, y_from: float, y_to: float, t_step_s: float,
                 band: float = 0.02, tail: float = 0.05) -> dict[str, float]:
    """Metrics of a step response y (N,) at the increasing times t_s (N,) [s], the reference going
    from y_from to y_to at t_step_s; any sign of step (the response is normalised by y_to − y_from).

    Only samples at t ≥ t_step_s count; times are after t_step_s, crossings interpolated linearly.
    - rise_time_s: 10 % → 90 % of the step (first reaching of each); NaN if 90 % is never reached.
    - overshoot_pct: the peak beyond y_to in % of |y_to − y_from| (≥ 0; 0 without overshoot).
    - peak_time_s: time of that peak (the extreme in the step's direction); NaN without overshoot.
    - settling_time_s: from t_step_s to when |y − y_to| enters, for good, the band·|y_to − y_from|
      band (2 %); NaN if the last sample is outside it (not settled within the data).
    - steady_state_error: y_to − the mean of y over the last `tail` (5 %) of the samples after the
      step (at least one sample), in y's units: positive when y ends short of a rising step.
    ValueError on arrays of different lengths, fewer than 2 samples after the step, non-finite or
    non-increasing times, NaN in y, or y_to == y_from."""
    t = np.asarray(t_s, dtype=float).reshape(-1)
    yy = np.asarray(y, dtype=float).reshape(-1)
    if t.shape != yy.shape:
        raise ValueError(f"step_metrics: t_s and y differ in length ({t.size} and {yy.size})")
    if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0.0):
        raise ValueError("step_metrics: t_s must be finite and strictly increasing")
    if np.any(np.isnan(yy)):
        raise ValueError("step_metrics: y contains NaN")
    y0, y1, ts = (float(v) for v in (y_from, y_to, t_step_s))
    if not (math.isfinite(y0) and math.isfinite(y1) and math.isfinite(ts)):
        raise ValueError("step_metrics: y_from, y_to and t_step_s must be finite")
    if y1 == y0:
        raise ValueError("step_metrics: y_to equals y_from (no step)")
    if not 0.0 < band < 1.0 or not 0.0 < tail <= 1.0:
        raise ValueError("step_metrics: band must be in (0, 1) and tail in (0, 1]")
    after = t >= ts
    if after.sum() < 2:
        raise ValueError(f"step_metrics: fewer than 2 samples at or after t_step_s = {ts:g} s")
    ta, n = t[after], (yy[after] - y0) / (y1 - y0)

    def first_reach(level: float) -> float:
        hit = np.nonzero(n >= level)[0]
        if not len(hit):
            return math.nan
        k = int(hit[0])
        if k == 0:
            return float(ta[0])
        return float(ta[k - 1] + (level - n[k - 1]) / (n[k] - n[k - 1]) * (ta[k] - ta[k - 1]))

    rise = first_reach(0.9) - first_reach(0.1)
    k_peak = int(np.argmax(n))
    err = np.abs(n - 1.0)
    out = np.nonzero(err > band)[0]
    if not len(out):
        settle = float(ta[0] - ts)
    elif out[-1] == len(n) - 1:
        settle = math.nan
    else:
        k = int(out[-1])
        settle = float(ta[k] + (err[k] - band) / (err[k] - err[k + 1]) * (ta[k + 1] - ta[k]) - ts)
    m = max(1, int(math.ceil(tail * len(n))))
    return {
        "rise_time_s": float(rise),
        "overshoot_pct": float(max(0.0, 100.0 * (n[k_peak] - 1.0))),
        "peak_time_s": float(ta[k_peak] - ts) if n[k_peak] > 1.0 else math.nan,
        "settling_time_s": settle,
        "steady_state_error": float(y1 - np.mean(yy[after][-m:])),
    }


def step_response(result: Any) -> dict[str, Any] | None:  # a Result (simulate.py imports this module)
    """Step metrics (`step_metrics`) of a simulated one-axis step test (a Step trajectory with
    `step_axis`: x, y, z [m] or yaw [rad]), plus "axis" and "size"; None for any other run or a
    run too short to measure."""
    traj = result.scenario.trajectory
    axis, size = getattr(traj, "step_axis", ("", 0.0))
    if not axis:
        return None
    if axis == "yaw":
        # the laws wrap the yaw error and turn the short way: the step is wrap(size), |·| ≤ π
        y = np.unwrap(result.euler_rad[:, 2])
        y_from = traj.yaw_rad
        y_to = y_from + math.remainder(traj.yaw_to_rad - traj.yaw_rad, 2.0 * math.pi)
        if y_to == y_from:
            return None
    else:
        i = "xyz".index(axis)
        y, y_from, y_to = result.pos_m[:, i], traj.from_m[i], traj.to_m[i]
    try:
        m = step_metrics(result.t_s, y, y_from=y_from, y_to=y_to, t_step_s=traj.step_time_s)
    except ValueError:
        return None
    return {"axis": axis, "size": size, **m}


# ---------------------------------------------------------------------------------------------
# margins of a loop transfer function
# ---------------------------------------------------------------------------------------------
