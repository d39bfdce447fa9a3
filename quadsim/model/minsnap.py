"""Minimum-snap piecewise-polynomial trajectories through 3-D waypoints (pure numpy/scipy).

Each segment i is a 7th-order polynomial per axis in normalised time τ = (t - t_i)/T_i ∈ [0, 1],
p_i(τ) = Σ_k c[i, k] τ^k with c in metres. The coefficients minimise the physical snap cost
Σ_i ∫ ‖d⁴p/dt⁴‖² dt subject to: each waypoint reached at its knot time, given velocity and zero
acceleration and jerk at both ends, and position/velocity/acceleration/jerk/snap continuous at the
interior knots. The optimum of that equality-constrained QP is C⁶ (derivatives 5 and 6 come out
continuous by optimality). Axes are independent and share one KKT matrix.
"""

from __future__ import annotations

from math import factorial

import numpy as np

from quadsim.model._validate import FieldError, _short, positive, vector

DEGREE = 7
N_COEFF = DEGREE + 1
SNAP = 4
_END_ORDERS = 3          # velocity, acceleration, jerk fixed at both ends
_CONT_ORDERS = 4         # derivatives 1..4 constrained continuous at interior knots


def _falling(k: int, r: int) -> float:
    """k!/(k-r)!, the factor d^r/dτ^r brings to τ^k (0 when r > k)."""
    return float(factorial(k) // factorial(k - r)) if k >= r else 0.0


# _FAC[r, k] = k!/(k-r)!: row r maps coefficients to the r-th τ-derivative at τ = 1 (times τ^(k-r) in general)
_FAC = np.array([[_falling(k, r) for k in range(N_COEFF)] for r in range(N_COEFF)])


def _snap_hessian() -> np.ndarray:
    """H with cᵀHc = ∫₀¹ (d⁴p/dτ⁴)² dτ (closed form); a segment of duration T costs cᵀHc / T⁷."""
    h = np.zeros((N_COEFF, N_COEFF))
    for j in range(SNAP, N_COEFF):
        for k in range(SNAP, N_COEFF):
            h[j, k] = _FAC[SNAP, j] * _FAC[SNAP, k] / (j + k - 2 * SNAP + 1)
    return h


_H = _snap_hessian()


MAX_WAYPOINTS = 100


def check_waypoints(waypoints) -> np.ndarray:
    """The waypoints as an (n, 3) float array: 2 … MAX_WAYPOINTS finite points; ValueError naming
    trajectory.waypoints otherwise."""
    try:
        w = np.array(waypoints, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise FieldError("trajectory.waypoints", f"expected a list of [x, y, z] points, got {_short(waypoints)}") \
            from None
    if w.ndim != 2 or w.shape[1] != 3:
        raise FieldError("trajectory.waypoints", f"expected shape (n, 3), got {w.shape}")
    if w.shape[0] < 2:
        raise FieldError("trajectory.waypoints", f"need at least 2 waypoints, got {w.shape[0]}")
    if w.shape[0] > MAX_WAYPOINTS:
        raise FieldError("trajectory.waypoints", f"at most {MAX_WAYPOINTS} waypoints (the dense KKT solve grows with "
                         f"their cube: 100 take ~0.2 s), got {w.shape[0]}")
    if not np.all(np.isfinite(w)):
        raise FieldError("trajectory.waypoints", "must be finite")
    return w


def _seg_times(seg_times, m: int) -> np.ndarray:
    try:
        T = np.array(seg_times, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise FieldError("trajectory.segment_times_s", "expected an array of numbers") from None
    if T.ndim != 1 or T.shape[0] != m:
        raise FieldError("trajectory.segment_times_s", f"expected {m} durations (one per segment), got shape {T.shape}")
    if not np.all(np.isfinite(T)) or np.any(T <= 0.0):
        raise FieldError("trajectory.segment_times_s", f"must be positive and finite, got {T.tolist()}")
    return T


def allocate_times(waypoints, *, duration_s: float | None = None, speed_mps: float | None = None) -> np.ndarray:
    """Segment durations (s), shape (n-1,), proportional to the straight-line length of each segment.

    Give exactly one of duration_s (total time, s; the durations sum to it) or speed_mps
    (mean speed, m/s; T_i = length_i / speed_mps). Coincident consecutive waypoints are rejected.
    """
    w = check_waypoints(waypoints)
    if (duration_s is None) == (speed_mps is None):
        raise FieldError("trajectory.duration_s", "give exactly one of duration_s and speed_mps")
    d = np.linalg.norm(np.diff(w, axis=0), axis=1)
    total = float(d.sum())
    tiny = 1e-12 * max(1.0, float(np.abs(w).max()))
    bad = np.flatnonzero(d <= tiny)
    if bad.size:
        i = int(bad[0])
        raise FieldError("trajectory.waypoints", f"segment {i} has zero length (waypoints {i} and {i + 1} coincide)")
    if duration_s is not None:
        return positive("trajectory.duration_s", duration_s) * d / total
    assert speed_mps is not None  # exactly one of them is given (checked above)
    return d / positive("trajectory.speed_mps", speed_mps)


def _equilibrate(K: np.ndarray, iters: int = 20) -> np.ndarray:
    """Symmetric Ruiz scaling: diagonal s with every row/column of diag(s) K diag(s) of max-norm ≈ 1."""
    s = np.ones(K.shape[0])
    for _ in range(iters):
        rows = np.abs(K * s[:, None] * s[None, :]).max(axis=1)
        rows[rows == 0.0] = 1.0
        s /= np.sqrt(rows)
        if np.all(np.abs(rows - 1.0) < 1e-3):
            break
    return s


def solve(waypoints, seg_times, *, v_start=(0.0, 0.0, 0.0), v_end=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Minimum-snap coefficients, shape (n-1, 8, 3): c[i, k, axis] multiplies τ^k (m) on segment i.

    waypoints: (n, 3) positions (m), n >= 2; seg_times: (n-1,) segment durations (s);
    v_start, v_end: velocities (m/s) at the two ends (acceleration and jerk there are zero).
    """
    w = check_waypoints(waypoints)
    m = w.shape[0] - 1
    T = _seg_times(seg_times, m)
    vs = np.array(vector("trajectory.start_velocity_mps", v_start, 3))
    ve = np.array(vector("trajectory.end_velocity_mps", v_end, 3))

    nv = N_COEFF * m
    # Constraint rows. Every derivative row is written in the segment's normalised time (multiplied by T^r),
    # interior continuity rows by the shorter neighbour's T^r, so entries stay O(1) where possible.
    rows: list[np.ndarray] = []
    rhs: list[np.ndarray] = []

    def row() -> np.ndarray:
        r = np.zeros(nv)
        rows.append(r)
        return r

    def at(i: int) -> slice:
        return slice(N_COEFF * i, N_COEFF * (i + 1))

    zero = np.zeros(3)
    # start: p = w0, T0·v = v_start·T0, acc = jerk = 0
    row()[at(0)] = _FAC[0] * (np.arange(N_COEFF) == 0)
    rhs.append(w[0])
    for r in range(1, _END_ORDERS + 1):
        row()[N_COEFF * 0 + r] = _FAC[r, r]
        rhs.append(vs * T[0] if r == 1 else zero)
    # end: p(1) = w_n, derivatives at τ = 1
    row()[at(m - 1)] = _FAC[0]
    rhs.append(w[m])
    for r in range(1, _END_ORDERS + 1):
        row()[at(m - 1)] = _FAC[r]
        rhs.append(ve * T[m - 1] if r == 1 else zero)
    # interior knots
    for j in range(1, m):
        a, b = j - 1, j
        row()[at(a)] = _FAC[0]
        rhs.append(w[j])
        row()[N_COEFF * b] = 1.0
        rhs.append(w[j])
        tref = min(T[a], T[b])
        for r in range(1, _CONT_ORDERS + 1):
            rr = row()
            rr[at(a)] = _FAC[r] * (tref / T[a]) ** r
            rr[N_COEFF * b + r] = -_FAC[r, r] * (tref / T[b]) ** r
            rhs.append(zero)
    A = np.array(rows)
    bvec = np.array(rhs)
    nc = A.shape[0]

    # Hessian of the physical cost, divided by the smallest segment weight (a constant factor, same minimiser)
    weights = (T.min() / T) ** (2 * SNAP - 1)
    Q = np.zeros((nv, nv))
    for i in range(m):
        Q[at(i), at(i)] = weights[i] * _H

    K = np.zeros((nv + nc, nv + nc))
    K[:nv, :nv] = Q
    K[:nv, nv:] = A.T
    K[nv:, :nv] = A
    rhs_k = np.zeros((nv + nc, 3))
    rhs_k[nv:] = bvec

    s = _equilibrate(K)
    Ks = K * s[:, None] * s[None, :]
    y = np.linalg.solve(Ks, rhs_k * s[:, None])
    for _ in range(2):  # iterative refinement against the scaled system
        y += np.linalg.solve(Ks, rhs_k * s[:, None] - Ks @ y)
    x = y[:nv] * s[:nv, None]
    return x.reshape(m, N_COEFF, 3)


def evaluate(coeffs, seg_times, t, *, order: int = 4) -> np.ndarray:
    """Position (m) and physical-time derivatives at times t (s): shape (order+1, N, 3), order <= 4.

    Row r is the r-th derivative (m/s^r): velocity, acceleration, jerk, snap. Before t = 0 the
    trajectory holds its start point, after the total duration its end point, with zero derivatives.
    """
    c = np.asarray(coeffs, dtype=float)
    if c.ndim != 3 or c.shape[1:] != (N_COEFF, 3):
        raise FieldError("trajectory.coeffs", f"expected shape (m, {N_COEFF}, 3), got {c.shape}")
    m = c.shape[0]
    T = _seg_times(seg_times, m)
    if isinstance(order, bool) or not isinstance(order, int | np.integer) or not 0 <= order <= SNAP:
        raise ValueError(f"order: expected an integer in 0..{SNAP}, got {order!r}")
    tt = np.atleast_1d(np.asarray(t, dtype=float))
    if tt.ndim != 1:
        raise ValueError(f"t: expected a 1-D array of times, got shape {tt.shape}")
    if not np.all(np.isfinite(tt)):
        raise ValueError("t: must be finite")

    knots = np.concatenate(([0.0], np.cumsum(T)))
    total = knots[-1]
    seg = np.clip(np.searchsorted(knots, tt, side="right") - 1, 0, m - 1)
    tau = np.clip((tt - knots[seg]) / T[seg], 0.0, 1.0)
    cs = c[seg]                                            # (N, 8, 3)
    out = np.empty((order + 1, tt.size, 3))
    for r in range(order + 1):
        # Horner on the r-th τ-derivative: Σ_{k>=r} k!/(k-r)! c_k τ^(k-r)
        acc = np.zeros((tt.size, 3))
        for k in range(DEGREE, r - 1, -1):
            acc = acc * tau[:, None] + _FAC[r, k] * cs[:, k]
        out[r] = acc / T[seg, None] ** r
    outside = (tt < 0.0) | (tt > total)
    if np.any(outside):
        out[1:, outside] = 0.0
        out[0, tt < 0.0] = c[0, 0]
        out[0, tt > total] = c[-1].sum(axis=0)
    return out
