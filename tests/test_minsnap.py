"""Minimum-snap solver against independent truths: closed form, interpolation, continuity,
finite differences, an exact rational C⁶ spline, and optimality over the constraints' null space."""

from fractions import Fraction
from math import factorial

import numpy as np
import pytest
from numpy.polynomial import polynomial as P
from scipy.linalg import null_space

from quadsim.model.minsnap import allocate_times, evaluate, solve


def _random_case(seed: int, n: int, tmin: float = 0.5, tmax: float = 2.0):
    rng = np.random.default_rng(seed)
    w = rng.uniform(-3.0, 3.0, (n, 3))
    T = np.exp(rng.uniform(np.log(tmin), np.log(tmax), n - 1))
    return w, T


def _wide_case():
    """20 waypoints, segment durations log-uniform in [0.2, 5] s with 0.2 s next to 5 s."""
    w, T = _random_case(7, 20, 0.2, 5.0)
    T[[3, 4, 10, 11]] = [0.2, 5.0, 5.0, 0.2]
    return w, T


def _seg_deriv(c: np.ndarray, T: float, r: int, tau: float) -> np.ndarray:
    """r-th physical-time derivative of one segment (coefficients c (8, 3) in τ) at τ, via numpy.polynomial."""
    return np.array([P.polyval(tau, P.polyder(c[:, ax], r)) for ax in range(3)]) / T**r


def _knots(T):
    return np.concatenate(([0.0], np.cumsum(T)))


# 1. closed form ---------------------------------------------------------------------------------------------------

def test_two_waypoints_rest_to_rest_closed_form():
    a, b, T = np.array([0.3, -1.2, 2.0]), np.array([4.1, 0.7, -0.5]), 2.3
    c = solve([a, b], [T])
    s = [[0, 0, 0, 0, 35, -84, 70, -20]]
    for _ in range(4):
        s.append(list(P.polyder(s[-1])) + [0])
    np.testing.assert_allclose(c[0], a[None] * (np.arange(8) == 0)[:, None] + np.outer(s[0], b - a), atol=1e-11)
    t = np.linspace(0.0, T, 401)
    tau = t / T
    out = evaluate(c, [T], t)
    s_poly = [[0] * 4 + [35, -84, 70, -20], [0, 0, 0, 140, -420, 420, -140], [0, 0, 420, -1680, 2100, -840],
              [0, 840, -5040, 8400, -4200], [840, -10080, 25200, -16800]]   # s(τ) and its τ-derivatives by hand
    for r in range(5):
        want = (r == 0) * a[None] + np.outer(P.polyval(tau, s_poly[r]), b - a) / T**r
        np.testing.assert_allclose(out[r], want, rtol=0, atol=1e-12 * max(1.0, np.abs(want).max()))


# 2. interpolation -------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("seed,n", [(0, 3), (1, 5), (2, 8), (3, 12)])
def test_passes_every_waypoint_at_its_knot(seed, n):
    w, T = _random_case(seed, n)
    c = solve(w, T)
    np.testing.assert_allclose(evaluate(c, T, _knots(T), order=0)[0], w, atol=1e-11)
    np.testing.assert_allclose(c[:, 0], w[:-1], atol=1e-11)               # τ = 0 of each segment
    np.testing.assert_allclose(c.sum(axis=1), w[1:], atol=1e-11)          # τ = 1 of each segment


# 3. continuity ----------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("case", ["random", "wide"])
def test_derivatives_continuous_at_interior_knots(case):
    w, T = _random_case(4, 9) if case == "random" else _wide_case()
    c = solve(w, T, v_start=(0.5, -0.2, 0.1))
    for r in range(7):       # 0..4 are constraints, 5 and 6 follow from optimality
        left = np.array([_seg_deriv(c[i], T[i], r, 1.0) for i in range(len(T) - 1)])
        right = np.array([_seg_deriv(c[i + 1], T[i + 1], r, 0.0) for i in range(len(T) - 1)])
        scale = max(1.0, np.abs(left).max())
        np.testing.assert_allclose(left, right, rtol=0, atol=1e-9 * scale, err_msg=f"derivative {r}")
    # the same through evaluate, just either side of each knot
    k = _knots(T)[1:-1]
    e = 1e-9
    lo, hi = evaluate(c, T, k - e), evaluate(c, T, k + e)
    for r in range(5):
        scale = max(1.0, np.abs(lo[r]).max())
        np.testing.assert_allclose(lo[r], hi[r], rtol=0, atol=1e-6 * scale)


# 4. finite differences --------------------------------------------------------------------------------------------

def test_derivatives_match_finite_differences():
    w, T = _random_case(5, 6)
    c = solve(w, T, v_start=(1.0, 0.0, -0.5), v_end=(0.0, 0.3, 0.0))
    h = 1e-4
    t = np.linspace(0.0, T.sum(), 1201)[1:-1]
    t = t[np.min(np.abs(t[:, None] - _knots(T)[None]), axis=1) > 3 * h]
    f0, fp, fm = evaluate(c, T, t), evaluate(c, T, t + h), evaluate(c, T, t - h)
    for r in range(4):
        fd = (fp[r] - fm[r]) / (2 * h)
        scale = max(1.0, np.abs(f0[r + 1]).max())
        np.testing.assert_allclose(fd, f0[r + 1], rtol=0, atol=1e-6 * scale, err_msg=f"d/dt of derivative {r}")


def test_holds_start_and_end_outside_the_time_span():
    w, T = _random_case(6, 4)
    c = solve(w, T, v_start=(1.0, 2.0, 3.0), v_end=(-1.0, 0.5, 0.0))
    out = evaluate(c, T, np.array([-5.0, -1e-9, T.sum() + 1e-9, T.sum() + 10.0]))
    np.testing.assert_allclose(out[0, :2], w[[0, 0]], atol=1e-12)
    np.testing.assert_allclose(out[0, 2:], w[[-1, -1]], atol=1e-11)
    assert np.all(out[1:] == 0.0)
    assert evaluate(c, T, 0.5, order=2).shape == (3, 1, 3)


# 5. optimality ----------------------------------------------------------------------------------------------------

def _constraints(w, T, vs, ve):
    """Feasible set of the weakest natural problem (per axis): waypoints, end vel/acc/jerk, C¹..C³ at knots."""
    m, nv = len(T), 8 * len(T)
    one = np.ones(8)

    def d(r, tau):   # row mapping τ-coefficients to the r-th τ-derivative at tau
        return np.array([factorial(k) / factorial(k - r) * tau ** (k - r) if k >= r else 0.0 for k in range(8)])

    rows, rhs = [], []

    def add(parts, b):
        row = np.zeros(nv)
        for i, v in parts:
            row[8 * i:8 * i + 8] += v
        rows.append(row)
        rhs.append(b)

    add([(0, d(0, 0.0))], w[0])
    add([(m - 1, one)], w[m])
    for r in (1, 2, 3):
        add([(0, d(r, 0.0) / T[0] ** r)], vs if r == 1 else np.zeros(3))
        add([(m - 1, d(r, 1.0) / T[m - 1] ** r)], ve if r == 1 else np.zeros(3))
    for j in range(1, m):
        add([(j - 1, one)], w[j])
        add([(j, d(0, 0.0))], w[j])
        for r in (1, 2, 3):
            add([(j - 1, d(r, 1.0) / T[j - 1] ** r), (j, -d(r, 0.0) / T[j] ** r)], np.zeros(3))
    return np.array(rows), np.array(rhs)


def _snap_gram(T, x, y):
    """∫ snap_x · snap_y dt in physical time, by 8-point Gauss-Legendre per segment (x, y: (m, 8) per axis)."""
    g, wq = np.polynomial.legendre.leggauss(8)
    tau = 0.5 * (g + 1.0)
    total = 0.0
    for i, Ti in enumerate(T):
        sx = P.polyval(tau, P.polyder(x[i], 4)) / Ti**4
        sy = P.polyval(tau, P.polyder(y[i], 4)) / Ti**4
        total += Ti * 0.5 * np.sum(wq * sx * sy)
    return total


@pytest.mark.parametrize("case", ["random", "wide"])
def test_no_feasible_perturbation_lowers_snap_cost(case):
    w, T = _random_case(8, 6) if case == "random" else _wide_case()
    vs, ve = np.array([0.4, -0.3, 0.2]), np.array([0.0, 0.5, -0.1])
    c = solve(w, T, v_start=vs, v_end=ve)
    A, b = _constraints(w, T, vs, ve)
    x = c.transpose(2, 0, 1).reshape(3, -1)                      # per axis, segment-major
    np.testing.assert_allclose(A @ x.T, b, rtol=0, atol=1e-9 * max(1.0, np.abs(b).max()))
    N = null_space(A)
    assert N.shape[1] == 3 * (len(T) - 1)                           # 3 free shared derivatives per interior knot
    rng = np.random.default_rng(0)
    m = len(T)
    for ax in range(3):
        xa = x[ax].reshape(m, 8)
        J = _snap_gram(T, xa, xa)
        for _ in range(20):
            dvec = (N @ rng.standard_normal(N.shape[1])).reshape(m, 8)
            Jd = _snap_gram(T, dvec, dvec)
            # first-order condition: the solution's snap is orthogonal to every feasible direction's snap
            assert abs(_snap_gram(T, xa, dvec)) <= 1e-8 * np.sqrt(J * Jd)
            for eps in (1e-3, 1e-1, 1.0):
                s = eps * np.sqrt(J / Jd)                           # perturbation of comparable cost
                for sgn in (1.0, -1.0):
                    xp = xa + sgn * s * dvec
                    assert _snap_gram(T, xp, xp) >= J * (1.0 - 1e-10)


def _exact_c6_spline(w, T, vs, ve):
    """The unique C⁶ septic spline with the end conditions (the min-snap optimum), in exact rationals."""
    m = len(T)
    nv = 8 * m
    Tf = [Fraction(float(t)) for t in T]

    def fall(k, r):
        return Fraction(factorial(k), factorial(k - r)) if k >= r else Fraction(0)

    rows, rhs = [], []

    def add(entries, b):
        row = [Fraction(0)] * nv
        for j, v in entries:
            row[j] += v
        rows.append(row)
        rhs.append([Fraction(float(v)) for v in b])

    z = np.zeros(3)
    add([(0, Fraction(1))], w[0])
    add([(8 * (m - 1) + k, Fraction(1)) for k in range(8)], w[m])
    for r in (1, 2, 3):
        add([(r, fall(r, r) / Tf[0] ** r)], vs if r == 1 else z)
        add([(8 * (m - 1) + k, fall(k, r) / Tf[m - 1] ** r) for k in range(8)], ve if r == 1 else z)
    for j in range(1, m):
        add([(8 * (j - 1) + k, Fraction(1)) for k in range(8)], w[j])
        add([(8 * j, Fraction(1))], w[j])
        for r in range(1, 7):
            add([(8 * (j - 1) + k, fall(k, r) / Tf[j - 1] ** r) for k in range(8)]
                + [(8 * j + r, -fall(r, r) / Tf[j] ** r)], z)
    M = [rows[i] + rhs[i] for i in range(nv)]
    for col in range(nv):                                           # Gauss-Jordan, exact
        p = next(i for i in range(col, nv) if M[i][col] != 0)
        M[col], M[p] = M[p], M[col]
        piv = M[col]
        for i in range(nv):
            if i != col and M[i][col] != 0:
                f = M[i][col] / piv[col]
                M[i] = [a - f * b for a, b in zip(M[i], piv, strict=True)]
    x = np.array([[float(v / M[i][i]) for v in M[i][nv:]] for i in range(nv)])
    return x.reshape(m, 8, 3)


def test_matches_exact_rational_spline_with_wide_segment_times():
    rng = np.random.default_rng(9)
    w = rng.uniform(-5.0, 5.0, (6, 3))
    T = np.array([0.2, 5.0, 0.2, 1.0, 5.0])
    vs, ve = np.array([1.0, -0.5, 0.0]), np.array([0.0, 0.2, 0.7])
    c, exact = solve(w, T, v_start=vs, v_end=ve), _exact_c6_spline(w, T, vs, ve)
    t = np.linspace(0.0, T.sum(), 2001)
    got, want = evaluate(c, T, t), evaluate(exact, T, t)
    for r in range(5):
        np.testing.assert_allclose(got[r], want[r], rtol=0, atol=1e-10 * max(1.0, np.abs(want[r]).max()))


# 6. end velocities, time allocation, validation -------------------------------------------------------------------

def test_end_velocities_met_and_rest_elsewhere():
    w, T = _random_case(10, 5)
    vs, ve = np.array([1.5, -0.7, 0.3]), np.array([-0.4, 0.0, 2.0])
    c = solve(w, T, v_start=vs, v_end=ve)
    out = evaluate(c, T, np.array([0.0, T.sum()]))
    np.testing.assert_allclose(out[1], [vs, ve], atol=1e-11)
    np.testing.assert_allclose(out[2:4], 0.0, atol=1e-10)
    rest = evaluate(solve(w, T), T, np.array([0.0, T.sum()]))
    np.testing.assert_allclose(rest[1:4], 0.0, atol=1e-10)


def test_allocate_times():
    w = np.array([[0.0, 0, 0], [3, 4, 0], [3, 4, 1], [0, 0, 1]])        # lengths 5, 1, 5
    np.testing.assert_allclose(allocate_times(w, duration_s=22.0), [10.0, 2.0, 10.0], rtol=1e-14)
    np.testing.assert_allclose(allocate_times(w, speed_mps=2.0), [2.5, 0.5, 2.5], rtol=1e-14)
    w2, _ = _random_case(11, 9)
    T = allocate_times(w2, duration_s=7.5)
    assert T.shape == (8,) and np.isclose(T.sum(), 7.5, rtol=1e-14)
    np.testing.assert_allclose(T / np.linalg.norm(np.diff(w2, axis=0), axis=1), 7.5 / np.sum(
        np.linalg.norm(np.diff(w2, axis=0), axis=1)), rtol=1e-13)


W3 = np.array([[0.0, 0, 0], [1, 0, 0], [1, 1, 0]])


@pytest.mark.parametrize("kwargs,field", [
    ({}, "trajectory.duration_s"),
    ({"duration_s": 2.0, "speed_mps": 1.0}, "trajectory.duration_s"),
    ({"duration_s": 0.0}, "trajectory.duration_s"),
    ({"duration_s": -1.0}, "trajectory.duration_s"),
    ({"duration_s": float("nan")}, "trajectory.duration_s"),
    ({"speed_mps": 0.0}, "trajectory.speed_mps"),
    ({"speed_mps": float("inf")}, "trajectory.speed_mps"),
])
def test_allocate_times_rejects_bad_timing(kwargs, field):
    with pytest.raises(ValueError, match=rf"^{field}:"):
        allocate_times(W3, **kwargs)


@pytest.mark.parametrize("w", [W3[[0, 1, 1, 2]], [[0, 0, 0]], [[0, 0], [1, 1]], [0, 1, 2], [[0, 0, 0], [1, np.nan, 0]],
                               "abc"])
def test_allocate_times_rejects_bad_waypoints(w):
    with pytest.raises(ValueError, match=r"^trajectory\.waypoints:"):
        allocate_times(w, duration_s=1.0)


@pytest.mark.parametrize("args,kwargs,field", [
    (([[0, 0, 0]], []), {}, "trajectory.waypoints"),
    (([[0, 0], [1, 1]], [1.0]), {}, "trajectory.waypoints"),
    (([[0, 0, 0], [np.inf, 0, 0]], [1.0]), {}, "trajectory.waypoints"),
    ((W3, [1.0]), {}, "trajectory.segment_times_s"),
    ((W3, [1.0, 0.0]), {}, "trajectory.segment_times_s"),
    ((W3, [1.0, -2.0]), {}, "trajectory.segment_times_s"),
    ((W3, [1.0, np.nan]), {}, "trajectory.segment_times_s"),
    ((W3, [[1.0, 1.0]]), {}, "trajectory.segment_times_s"),
    ((W3, [1.0, 1.0]), {"v_start": (1.0, 2.0)}, "trajectory.start_velocity_mps"),
    ((W3, [1.0, 1.0]), {"v_start": (1.0, np.nan, 0.0)}, "trajectory.start_velocity_mps"),
    ((W3, [1.0, 1.0]), {"v_end": "fast"}, "trajectory.end_velocity_mps"),
    ((W3, [1.0, 1.0]), {"v_end": (0.0, 0.0, np.inf)}, "trajectory.end_velocity_mps"),
])
def test_solve_rejects_bad_inputs(args, kwargs, field):
    with pytest.raises(ValueError, match=rf"^{field}"):
        solve(*args, **kwargs)


def test_evaluate_rejects_bad_inputs():
    T = np.array([1.0, 1.0])
    c = solve(W3, T)
    for order in (-1, 5, 2.0, True):
        with pytest.raises(ValueError, match=r"^order:"):
            evaluate(c, T, [0.5], order=order)
    with pytest.raises(ValueError, match=r"^t:"):
        evaluate(c, T, [0.5, np.nan])
    with pytest.raises(ValueError, match=r"^trajectory\.segment_times_s:"):
        evaluate(c, [1.0], [0.5])
    with pytest.raises(ValueError, match=r"^trajectory\.coeffs:"):
        evaluate(c[:, :7], T, [0.5])
