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
