"""Reference trajectories: one contract for every path (docs/internals.md §1.5).

A trajectory is a frozen dataclass of its parameters (each with a unit, a range and a label in its
field metadata: the CLI, the scenario files and the app's widgets are built from them) that gives,
vectorised over time, the flat outputs of the quadrotor up to snap: position, velocity,
acceleration, jerk and snap (N, 3) in W, and the yaw with its rate and acceleration. It holds its
final point after `duration_s`. Yaw modes: "constant" (yaw_rad) or "velocity" (the heading of the
horizontal velocity, plus yaw_rad).

Rest-to-rest polynomials on τ = t/T ∈ [0, 1]:
    quintic s5(τ) = 10τ³ - 15τ⁴ + 6τ⁵            (velocity, acceleration zero at both ends)
    septic  s7(τ) = 35τ⁴ - 84τ⁵ + 70τ⁶ - 20τ⁷    (velocity, acceleration, jerk zero at both ends)
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass

import numpy as np

from quadsim.model import _validate as v
from quadsim.model._validate import FieldError
from quadsim.model.fields import declare, declared
from quadsim.model.registry import Registry

YAW_MODES = ("constant", "velocity")
_MOVING_MPS = 0.05  # below this horizontal speed the "velocity" yaw holds the last moving heading


def param(default, *, unit: str, lo: float | None = None, hi: float | None = None, label: str = "",
          kind: str = "float", check: str = "finite"):
    """A trajectory parameter: default, unit, the widget's range [lo, hi] (a soft range: values
    beyond it are valid where the validation allows), label. kind: float, vec3, points, choice
    (yaw_mode), optional (a float or None). check: what a float must be (finite, positive,
    nonnegative); `Trajectory._check_params` applies it, naming trajectory.<field>."""
    return declare(default, unit=unit, lo=lo, hi=hi, label=label, kind=kind, check=check)


def parameters(cls_or_obj) -> list[dataclasses.Field]:
    """The trajectory's parameter fields (those declared with `param`), in order."""
    return declared(cls_or_obj)


@dataclass(frozen=True)
class FlatOutputs:
    """Reference at N times t_s (N,) [s]: pos_m, vel_mps, acc_mps2, jerk_mps3, snap_mps4 (N, 3) in W;
    yaw_rad, yaw_rate_radps, yaw_acc_radps2 (N,)."""

    t_s: np.ndarray
    pos_m: np.ndarray
    vel_mps: np.ndarray
    acc_mps2: np.ndarray
    jerk_mps3: np.ndarray
    snap_mps4: np.ndarray
    yaw_rad: np.ndarray
    yaw_rate_radps: np.ndarray
    yaw_acc_radps2: np.ndarray

    def packed(self) -> np.ndarray:
        """(N, REF_COLS) table: pos, vel, acc, jerk, snap, yaw, yaw rate, yaw acceleration, sin yaw, cos yaw."""
        return np.column_stack([self.pos_m, self.vel_mps, self.acc_mps2, self.jerk_mps3, self.snap_mps4,
                                self.yaw_rad, self.yaw_rate_radps, self.yaw_acc_radps2,
                                np.sin(self.yaw_rad), np.cos(self.yaw_rad)])


def _rest_to_rest(tau: np.ndarray, order: int):
    """(s, ds/dτ, …, d⁴s/dτ⁴) of the rest-to-rest polynomial of the given order (5 or 7), τ clipped
    to [0, 1]; the derivatives are 0 outside."""
    t = np.clip(tau, 0.0, 1.0)
    if order == 5:
        s = t**3 * (10.0 - 15.0 * t + 6.0 * t**2)
        ds = 30.0 * t**2 * (1.0 - t) ** 2
        dds = 60.0 * t * (1.0 - t) * (1.0 - 2.0 * t)
        d3 = 60.0 - 360.0 * t + 360.0 * t**2
        d4 = -360.0 + 720.0 * t
    else:
        s = t**4 * (35.0 - 84.0 * t + 70.0 * t**2 - 20.0 * t**3)
        ds = 140.0 * t**3 * (1.0 - t) ** 3
        dds = 420.0 * t**2 * (1.0 - t) ** 2 * (1.0 - 2.0 * t)
        d3 = 840.0 * t * (1.0 - t) * (1.0 - 5.0 * t + 5.0 * t**2)
        d4 = 840.0 * (1.0 - 12.0 * t + 30.0 * t**2 - 20.0 * t**3)
    outside = (tau < 0.0) | (tau > 1.0)
    return (s, np.where(outside, 0.0, ds), np.where(outside, 0.0, dds), np.where(outside, 0.0, d3),
            np.where(outside, 0.0, d4))


def _rotating(th):
    """Derivatives 1…4 of e^{iθ(t)} divided by e^{iθ}, as complex arrays, from th = (θ, θ', …, θ'''')."""
    _, d1, d2, d3, d4 = th
    j = 1j
    return (j * d1, j * d2 - d1**2, j * d3 - 3.0 * d1 * d2 - j * d1**3,
            j * d4 - 3.0 * d2**2 - 4.0 * d1 * d3 - 6.0 * j * d1**2 * d2 + d1**4)


def _clean(p: np.ndarray) -> tuple[float, float, float]:
    """A point as a float tuple, rounding away round-off (sin 2π = -2.4e-16) below 1e-12 m."""
    x, y, z = (float(round(c, 12)) + 0.0 for c in p)
    return x, y, z


class Trajectory:
    """Base: subclasses are frozen dataclasses with name, duration_s, yaw_rad, yaw_mode and
    _flat(t) -> (pos, vel, acc, jerk, snap), each (N, 3)."""

    name: str = ""
    title: str = ""
    yaw_rad: float = 0.0
    yaw_mode: str = "constant"
    in_app = True  # the app offers it in its trajectory dropdown (with an editor of its parameters)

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
        """Flat outputs at times t_s (N,) [s] (a scalar gives N = 1).

        Parameters
        ----------
        t_s : float or (N,) array_like
            Times [s]; beyond the duration the reference holds its end.

        Returns
        -------
        FlatOutputs
            pos_m, vel_mps, acc_mps2, jerk_mps3, snap_mps4 (N, 3) in W; yaw_rad, yaw_rate_radps,
            yaw_acc_radps2 (N,).

        Examples
        --------
        >>> from quadsim.model.trajectories import CircleHelix
        >>> out = CircleHelix().evaluate([0.0, 4.0])
        >>> out.pos_m.shape, [round(float(x), 4) for x in out.pos_m[1]]
        ((2, 3), [-1.0, 0.0, 0.25])
        """
        t = np.atleast_1d(np.asarray(t_s, dtype=float))
        pos, vel, acc, jerk, snap = self._flat(t)
        if self.yaw_mode == "velocity":
            yaw, rate, yacc = self._heading(t, vel, acc, jerk)
        else:
            yaw, rate, yacc = np.full(t.shape, self.yaw_rad), np.zeros(t.shape), np.zeros(t.shape)
        return FlatOutputs(t, pos, vel, acc, jerk, snap, yaw, rate, yacc)

    @functools.cached_property
    def _moving_headings(self) -> tuple[np.ndarray, np.ndarray]:
        """(times [s], headings [rad]) of the instants of a 10 001-point grid over the duration
        where the horizontal speed exceeds _MOVING_MPS (empty for a path that never moves sideways)."""
        t = np.linspace(0.0, self.duration_s, 10001)
        vel = self._flat(t)[1]
        moving = np.hypot(vel[:, 0], vel[:, 1]) > _MOVING_MPS
        return t[moving], np.arctan2(vel[moving, 1], vel[moving, 0])

    def _heading(self, t, vel, acc, jerk):
        """Yaw along the horizontal velocity, ψ = atan2(ẏ, ẋ) + yaw_rad, with ψ̇ = (ẋÿ − ẏẍ)/D and
        ψ̈ = ((ẋy⃛ − ẏx⃛)·D − (ẋÿ − ẏẍ)·Ḋ)/D², D = ẋ² + ẏ². Below a horizontal speed of
        _MOVING_MPS the heading of the last moving instant before t is held (before any motion: the
        first one's; rates 0): a hover, a vertical climb or a turn-around does not spin the vehicle."""
        vx, vy, ax, ay, jx, jy = vel[:, 0], vel[:, 1], acc[:, 0], acc[:, 1], jerk[:, 0], jerk[:, 1]
        d = vx * vx + vy * vy
        moving = np.sqrt(d) > _MOVING_MPS
        ds = np.where(moving, d, 1.0)
        num = vx * ay - vy * ax
        rate = np.where(moving, num / ds, 0.0)
        yacc = np.where(moving, ((vx * jy - vy * jx) * ds - num * 2.0 * (vx * ax + vy * ay)) / ds**2, 0.0)
        tm, hm = self._moving_headings
        if len(tm):
            held = hm[np.clip(np.searchsorted(tm, t, side="right") - 1, 0, len(tm) - 1)]
        else:
            held = np.zeros(t.shape)
        yaw = np.where(moving, np.arctan2(vy, vx), held) + self.yaw_rad
        return np.arctan2(np.sin(yaw), np.cos(yaw)), rate, yacc

    def _flat(self, t: np.ndarray):  # pragma: no cover - abstract
        raise NotImplementedError

    def _check_params(self, skip: tuple = ()) -> None:
        """Check and normalise every parameter field (but `skip`) by its metadata: floats by their
        `check`, vec3 as 3 finite numbers, optional floats when given, the yaw mode; the first bad
        one raises ValueError naming trajectory.<field>."""
        checks = {"finite": v.finite, "positive": v.positive, "nonnegative": v.nonnegative}
        for f in parameters(self):
            name, kind, val = f.name, f.metadata["kind"], getattr(self, f.name)
            where = f"trajectory.{name}"
            if name in skip or kind == "points" or (kind == "optional" and val is None):
                continue
            if kind == "vec3":
                val = v.vector(where, val, 3)
            elif kind == "choice":
                if val not in YAW_MODES:
                    raise FieldError(where, f"{val!r} is not one of {', '.join(YAW_MODES)}")
            else:
                val = checks[f.metadata["check"]](where, val)
            object.__setattr__(self, name, val)


# Every trajectory by its name, in registration order (the CLI's choices, the app's dropdown, the
# files' "name"); a new one registers with `@TRAJECTORIES.named()` beside its class.
TRAJECTORIES: Registry[type[Trajectory]] = Registry("trajectory")


@TRAJECTORIES.named()
@dataclass(frozen=True)
class CircleHelix(Trajectory):
    """A circular helix, rest to rest (registered as 'circle').

    x = r·cos θ(t), y = r·sin θ(t), z = h·s7(t/T), θ = turns·2π·s7(t/T) (docs/internals.md §1.5).

    Attributes
    ----------
    radius_m : float, default 1.0
        r, the circle's radius [m] (> 0).
    height_m : float, default 0.5
        h, the climb over the whole helix [m].
    duration_s : float, default 8.0
        T [s] (> 0).
    turns : float, default 1.0
        Turns round the circle.
    yaw_rad : float, default 0.0
        Constant yaw [rad] (with yaw_mode 'velocity': the offset from the heading).
    yaw_mode : {'constant', 'velocity'}, default 'constant'
        Hold yaw_rad, or yaw along the horizontal velocity (`Trajectory.evaluate`).

    Raises
    ------
    ValueError
        A `FieldError` naming trajectory.<field> for a refused parameter.

    Examples
    --------
    >>> from quadsim.model.trajectories import CircleHelix
    >>> CircleHelix().start_m, CircleHelix(radius_m=1.5).end_m
    ((1.0, 0.0, 0.0), (1.5, 0.0, 0.5))
    >>> CircleHelix(radius_m=-1)
    Traceback (most recent call last):
    ...
    quadsim.model._validate.FieldError: trajectory.radius_m: must be > 0, got -1.0
    """

    radius_m: float = param(1.0, unit="m", lo=0.1, hi=3.0, label="radius", check="positive")
    height_m: float = param(0.5, unit="m", lo=-2.0, hi=3.0, label="climb")
    duration_s: float = param(8.0, unit="s", lo=2.0, hi=30.0, label="duration", check="positive")
    turns: float = param(1.0, unit="", lo=0.25, hi=4.0, label="turns")
    yaw_rad: float = param(0.0, unit="rad", lo=-math.pi, hi=math.pi, label="yaw")
    yaw_mode: str = param("constant", unit="", label="yaw mode", kind="choice")
    name = "circle"
    title = "circular helix"

    def __post_init__(self):
        self._check_params()

    def _flat(self, t):
        T = self.duration_s
        s, ds, dds, d3, d4 = _rest_to_rest(t / T, 7)
        ang_total = 2.0 * math.pi * self.turns
        th, dth, ddth = ang_total * s, ang_total * ds / T, ang_total * dds / T**2
        r = self.radius_m
        c, sn = np.cos(th), np.sin(th)
        pos = np.column_stack([r * c, r * sn, self.height_m * s])
        vel = np.column_stack([-r * sn * dth, r * c * dth, self.height_m * ds / T])
        acc = np.column_stack([-r * c * dth**2 - r * sn * ddth, -r * sn * dth**2 + r * c * ddth,
                               self.height_m * dds / T**2])
        _, _, j3, j4 = _rotating((th, dth, ddth, ang_total * d3 / T**3, ang_total * d4 / T**4))
        e = r * np.exp(1j * th)
        jerk = np.column_stack([(j3 * e).real, (j3 * e).imag, self.height_m * d3 / T**3])
        snap = np.column_stack([(j4 * e).real, (j4 * e).imag, self.height_m * d4 / T**4])
        return pos, vel, acc, jerk, snap


@TRAJECTORIES.named()
@dataclass(frozen=True)
class DiamondHelix(Trajectory):
    """The report's diamond helix (registered as 'diamond').

    x = length·s5(t/T); (y, z) round the diamond (0,0) → (a,a) → (0,2a) → (-a,a) → (0,0) in
    four equal legs, each a rest-to-rest quintic s from 0 to a (docs/internals.md §1.5; a = √2
    by default). The quintic's jerk does not vanish at the corners: the jerk jumps there.

    Attributes
    ----------
    length_m : float, default 1.0
        The advance along x over the whole path [m].
    corner_m : float, default √2
        a, the diamond's half-diagonal [m] (> 0).
    duration_s : float, default 8.0
        T [s] (> 0), four equal legs.
    yaw_rad : float, default 0.0
        Constant yaw [rad] (with yaw_mode 'velocity': the offset from the heading).
    yaw_mode : {'constant', 'velocity'}, default 'constant'
        Hold yaw_rad, or yaw along the horizontal velocity (`Trajectory.evaluate`).

    Raises
    ------
    ValueError
        A `FieldError` naming trajectory.<field> for a refused parameter.

    Examples
    --------
    >>> from quadsim.model.trajectories import DiamondHelix
    >>> DiamondHelix().start_m, DiamondHelix().end_m
    ((0.0, 0.0, 0.0), (1.0, 0.0, 0.0))
    """

    length_m: float = param(1.0, unit="m", lo=-3.0, hi=3.0, label="length")
    corner_m: float = param(math.sqrt(2.0), unit="m", lo=0.2, hi=3.0, label="corner", check="positive")
    duration_s: float = param(8.0, unit="s", lo=2.0, hi=30.0, label="duration", check="positive")
    yaw_rad: float = param(0.0, unit="rad", lo=-math.pi, hi=math.pi, label="yaw")
    yaw_mode: str = param("constant", unit="", label="yaw mode", kind="choice")
    name = "diamond"
    title = "diamond helix"

    def __post_init__(self):
        self._check_params()

    def _flat(self, t):
        T, a = self.duration_s, self.corner_m
        sx, dsx, ddsx, d3x, d4x = _rest_to_rest(t / T, 5)
        leg_T = T / 4.0
        leg = np.clip(np.floor(t / leg_T), 0, 3).astype(int)
        tau = np.where(t >= T, 1.0, (t - leg * leg_T) / leg_T)
        s, ds, dds, d3, d4 = _rest_to_rest(tau, 5)
        after = t >= T  # the legs' jerk and snap are 0 once the diamond holds
        d3, d4 = np.where(after, 0.0, d3), np.where(after, 0.0, d4)
        s, ds, dds, d3, d4 = a * s, a * ds / leg_T, a * dds / leg_T**2, a * d3 / leg_T**3, a * d4 / leg_T**4
        # per leg: (y, z) = offset + sign·s
        y0 = np.array([0.0, a, 0.0, -a])[leg]
        z0 = np.array([0.0, a, 2 * a, a])[leg]
        ys = np.array([1.0, -1.0, -1.0, 1.0])[leg]
        zs = np.array([1.0, 1.0, -1.0, -1.0])[leg]
        L = self.length_m
        pos = np.column_stack([L * sx, y0 + ys * s, z0 + zs * s])
        vel = np.column_stack([L * dsx / T, ys * ds, zs * ds])
        acc = np.column_stack([L * ddsx / T**2, ys * dds, zs * dds])
        jerk = np.column_stack([L * d3x / T**3, ys * d3, zs * d3])
        snap = np.column_stack([L * d4x / T**4, ys * d4, zs * d4])
        return pos, vel, acc, jerk, snap


@TRAJECTORIES.named()
@dataclass(frozen=True)
class FigureEight(Trajectory):
    """A figure-8 at constant height (registered as 'figure8').

    A lemniscate of Gerono: x = a·sin θ, y = (a/2)·sin 2θ, z = height_m, with
    θ = 2π·laps·s7(t/T), T = laps·period_s: rest to rest, one lap per period_s on average; size_m = a
    is the half-width (the figure is 2a long and a wide). It ends where it starts: the goal test
    starts at T.

    Attributes
    ----------
    size_m : float, default 1.0
        a, the half-width [m] (> 0).
    height_m : float, default 1.0
        The constant height z [m].
    period_s : float, default 6.0
        The average time of one lap [s] (> 0).
    laps : float, default 1.0
        Laps flown (> 0); the duration is laps·period_s.
    yaw_rad : float, default 0.0
        Constant yaw [rad] (with yaw_mode 'velocity': the offset from the heading).
    yaw_mode : {'constant', 'velocity'}, default 'constant'
        Hold yaw_rad, or yaw along the horizontal velocity (`Trajectory.evaluate`).

    Raises
    ------
    ValueError
        A `FieldError` naming trajectory.<field> for a refused parameter.

    Examples
    --------
    >>> from quadsim.model.trajectories import FigureEight
    >>> f = FigureEight(laps=2)
    >>> f.duration_s, f.end_m
    (12.0, (0.0, 0.0, 1.0))
    """

    size_m: float = param(1.0, unit="m", lo=0.2, hi=3.0, label="half-width", check="positive")
    height_m: float = param(1.0, unit="m", lo=0.0, hi=3.0, label="height")
    period_s: float = param(6.0, unit="s", lo=2.0, hi=20.0, label="lap time", check="positive")
    laps: float = param(1.0, unit="", lo=0.5, hi=5.0, label="laps", check="positive")
    yaw_rad: float = param(0.0, unit="rad", lo=-math.pi, hi=math.pi, label="yaw")
    yaw_mode: str = param("constant", unit="", label="yaw mode", kind="choice")
    name = "figure8"
    title = "figure-8"

    def __post_init__(self):
        self._check_params()

    @property
    def duration_s(self) -> float:
        return self.laps * self.period_s

    @property
    def goal_check_from_s(self) -> float:
        return self.duration_s  # it ends where it starts

    def _flat(self, t):
        T = self.duration_s
        s = _rest_to_rest(t / T, 7)
        ang = 2.0 * math.pi * self.laps
        th = tuple(ang * s[k] / T**k for k in range(5))
        a = self.size_m
        out_x, out_y = [a * np.sin(th[0])], [0.5 * a * np.sin(2.0 * th[0])]
        e1, e2 = np.exp(1j * th[0]), np.exp(2j * th[0])
        for d1, d2 in zip(_rotating(th), _rotating(tuple(2.0 * x for x in th)), strict=True):
            out_x.append(a * (d1 * e1).imag)
            out_y.append(0.5 * a * (d2 * e2).imag)
        z = [np.full(t.shape, self.height_m)] + [np.zeros(t.shape)] * 4
        return tuple(np.column_stack([out_x[k], out_y[k], z[k]]) for k in range(5))


@TRAJECTORIES.named()
@dataclass(frozen=True)
class MinimumSnap(Trajectory):
    """Minimum-snap path through waypoints (registered as 'minsnap').

    7th-order polynomial pieces, continuous to snap, passing waypoint i at its knot time
    (quadsim.model.minsnap). Segment times are allocated by distance from a total duration_s, or
    from an average speed_mps when that is given (it then overrides duration_s). The ends have the
    given velocities [m/s] (rest to rest by default) with zero acceleration and jerk.

    Attributes
    ----------
    waypoints : (k, 3) points
        The points passed, in order [m].
    duration_s : float, default 8.0
        Total duration [s] (> 0); replaced by the allocated total when speed_mps is given.
    speed_mps : float or None, default None
        Average speed [m/s] (> 0) that sets the duration instead (None: use duration_s).
    start_velocity_mps, end_velocity_mps : (3,) float, default (0.0, 0.0, 0.0)
        Velocities at the ends [m/s].
    yaw_rad : float, default 0.0
        Constant yaw [rad] (with yaw_mode 'velocity': the offset from the heading).
    yaw_mode : {'constant', 'velocity'}, default 'constant'
        Hold yaw_rad, or yaw along the horizontal velocity (`Trajectory.evaluate`).

    Raises
    ------
    ValueError
        A `FieldError` naming trajectory.<field> for a refused parameter or waypoint list.

    Examples
    --------
    >>> from quadsim.model.trajectories import MinimumSnap
    >>> m = MinimumSnap()
    >>> [round(float(t), 3) for t in m.knot_times_s], m.end_m
    ([0.0, 2.667, 5.333, 8.0], (-1.0, 0.5, 0.5))
    >>> round(MinimumSnap(speed_mps=0.5).duration_s, 3)
    7.348
    """

    waypoints: tuple = param(((0.0, 0.0, 0.0), (1.0, 0.5, 0.5), (0.0, 1.0, 1.0), (-1.0, 0.5, 0.5)), unit="m",
                             label="waypoints", kind="points")
    duration_s: float = param(8.0, unit="s", lo=1.0, hi=60.0, label="duration", check="positive")
    speed_mps: float | None = param(None, unit="m/s", lo=0.1, hi=3.0, label="average speed", kind="optional",
                                    check="positive")
    start_velocity_mps: tuple = param((0.0, 0.0, 0.0), unit="m/s", label="start velocity", kind="vec3")
    end_velocity_mps: tuple = param((0.0, 0.0, 0.0), unit="m/s", label="end velocity", kind="vec3")
    yaw_rad: float = param(0.0, unit="rad", lo=-math.pi, hi=math.pi, label="yaw")
    yaw_mode: str = param("constant", unit="", label="yaw mode", kind="choice")
    name = "minsnap"
    title = "minimum-snap"

    def __post_init__(self):
        from quadsim.model import minsnap

        pts = minsnap.check_waypoints(self.waypoints)
        object.__setattr__(self, "waypoints", tuple(tuple(float(c) for c in p) for p in pts))
        if self.speed_mps is None:
            self._check_params()
            times = minsnap.allocate_times(pts, duration_s=self.duration_s)
        else:  # the average speed sets the duration
            self._check_params(skip=("duration_s",))
            times = minsnap.allocate_times(pts, speed_mps=self.speed_mps)
            object.__setattr__(self, "duration_s", float(np.sum(times)))
        coeffs = minsnap.solve(pts, times, v_start=self.start_velocity_mps, v_end=self.end_velocity_mps)
        object.__setattr__(self, "_pieces", (coeffs, times))

    @property
    def goal_check_from_s(self) -> float:
        return self.duration_s  # a path through waypoints may pass its end point on the way

    @property
    def knot_times_s(self) -> np.ndarray:
        """(k,) the time [s] at which the path passes each waypoint."""
        return np.concatenate([[0.0], np.cumsum(self._pieces[1])])

    def _flat(self, t):
        from quadsim.model import minsnap

        coeffs, times = self._pieces
        d = minsnap.evaluate(coeffs, times, t, order=4)
        return d[0], d[1], d[2], d[3], d[4]


@TRAJECTORIES.named()
@dataclass(frozen=True)
class Hover(Trajectory):
    """Hold a point (registered as 'hover'); the goal test starts after duration_s.

    Attributes
    ----------
    position_m : (3,) float, default (0.0, 0.0, 1.0)
        The point held [m] in W.
    duration_s : float, default 5.0
        When the goal test starts [s] (> 0).
    yaw_rad : float, default 0.0
        Constant yaw [rad].

    Raises
    ------
    ValueError
        A `FieldError` naming trajectory.<field> for a refused parameter.

    Examples
    --------
    >>> from quadsim.model.trajectories import Hover
    >>> Hover().end_m, Hover().goal_check_from_s
    ((0.0, 0.0, 1.0), 5.0)
    """

    position_m: tuple = param((0.0, 0.0, 1.0), unit="m", label="position", kind="vec3")
    duration_s: float = param(5.0, unit="s", lo=1.0, hi=30.0, label="duration", check="positive")
    yaw_rad: float = param(0.0, unit="rad", lo=-math.pi, hi=math.pi, label="yaw")
    yaw_mode = "constant"
    name = "hover"
    title = "hover"

    def __post_init__(self):
        self._check_params()

    @property
    def goal_check_from_s(self) -> float:
        return self.duration_s

    def _flat(self, t):
        pos = np.tile(np.asarray(self.position_m), (t.size, 1))
        z = np.zeros_like(pos)
        return pos, z, z, z, z


@TRAJECTORIES.named()
@dataclass(frozen=True)
class Step(Trajectory):
    """A step reference (registered as 'step'); `along` builds a one-axis step test.

    Reference jumps from from_m to to_m (3,) [m] at step_time_s, and the yaw from yaw_rad to
    yaw_to_rad (None: no yaw step); velocity and higher derivatives zero. The goal test starts at
    duration_s: a step test records the whole response (rise, overshoot, settling), then ends once
    the vehicle is at rest on the goal.

    Attributes
    ----------
    from_m : (3,) float, default (0.0, 0.0, 0.0)
        The reference before the step [m] in W.
    to_m : (3,) float, default (1.0, 0.0, 0.5)
        The reference from the step on [m] in W.
    step_time_s : float, default 1.0
        When the reference jumps [s] (≥ 0, at most duration_s).
    duration_s : float, default 5.0
        When the goal test starts [s] (> 0).
    yaw_rad : float, default 0.0
        The yaw before the step [rad].
    yaw_to_rad : float or None, default None
        The yaw from the step on [rad] (None: no yaw step).

    Raises
    ------
    ValueError
        A `FieldError` naming trajectory.<field> for a refused parameter, or a step_time_s
        beyond duration_s.

    Examples
    --------
    >>> from quadsim.model.trajectories import Step
    >>> Step().evaluate([0.5, 1.0]).pos_m.tolist()
    [[0.0, 0.0, 0.0], [1.0, 0.0, 0.5]]
    >>> Step.along("z", 0.5).step_axis, Step().step_axis
    (('z', 0.5), ('', 0.0))
    >>> Step(step_time_s=6)
    Traceback (most recent call last):
    ...
    quadsim.model._validate.FieldError: trajectory.step_time_s: must not exceed trajectory.duration_s
    """

    from_m: tuple = param((0.0, 0.0, 0.0), unit="m", label="from", kind="vec3")
    to_m: tuple = param((1.0, 0.0, 0.5), unit="m", label="to", kind="vec3")
    step_time_s: float = param(1.0, unit="s", lo=0.0, hi=5.0, label="step at", check="nonnegative")
    duration_s: float = param(5.0, unit="s", lo=1.0, hi=30.0, label="duration", check="positive")
    yaw_rad: float = param(0.0, unit="rad", lo=-math.pi, hi=math.pi, label="yaw")
    yaw_to_rad: float | None = param(None, unit="rad", lo=-math.pi, hi=math.pi, label="yaw after", kind="optional")
    yaw_mode = "constant"
    name = "step"
    title = "step"

    def __post_init__(self):
        self._check_params()
        if self.step_time_s > self.duration_s:
            raise FieldError("trajectory.step_time_s", "must not exceed {0}", related=("trajectory.duration_s",))

    @classmethod
    def along(cls, axis: str, size: float, *, at=(0.0, 0.0, 1.0), step_time_s: float = 1.0,
              duration_s: float = 5.0) -> Step:
        """A step test on one axis: 'x', 'y', 'z' (size [m]) or 'yaw' (size [rad]) from a hover
        at `at` [m] (yaw 0)."""
        at = v.vector("trajectory.at", at, 3)
        size = v.finite("trajectory.size", size)
        if axis == "yaw":
            return cls(from_m=at, to_m=at, step_time_s=step_time_s, duration_s=duration_s, yaw_to_rad=size)
        if axis not in ("x", "y", "z"):
            raise FieldError("trajectory.axis", f"{axis!r} is not one of x, y, z, yaw")
        to = list(at)
        to["xyz".index(axis)] += size
        return cls(from_m=at, to_m=tuple(to), step_time_s=step_time_s, duration_s=duration_s)

    @property
    def step_axis(self) -> tuple[str, float]:
        """(axis, size) of a one-axis step ('x', 'y', 'z' [m] or 'yaw' [rad]); ('', 0) otherwise."""
        d = np.subtract(self.to_m, self.from_m)
        dyaw = 0.0 if self.yaw_to_rad is None else self.yaw_to_rad - self.yaw_rad
        moved = [("xyz"[i], float(d[i])) for i in range(3) if d[i] != 0.0] + ([("yaw", dyaw)] if dyaw else [])
        return moved[0] if len(moved) == 1 else ("", 0.0)

    @property
    def goal_check_from_s(self) -> float:
        return self.duration_s

    def evaluate(self, t_s) -> FlatOutputs:
        out = super().evaluate(t_s)
        if self.yaw_to_rad is None:
            return out
        yaw = np.where(out.t_s >= self.step_time_s, self.yaw_to_rad, self.yaw_rad)
        return dataclasses.replace(out, yaw_rad=yaw)

    def _flat(self, t):
        after = (t >= self.step_time_s)[:, None]
        pos = np.where(after, np.asarray(self.to_m), np.asarray(self.from_m))
        z = np.zeros_like(pos)
        return pos, z, z, z, z




def make_trajectory(name: str, **params) -> Trajectory:
    """Trajectory by name (TRAJECTORIES: circle, diamond, figure8, minsnap, hover, step) with keyword parameters.

    Parameters
    ----------
    name : str
        A registered trajectory: circle, diamond, figure8, minsnap, hover, step.
    **params
        The trajectory class's parameters (its fields), e.g. radius_m=1.5.

    Returns
    -------
    Trajectory
        The trajectory.

    Raises
    ------
    ValueError
        For an unknown name (listing the choices); a `FieldError` naming trajectory for an
        unknown parameter, or trajectory.<field> for a refused value.

    Examples
    --------
    >>> from quadsim.model.trajectories import make_trajectory
    >>> make_trajectory("circle", radius_m=1.5).end_m
    (1.5, 0.0, 0.5)
    >>> make_trajectory("spiral")
    Traceback (most recent call last):
    ...
    quadsim.model._validate.FieldError: trajectory: unknown 'spiral'; choose from circle, diamond, ...
    """
    cls = TRAJECTORIES.entry(name)
    try:
        return cls(**params)
    except TypeError as exc:
        raise FieldError("trajectory", f"bad parameter for {name!r}: {exc}") from None
