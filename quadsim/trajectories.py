"""Reference trajectories as flat outputs (position, velocity, acceleration, yaw, yaw rate),
vectorised over time (docs/architecture.md §1.5). Every trajectory holds its final point after its duration.

Rest-to-rest polynomials on τ = t/T ∈ [0, 1]:
    quintic s5(τ) = 10τ³ - 15τ⁴ + 6τ⁵            (velocity, acceleration zero at both ends)
    septic  s7(τ) = 35τ⁴ - 84τ⁵ + 70τ⁶ - 20τ⁷    (velocity, acceleration, jerk zero at both ends)
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from quadsim import _validate as v

# Columns of the packed reference table handed to the kernel: (N, REF_COLS); sin and cos of the
# yaw are precomputed so that the hot loop needs no trigonometry for them.
REF_POS, REF_VEL, REF_ACC, REF_YAW, REF_YAW_RATE, REF_SIN_YAW, REF_COS_YAW, REF_COLS = 0, 3, 6, 9, 10, 11, 12, 13


@dataclass(frozen=True)
class FlatOutputs:
    """Reference at N times: pos_m, vel_mps, acc_mps2 (N, 3) in W; yaw_rad, yaw_rate_radps (N,)."""

    t_s: np.ndarray
    pos_m: np.ndarray
    vel_mps: np.ndarray
    acc_mps2: np.ndarray
    yaw_rad: np.ndarray
    yaw_rate_radps: np.ndarray

    def packed(self) -> np.ndarray:
        """(N, REF_COLS) table: pos, vel, acc, yaw, yaw rate, sin yaw, cos yaw."""
        return np.column_stack([self.pos_m, self.vel_mps, self.acc_mps2, self.yaw_rad, self.yaw_rate_radps,
                                np.sin(self.yaw_rad), np.cos(self.yaw_rad)])


def _rest_to_rest(tau: np.ndarray, order: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(s, ds/dτ, d²s/dτ²) of the rest-to-rest polynomial of the given order (5 or 7), τ clipped to [0, 1]."""
    t = np.clip(tau, 0.0, 1.0)
    if order == 5:
        s = t**3 * (10.0 - 15.0 * t + 6.0 * t**2)
        ds = 30.0 * t**2 * (1.0 - t) ** 2
        dds = 60.0 * t * (1.0 - t) * (1.0 - 2.0 * t)
    else:
        s = t**4 * (35.0 - 84.0 * t + 70.0 * t**2 - 20.0 * t**3)
        ds = 140.0 * t**3 * (1.0 - t) ** 3
        dds = 420.0 * t**2 * (1.0 - t) ** 2 * (1.0 - 2.0 * t)
    outside = (tau < 0.0) | (tau > 1.0)
    return s, np.where(outside, 0.0, ds), np.where(outside, 0.0, dds)


def _clean(p: np.ndarray) -> tuple[float, float, float]:
    """A point as a float tuple, rounding away round-off (sin 2π = -2.4e-16) below 1e-12 m."""
    return tuple(float(round(c, 12)) + 0.0 for c in p)


class Trajectory:
    """Base: subclasses define name, duration_s, start_m, end_m and _position(t)."""

    name: str = ""
    yaw_rad: float = 0.0

    @functools.cached_property
    def start_m(self) -> tuple[float, float, float]:
        """Reference position at t = 0 (the default start point) [m]."""
        return _clean(self.evaluate(np.zeros(1)).pos_m[0])

    @functools.cached_property
    def end_m(self) -> tuple[float, float, float]:
        """Reference position once the trajectory holds (the default stop point) [m]."""
        return _clean(self.evaluate(np.array([self.duration_s])).pos_m[0])

    @property
    def goal_check_from_s(self) -> float:
        """Time [s] from which the goal test may end the run (the helices: 0, as the course
        simulator; a hover or step reference would otherwise end at once where start is stop)."""
        return 0.0

    @functools.cached_property
    def initial_yaw_rad(self) -> float:
        """Reference yaw at t = 0 [rad] (the LQR design yaw ψ0)."""
        return float(self.evaluate(np.zeros(1)).yaw_rad[0])

    def evaluate(self, t_s) -> FlatOutputs:
        """Flat outputs at times t_s (N,) [s] (a scalar gives N = 1)."""
        t = np.atleast_1d(np.asarray(t_s, dtype=float))
        pos, vel, acc = self._position(t)
        yaw = np.full(t.shape, self.yaw_rad)
        return FlatOutputs(t, pos, vel, acc, yaw, np.zeros(t.shape))

    def _position(self, t: np.ndarray):  # pragma: no cover - abstract
        raise NotImplementedError


def _check_yaw(obj) -> None:
    object.__setattr__(obj, "yaw_rad", v.finite("trajectory.yaw_rad", obj.yaw_rad))


@dataclass(frozen=True)
class CircleHelix(Trajectory):
    """x = r·cos θ(t), y = r·sin θ(t), z = h·s7(t/T), θ = turns·2π·s7(t/T) (docs/architecture.md §1.5)."""

    radius_m: float = 1.0
    height_m: float = 0.5
    duration_s: float = 8.0
    turns: float = 1.0
    yaw_rad: float = 0.0
    name = "circle"

    def __post_init__(self):
        object.__setattr__(self, "radius_m", v.positive("trajectory.radius_m", self.radius_m))
        object.__setattr__(self, "height_m", v.finite("trajectory.height_m", self.height_m))
        object.__setattr__(self, "duration_s", v.positive("trajectory.duration_s", self.duration_s))
        object.__setattr__(self, "turns", v.finite("trajectory.turns", self.turns))
        _check_yaw(self)

    def _position(self, t):
        T = self.duration_s
        s, ds, dds = _rest_to_rest(t / T, 7)
        ang_total = 2.0 * math.pi * self.turns
        th, dth, ddth = ang_total * s, ang_total * ds / T, ang_total * dds / T**2
        r = self.radius_m
        c, sn = np.cos(th), np.sin(th)
        pos = np.column_stack([r * c, r * sn, self.height_m * s])
        vel = np.column_stack([-r * sn * dth, r * c * dth, self.height_m * ds / T])
        acc = np.column_stack([-r * c * dth**2 - r * sn * ddth, -r * sn * dth**2 + r * c * ddth,
                               self.height_m * dds / T**2])
        return pos, vel, acc


@dataclass(frozen=True)
class DiamondHelix(Trajectory):
    """x = length·s5(t/T); (y, z) round the diamond (0,0) → (a,a) → (0,2a) → (-a,a) → (0,0) in
    four equal legs, each a rest-to-rest quintic s from 0 to a (docs/architecture.md §1.5; a = √2 by default)."""

    length_m: float = 1.0
    corner_m: float = math.sqrt(2.0)
    duration_s: float = 8.0
    yaw_rad: float = 0.0
    name = "diamond"

    def __post_init__(self):
        object.__setattr__(self, "length_m", v.finite("trajectory.length_m", self.length_m))
        object.__setattr__(self, "corner_m", v.positive("trajectory.corner_m", self.corner_m))
        object.__setattr__(self, "duration_s", v.positive("trajectory.duration_s", self.duration_s))
        _check_yaw(self)

    def _position(self, t):
        T, a = self.duration_s, self.corner_m
        sx, dsx, ddsx = _rest_to_rest(t / T, 5)
        leg_T = T / 4.0
        leg = np.clip(np.floor(t / leg_T), 0, 3).astype(int)
        tau = np.where(t >= T, 1.0, (t - leg * leg_T) / leg_T)
        s, ds, dds = _rest_to_rest(tau, 5)
        s, ds, dds = a * s, a * ds / leg_T, a * dds / leg_T**2
        # per leg: (y, z) = offset + sign·s
        y0 = np.array([0.0, a, 0.0, -a])[leg]
        z0 = np.array([0.0, a, 2 * a, a])[leg]
        ys = np.array([1.0, -1.0, -1.0, 1.0])[leg]
        zs = np.array([1.0, 1.0, -1.0, -1.0])[leg]
        L = self.length_m
        pos = np.column_stack([L * sx, y0 + ys * s, z0 + zs * s])
        vel = np.column_stack([L * dsx / T, ys * ds, zs * ds])
        acc = np.column_stack([L * ddsx / T**2, ys * dds, zs * dds])
        return pos, vel, acc


@dataclass(frozen=True)
class Hover(Trajectory):
    """Hold position_m (3,) [m]; the goal test starts after duration_s."""

    position_m: tuple[float, float, float] = (0.0, 0.0, 1.0)
    duration_s: float = 5.0
    yaw_rad: float = 0.0
    name = "hover"

    def __post_init__(self):
        object.__setattr__(self, "position_m", v.vector("trajectory.position_m", self.position_m, 3))
        object.__setattr__(self, "duration_s", v.positive("trajectory.duration_s", self.duration_s))
        _check_yaw(self)

    @property
    def goal_check_from_s(self) -> float:
        return self.duration_s

    def _position(self, t):
        pos = np.tile(np.asarray(self.position_m), (t.size, 1))
        return pos, np.zeros_like(pos), np.zeros_like(pos)


@dataclass(frozen=True)
class Step(Trajectory):
    """Reference jumps from from_m to to_m (3,) [m] at step_time_s; velocity and acceleration zero;
    the goal test starts at step_time_s."""

    from_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    to_m: tuple[float, float, float] = (1.0, 0.0, 0.5)
    step_time_s: float = 1.0
    duration_s: float = 5.0
    yaw_rad: float = 0.0
    name = "step"

    def __post_init__(self):
        object.__setattr__(self, "from_m", v.vector("trajectory.from_m", self.from_m, 3))
        object.__setattr__(self, "to_m", v.vector("trajectory.to_m", self.to_m, 3))
        object.__setattr__(self, "step_time_s", v.nonnegative("trajectory.step_time_s", self.step_time_s))
        object.__setattr__(self, "duration_s", v.positive("trajectory.duration_s", self.duration_s))
        if self.step_time_s > self.duration_s:
            raise ValueError("trajectory.step_time_s: must not exceed trajectory.duration_s")
        _check_yaw(self)

    @property
    def goal_check_from_s(self) -> float:
        return self.step_time_s

    def _position(self, t):
        after = (t >= self.step_time_s)[:, None]
        pos = np.where(after, np.asarray(self.to_m), np.asarray(self.from_m))
        return pos, np.zeros_like(pos), np.zeros_like(pos)


TRAJECTORIES: dict[str, type[Trajectory]] = {
    "circle": CircleHelix, "diamond": DiamondHelix, "hover": Hover, "step": Step,
}


def make_trajectory(name: str, **params) -> Trajectory:
    """Trajectory by name ('circle', 'diamond', 'hover', 'step') with keyword parameters."""
    try:
        cls = TRAJECTORIES[name]
    except KeyError:
        raise ValueError(f"trajectory: unknown {name!r}; choose from {', '.join(TRAJECTORIES)}") from None
    try:
        return cls(**params)
    except TypeError as exc:
        raise ValueError(f"trajectory: bad parameter for {name!r}: {exc}") from None
