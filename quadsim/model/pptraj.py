"""Trajectories as the Crazyflie firmware's high-level commander flies them: piecewise polynomials
(the firmware's `pptraj.c`; crazyswarm2's `uploadTrajectory` reads them from a CSV, see
`quadsim.files.pptraj`).

A piece is a duration T and, for each of x, y, z [m] and yaw [rad], the 8 coefficients of a 7th-order
polynomial in the time since the piece started, p(t) = Σₖ cₖ tᵏ, 0 ≤ t ≤ T. `PiecewisePolynomial`
evaluates them as pptraj.c's `piecewise_eval` does (in float64; the firmware in float32): the piece
whose span holds t (a knot belongs to the piece before it), the derivatives of the polynomial, and
after the end the last piece's end point with zero derivatives.

`pieces_of(trajectory)` turns any trajectory into pieces: a minimum-snap path exactly (its
normalised-time coefficients rescaled, cₖ = aₖ/Tᵏ), any other by 7th-order Hermite interpolation of
its flat outputs (position, velocity, acceleration and jerk matched at both ends of each piece),
whose error falls as the 8th power of the piece's length (a 10 s figure-8 of half-width 1 m: 7e-9 m
with 0.25 s pieces, 1e-11 m with the default 0.1 s). A Crazyflie holds 4096 bytes of trajectory
(crtp_commander_high_level.c's TRAJECTORY_MEMORY_SIZE), 31 uncompressed pieces of 132 bytes:
`CRAZYFLIE_PIECES`.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from quadsim.model import _validate as v
from quadsim.model._validate import FieldError
from quadsim.model.trajectories import TRAJECTORIES, MinimumSnap, Trajectory, param

N_COEFF = 8  # a 7th-order polynomial
CRAZYFLIE_PIECES = 4096 // (4 * (1 + 4 * N_COEFF))  # the pieces (float32 each) a Crazyflie's trajectory memory holds
ROW = 1 + 4 * N_COEFF  # duration, then x, y, z, yaw coefficients
_HOLD = ((2.0, 0.0, *(0.0,) * 7, 0.0, *(0.0,) * 7, 1.0, *(0.0,) * 7, 0.0, *(0.0,) * 7),)  # 2 s at (0, 0, 1)


@TRAJECTORIES.named()
@dataclass(frozen=True)
class PiecewisePolynomial(Trajectory):
    """Pieces of 7th-order polynomials in time, as the Crazyflie firmware's pptraj.c evaluates them
    (registered as 'pptraj').

    Attributes
    ----------
    pieces : (n, 33) rows
        Each row: the piece's duration [s] (> 0), then the coefficients c₀..c₇ of x, y, z [m, m/s, …]
        and yaw [rad, rad/s, …] in the time since the piece's start (crazyswarm2's CSV columns).
        Default: one piece holding (0, 0, 1) for 2 s.

    Raises
    ------
    ValueError
        A `FieldError` naming trajectory.pieces[i] for a row that is not 33 finite numbers with a
        positive duration.

    Examples
    --------
    >>> from quadsim.model.pptraj import PiecewisePolynomial, pieces_of
    >>> from quadsim.model.trajectories import FigureEight
    >>> p = PiecewisePolynomial(pieces=pieces_of(FigureEight(period_s=10.0)))
    >>> len(p.pieces), p.duration_s
    (100, 10.0)
    """

    pieces: tuple = param(_HOLD, unit="s, m, rad", label="pieces", kind="points")
    name = "pptraj"
    title = "piecewise polynomial (firmware)"
    in_app = False  # no editor for pieces: loaded from a file (quadsim.files.pptraj)

    def __post_init__(self):
        rows = []
        if not isinstance(self.pieces, tuple | list) or not len(self.pieces):
            raise FieldError("trajectory.pieces", "expected rows of 33 numbers (duration and 4 × 8 coefficients)")
        for i, row in enumerate(self.pieces):
            r = v.vector(f"trajectory.pieces[{i}]", row, ROW)
            if not r[0] > 0.0:
                raise FieldError(f"trajectory.pieces[{i}]", f"the duration must be > 0 s, got {r[0]!r}")
            rows.append(r)
        object.__setattr__(self, "pieces", tuple(rows))

    @functools.cached_property
    def _arr(self) -> np.ndarray:
        """The pieces as one (n, 33) array."""
        return np.array(self.pieces)

    @functools.cached_property
    def _knots(self) -> np.ndarray:
        """(n + 1,) the pieces' start times and the end [s]."""
        return np.concatenate([[0.0], np.cumsum(self._arr[:, 0])])

    @property
    def duration_s(self) -> float:
        """The pieces' total duration [s]."""
        return float(self._knots[-1])

    @property
    def goal_check_from_s(self) -> float:
        return self.duration_s  # a path may pass its end point on the way

    def _derivs(self, t: np.ndarray, order: int) -> np.ndarray:
        """(order + 1, N, 4): x, y, z, yaw and their time derivatives at t, as piecewise_eval."""
        arr, knots = self._arr, self._knots
        n = len(arr)
        # the piece whose span holds t, a knot belonging to the piece before it (pptraj.c: t <= duration)
        seg = np.clip(np.searchsorted(knots, t, side="left") - 1, 0, n - 1)
        tau = np.clip(t - knots[seg], 0.0, arr[seg, 0])
        coef = arr[seg, 1:].reshape(len(t), 4, N_COEFF)
        out = np.empty((order + 1, len(t), 4))
        for r in range(order + 1):
            acc = np.zeros((len(t), 4))
            for k in range(N_COEFF - 1, r - 1, -1):  # Horner on the r-th derivative
                acc = acc * tau[:, None] + math.perm(k, r) * coef[:, :, k]
            out[r] = acc
        after = t > knots[-1]
        out[1:, after] = 0.0  # the end: the last point held, at rest
        return out

    def _flat(self, t):
        d = self._derivs(np.asarray(t, dtype=float), 4)
        return d[0, :, :3], d[1, :, :3], d[2, :, :3], d[3, :, :3], d[4, :, :3]

    def evaluate(self, t_s):
        """Flat outputs at times t_s [s] (`Trajectory.evaluate`), the yaw from its own polynomial."""
        from quadsim.model.trajectories import FlatOutputs

        t = np.atleast_1d(np.asarray(t_s, dtype=float))
        d = self._derivs(t, 4)
        yaw = np.arctan2(np.sin(d[0, :, 3]), np.cos(d[0, :, 3]))
        return FlatOutputs(t, d[0, :, :3], d[1, :, :3], d[2, :, :3], d[3, :, :3], d[4, :, :3], yaw, d[1, :, 3],
                           d[2, :, 3])


def _hermite(h: float, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The 8 coefficients (in t, 0 ≤ t ≤ h) of the 7th-order polynomial with the values and first
    three derivatives a (4,) at 0 and b (4,) at h."""
    m = np.zeros((8, 8))
    rhs = np.concatenate([a, b])
    for r in range(4):
        m[r, r] = math.perm(r, r)
        for k in range(r, 8):
            m[4 + r, k] = math.perm(k, r) * h ** (k - r)
    return np.linalg.solve(m, rhs)


def pieces_of(trajectory: Trajectory, *, piece_s: float = 0.1) -> tuple[tuple[float, ...], ...]:
    """The trajectory as pptraj pieces (rows of 33: duration, then x, y, z, yaw coefficients).

    Parameters
    ----------
    trajectory : Trajectory
        A minimum-snap path (converted exactly, one piece per segment) or any other trajectory
        (Hermite-interpolated on pieces of about `piece_s`).
    piece_s : float, default 0.1
        The pieces' length [s] for an interpolated trajectory (its duration split evenly).

    Raises
    ------
    ValueError
        Naming piece_s, or trajectory for one of more than 1000 pieces.
    """
    if not isinstance(trajectory, Trajectory):
        raise FieldError("trajectory", f"expected a Trajectory, got {type(trajectory).__name__}")
    if isinstance(trajectory, PiecewisePolynomial):
        return trajectory.pieces
    yaw_fixed = trajectory.yaw_mode != "velocity"
    if isinstance(trajectory, MinimumSnap) and yaw_fixed:
        coeffs, times = trajectory._pieces  # type: ignore[attr-defined]
        rows = []
        for c, t_seg in zip(coeffs, times, strict=True):
            scale = np.array([t_seg ** -k for k in range(N_COEFF)])
            yaw_row = (trajectory.yaw_rad, *(0.0,) * 7)
            rows.append((float(t_seg), *(c[:, 0] * scale), *(c[:, 1] * scale), *(c[:, 2] * scale), *yaw_row))
        return tuple(tuple(float(x) for x in r) for r in rows)
    h = v.positive("piece_s", piece_s)
    duration = float(trajectory.duration_s)  # type: ignore[attr-defined]  # every registered trajectory has one
    n = max(1, int(math.ceil(duration / h - 1e-9)))
    if n > 1000:
        raise FieldError("trajectory", f"{n} pieces of {h:g} s: more than the 1000 quadsim writes (raise piece_s)")
    knots = np.linspace(0.0, duration, n + 1)
    f = trajectory.evaluate(knots)
    yaw = np.unwrap(f.yaw_rad)
    rows = []
    for i in range(n):
        hi = float(knots[i + 1] - knots[i])
        row = [hi]
        for axis in range(3):
            a = np.array([f.pos_m[i, axis], f.vel_mps[i, axis], f.acc_mps2[i, axis], f.jerk_mps3[i, axis]])
            b = np.array([f.pos_m[i + 1, axis], f.vel_mps[i + 1, axis], f.acc_mps2[i + 1, axis],
                          f.jerk_mps3[i + 1, axis]])
            row += list(_hermite(hi, a, b))
        if yaw_fixed:
            row += [float(trajectory.yaw_rad), *(0.0,) * 7]
        else:  # the heading: its value, rate and acceleration matched (jerk 0) at both ends
            a = np.array([yaw[i], f.yaw_rate_radps[i], f.yaw_acc_radps2[i], 0.0])
            b = np.array([yaw[i + 1], f.yaw_rate_radps[i + 1], f.yaw_acc_radps2[i + 1], 0.0])
            row += list(_hermite(hi, a, b))
        rows.append(tuple(float(x) for x in row))
    return tuple(rows)
