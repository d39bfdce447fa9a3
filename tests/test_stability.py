"""quadsim.analysis stability: margins over every crossover against closed forms, the disk margin
(closed form, python-control), the sampled closed loop (exact zero-order hold, latencies, the
lifted multirate model) against the delay-free eigenvalues and against the nonlinear flights, and
the CLI's stable / worst-loop fields at the report's motor lags."""

from __future__ import annotations

import dataclasses
import json
import math

import control
import numpy as np
import pytest

import quadsim as q
from quadsim import analysis as an
from quadsim.cli import main
from quadsim.model.controllers import default_gains

# ---- closed forms -----------------------------------------------------------------------------


def test_second_order_loop_pm_dm_and_disk_margin_closed_forms():
    """L = k/(s(s + a)): ωc² = (−a² + √(a⁴ + 4k²))/2, PM = atan(a/ωc), no phase crossover
    (GM inf), DM = PM/ωc. Disk margin (σ = 0): α = min 2|1 + L|/|1 − L|; with x = ω²,
    |1 + L|²/|1 − L|² = 1 − 4kx/(x² + (2k + a²)x + k²), smallest at x = k: α = 2a/√(4k + a²) at
    ω = √k (Seiler, Packard, Gahinet 2020, "An introduction to disk margins", eq. 12 for α)."""
    k, a = 10.0, 1.0
    m = an.margins(lambda s: k / (s * (s + a)))
    wc = math.sqrt((-(a**2) + math.sqrt(a**4 + 4.0 * k**2)) / 2.0)
    pm = math.degrees(math.atan(a / wc))
    assert m["wc_rps"] == pytest.approx(wc, rel=1e-10) and m["pm_deg"] == pytest.approx(pm, abs=1e-8)
    assert m["gm_db"] == math.inf and m["dm_s"] == pytest.approx(math.radians(pm) / wc, rel=1e-10)
    assert m["crossovers"] == ((pytest.approx(wc, rel=1e-10), pytest.approx(pm, abs=1e-8)),)
    alpha = 2.0 * a / math.sqrt(4.0 * k + a**2)
    assert m["disk_margin"] == pytest.approx(alpha, rel=1e-5)
    assert m["disk_w_rps"] == pytest.approx(math.sqrt(k), rel=5e-3)
    assert m["disk_pm_deg"] == pytest.approx(math.degrees(2.0 * math.atan(alpha / 2.0)), rel=1e-5)
    assert m["disk_gm_db"] == pytest.approx(20.0 * math.log10((2.0 + alpha) / (2.0 - alpha)), rel=1e-5)
    # python-control's disk_margins (SISO: 1/|S − 1/2| as here) on the same grid
    w = an.frequency_grid(lambda s: k / (s * (s + a)))
    dm, dgm, dpm = control.disk_margins(control.tf([k], [1.0, a, 0.0]), w)
    assert (m["disk_margin"], m["disk_gm_db"], m["disk_pm_deg"]) == pytest.approx((dm, dgm, dpm), rel=1e-9)


def test_integrator_with_a_pure_delay_closed_forms():
    """L = k·e^{−sτ}/s: ωc = k, PM = 90° − kτ, DM = π/(2k) − τ; the phase reaches −180° at
    ω180 = π/(2τ), where |L| = 2kτ/π: GM = 20·log10(π/(2kτ))."""
    k, tau = 20.0, 0.01
    m = an.margins(lambda s: k * np.exp(-s * tau) / s)
    assert m["wc_rps"] == pytest.approx(k, rel=1e-10)
    assert m["pm_deg"] == pytest.approx(90.0 - math.degrees(k * tau), abs=1e-8)
    assert m["dm_s"] == pytest.approx(math.pi / (2.0 * k) - tau, rel=1e-9)
    assert m["wpc_rps"] == pytest.approx(math.pi / (2.0 * tau), rel=1e-9)
    assert m["gm_db"] == pytest.approx(20.0 * math.log10(math.pi / (2.0 * k * tau)), abs=1e-8)
    # without the delay, L = k/s: the disk margin is 2 (|jω + k| = |jω − k|): ±inf dB, ±90°
    d = an.margins(lambda s: k / s)
    assert d["disk_margin"] == pytest.approx(2.0, rel=1e-12) and d["disk_pm_deg"] == 90.0
    assert d["disk_gm_db"] == math.inf


def test_conditionally_stable_loop_has_a_lower_and_an_upper_gain_margin():
    """L = k(s + 1)²/(s³(0.01s + 1)²): phase −270° at low frequency, crossing −180° twice; the
    closed loop is stable between the two gains where a root crosses the imaginary axis."""
    k = 5.0
    num = k * np.polymul([1.0, 1.0], [1.0, 1.0])
    den = np.polymul([1.0, 0.0, 0.0, 0.0], np.polymul([0.01, 1.0], [0.01, 1.0]))

    def L(s):
        return np.polyval(num, s) / np.polyval(den, s)

    def stable(gain):
        return bool(np.all(np.roots(np.polyadd(den, gain * num)).real < 0.0))

    m = an.margins(L)
    assert stable(1.0) and m["gm_low_db"] < 0.0 < m["gm_db"] < math.inf
    lo, hi = 10 ** (m["gm_low_db"] / 20.0), 10 ** (m["gm_db"] / 20.0)
    assert stable(lo * 1.01) and not stable(lo * 0.99)
    assert stable(hi * 0.99) and not stable(hi * 1.01)
    assert len(m["phase_crossovers"]) == 2
    gm, pm, _, wpc, wgc, _ = control.stability_margins(control.tf(num, den), returnall=True)
    assert sorted(20 * np.log10(gm)) == pytest.approx(sorted(g for _, g in m["phase_crossovers"]), abs=1e-6)


def test_a_loop_with_several_gain_crossovers_reports_the_worst_and_lists_them():
    """A lightly damped resonance above the first crossover: |L| crosses 0 dB three times."""
    wn, z = 30.0, 0.02

    def L(s):
        return 5.0 * wn**2 / (s * (s**2 + 2.0 * z * wn * s + wn**2)) * (s / 40.0 + 1.0)

    m = an.margins(L)
    xs = m["crossovers"]
    assert len(xs) == 3
    for w, pm in xs:
        v = complex(L(np.array([1j * w]))[0])
        assert abs(v) == pytest.approx(1.0, abs=1e-9)
        assert pm == pytest.approx(math.degrees(np.angle(-v)), abs=1e-9)
    worst = min(xs, key=lambda t: t[1])
    assert (m["wc_rps"], m["pm_deg"]) == worst
    tf = control.tf(np.polymul([5.0 * wn**2], [1 / 40.0, 1.0]), [1.0, 2.0 * z * wn, wn**2, 0.0])
    _, pms, _, _, wgc, _ = control.stability_margins(tf, returnall=True)
    assert sorted(wgc) == pytest.approx([w for w, _ in xs], rel=1e-8)
    assert sorted(pms) == pytest.approx(sorted(p for _, p in xs), abs=1e-6)


# ---- the sampled closed loop ------------------------------------------------------------------


def test_sampled_poles_without_latency_are_those_of_the_zoh_closed_loop():
    sc = q.Scenario(vehicle=q.Vehicle(motor_lag_per_s=30.0), gains=q.LQRGains.preset("report"),
                    config=q.SimConfig(physics_rate_hz=5000.0, outer_rate_hz=5000.0, inner_rate_hz=5000.0))
    parts, ctx, _ = an.parts._parts_of(sc, None, True)
    Ap, Bp = an.linear._plant_ss(parts.pair)
    Phi, Gam = an.zoh(Ap, Bp, 2e-4)
    C = np.zeros((12, Ap.shape[0]))
    C[:, :12] = np.eye(12)
    want = np.linalg.eigvals(Phi - Gam @ parts.K_law @ C)
    d = an.sampled_closed_loop(parts.pair, parts.K_law, parts.ctx)
    assert d["max_abs_pole_z"] == pytest.approx(np.abs(want).max(), rel=1e-9)
    # the slow poles: those of the continuous closed loop
    a = an.analyze(q.Scenario())
    assert a.pole_re_per_s == pytest.approx(a.poles.real.max(), abs=5e-3)
    assert a.stable and a.sampled["states"] == 26 and not a.sampled["lifted"]


def test_analyze_reports_the_new_fields_and_keeps_the_old():
    a = an.analyze(q.Scenario())
    d = json.loads(json.dumps(a.to_dict(), allow_nan=False))
    assert d["stable"] is True and 0.99 < d["max_abs_pole_z"] < 1.0 and d["worst_loop"] in d["loops"]
    # all four inputs at once tolerate no more than any one of them alone (the PD's own loops break
    # elsewhere: x at θ_des)
    assert d["simultaneous_disk_margin"] <= min(d["input_disk_margins"].values()) + 1e-9
    for v in d["loops"].values():
        assert {"gm_db", "pm_deg", "dm_s", "wc_rps", "disk_margin", "disk_gm_db", "disk_pm_deg", "crossovers"} <= set(v)
    assert "disk α" in a.format_table() and "stable as sampled" in a.format_table()


# ---- the must-show cases (the CLI) ------------------------------------------------------------


def _analyze_json(capsys, *args):
    assert main(["analyze", *args, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def test_cli_stable_and_worst_loop_at_the_reports_motor_lags(capsys):
    """SE(3) at a 72 ms motor: stable (its x loop's −87.5° PM at one of three crossovers is no
    verdict). The report's PD at 13.9 1/s is unstable, by a hair: a pole at Re +0.198 1/s, which
    the nonlinear hover shows (its pitch envelope grows at +0.198 1/s, it diverges after 17 s; the
    diamond only reaches its goal before the growth shows). At 7.36 1/s: Re +3.2 1/s."""
    se3 = _analyze_json(capsys, "--controller", "se3", "--motor-lag", "13.9")
    assert se3["stable"] is True and se3["max_abs_pole_z"] < 1.0 and se3["worst_loop"] == "roll"
    assert not any("unstable" in w for w in se3["warnings"])
    assert any(w.startswith("x: phase margin -87.5° at its 23.4 rad/s crossover but the closed loop is stable "
                            "(the loop crosses 0 dB 3 times)") for w in se3["warnings"])
    pd = _analyze_json(capsys, "--controller", "pd", "--motor-lag", "13.9")
    assert pd["stable"] is False and pd["pole_re_per_s"] == pytest.approx(0.198, abs=2e-3)
    assert pd["worst_loop"] == "roll" and pd["simultaneous_disk_margin"] == 0.0
    fast = _analyze_json(capsys, "--controller", "pd", "--motor-lag", "7.36")
    assert fast["stable"] is False and fast["pole_re_per_s"] > 3.0


# ---- agreement with the nonlinear flights -----------------------------------------------------

RE_SKIP = 0.3  # [1/s]: |ln|z||/T below this (|z| within 0.03 % of 1 per 1 ms) is too close to call


def _flight_settles(sc) -> bool:
    """Flown 12 s from an offset: the position, velocity and rate error of the last second is
    below a tenth of that of the second second (and it did not diverge)."""
    r = q.simulate(sc)
    if r.status == "diverged":
        return False
    t = r.t_s
    e = (np.linalg.norm(r.pos_m - np.array([0.0, 0.0, 1.0]), axis=1) + np.linalg.norm(r.vel_mps, axis=1)
         + np.linalg.norm(r.omega_b, axis=1))
    return bool(e[t >= t[-1] - 1.0].max() < 0.1 * e[(t >= 1.0) & (t < 2.0)].max())


def _hover(**kw):
    return q.Scenario(trajectory=q.Hover(duration_s=30.0), start_m=(0.05, 0.03, 1.05), **kw)


def test_stable_agrees_with_the_nonlinear_flights():
    """The report's PD with its attitude gains scaled × motor lags, and the position source's rate
    and latencies (the lifted model: 10 Hz holds its velocity 100 ms, kd_z·T = 2.2 > 2, a
    vertical limit cycle; 20 Hz settles). Cases with |Re| < RE_SKIP are skipped: the PD at
    13.9 1/s with attitude gains ×1 and ×2 (Re +0.198, +0.151 1/s: a 12-s flight does not tell;
    the analysis' Re matches the growth of a 20-s hover, see the CLI test)."""
    base = default_gains("pd", None)
    cases = []
    for f in (0.5, 1.0, 2.0):
        g = dataclasses.replace(base, kp_att=tuple(f * np.asarray(base.kp_att)),
                                kd_att=tuple(f * np.asarray(base.kd_att)))
        for lag in (None, 30.0, 13.9, 7.36, 5.0):
            cases.append(_hover(gains=g, vehicle=q.Vehicle(motor_lag_per_s=lag), config=q.SimConfig(max_time_s=12.0)))
    for lat, plat, rate, cfg in ((0.0, 0.0, 10.0, {}), (0.0, 0.0, 20.0, {}),
                                 (0.004, 0.02, 50.0, {"outer_rate_hz": 500.0}),
                                 (0.01, 0.05, 10.0, {"outer_rate_hz": 100.0, "inner_rate_hz": 500.0})):
        d = q.Disturbance(latency_s=lat, position_latency_s=plat, position_rate_hz=rate)
        cases.append(_hover(disturbance=d, config=q.SimConfig(max_time_s=12.0, **cfg)))
    verdicts = []
    for sc in cases:
        a = an.analyze(sc)
        if abs(a.pole_re_per_s) < RE_SKIP:
            continue
        verdicts.append((a.stable, _flight_settles(sc), a.pole_re_per_s))
    assert len(cases) - len(verdicts) == 2
    assert all(s == f for s, f, _ in verdicts), verdicts
    assert {s for s, _, _ in verdicts} == {True, False}


def test_mimo_loop_closed_form_is_the_batched_solve():
    """The loop broken at the four plant inputs by the hover model's closed form equals
    K·D(s)·(sI − A)⁻¹·B·E(s) by a batched solve (PD, LQR with drag at a yaw, SE(3) with a motor
    lag and latencies), with and without the delays."""
    cases = [q.Scenario(), q.Scenario(gains=q.LQRGains.preset("tuned"), trajectory=q.Hover(yaw_rad=0.7)),
             q.Scenario(gains=q.SE3Gains(), vehicle=q.Vehicle(motor_lag_per_s=30.0),
                        disturbance=q.Disturbance(latency_s=0.003, position_latency_s=0.02, position_rate_hz=50.0))]
    w = an.frequency_grid()
    s = 1j * w
    for sc in cases:
        parts, _, _ = an.parts._parts_of(sc, None, True)
        p, K, ctx = parts.pair, parts.K_law, parts.ctx
        G = np.linalg.solve(s[:, None, None] * np.eye(12) - p.A, np.broadcast_to(p.B, (len(s), 12, 4)))
        E = p.act / (p.tau * s[:, None] + 1.0)
        for delay in (True, False):
            D = np.ones((len(s), 12), complex)
            if delay:
                D[:, :6] = np.exp(-s * ctx.outer_delay_s)[:, None]
                D[:, 6:] = np.exp(-s * ctx.inner_delay_s)[:, None]
            want = ((K[None] * D[:, None, :]) @ G) * E[:, None, :]
            got = an.mimo_loop_at_input(p, K, ctx, w, delay=delay)
            np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-12 * np.abs(want).max())


def test_scalar_loop_functions_are_the_vectorised_ones():
    """The root finder's one-frequency loop functions (`_Parts.scalars`: Python complex arithmetic)
    equal the vectorised loops, with and without the delays, for the PD and the LQR."""
    w = np.logspace(-2, 4, 37)
    for sc in (q.Scenario(vehicle=q.Vehicle(motor_lag_per_s=30.0), disturbance=q.Disturbance(latency_s=0.003)),
               q.Scenario(gains=q.LQRGains.preset("tuned"), vehicle=q.Vehicle(motor_lag_per_s=30.0))):
        parts, _, _ = an.parts._parts_of(sc, None, True)
        assert parts.scalars is not None and set(parts.scalars) == set(parts.loops)
        for k, L in parts.loops.items():
            for delay in (True, False):
                want = L(1j * w, delay)
                got = np.array([parts.scalars[k](x, delay) for x in w])
                np.testing.assert_allclose(got, want, rtol=1e-12, atol=0.0)


def test_nelder_mead_is_scipys_step_for_step():
    """The μ bound's Nelder–Mead (`_nelder_mead`) returns exactly scipy.optimize.minimize's value,
    on the D-scaling objective and on a bumpy one, from nonzero and zero starts, to convergence and
    stopped by maxiter."""
    from scipy.optimize import minimize

    rng = np.random.default_rng(3)
    for trial in range(40):
        n = 2 + trial % 3
        M = rng.standard_normal((n, n)) + 1j * rng.standard_normal((n, n))

        def sigma(ld, M=M):
            dd = np.exp(np.concatenate(([0.0], ld)))
            return float(np.linalg.svd(dd[:, None] * M / dd[None, :], compute_uv=False)[0])

        def bumpy(z):
            return float(np.sum((z - 1.0) ** 2) + np.sin(5.0 * z).sum())

        x0 = rng.standard_normal(n - 1) * (trial % 4 != 0)
        for f, opts in ((sigma, {"xatol": 1e-4, "fatol": 1e-8, "maxiter": 60 * n}),
                        (bumpy, {"xatol": 1e-6, "fatol": 1e-10, "maxiter": 12})):
            want = minimize(f, x0, method="Nelder-Mead", options=opts).fun
            assert an.frequency._nelder_mead(f, x0, **opts) == want


def test_grid_values_are_the_loop_functions():
    """The loops on a grid with their common factors formed once (`_Parts.grid_values`) are the loop
    functions' values, bit for bit (the same operations), with and without the delays."""
    w = an.frequency_grid()
    for sc in (q.Scenario(vehicle=q.Vehicle(motor_lag_per_s=30.0), disturbance=q.Disturbance(latency_s=0.003)),
               q.Scenario(gains=q.SE3Gains()), q.Scenario(gains=q.LQRGains.preset("tuned"))):
        parts, _, _ = an.parts._parts_of(sc, None, True)
        assert parts.grid_values is not None
        for delay in (True, False):
            got = parts.grid_values(w, delay)
            for k, L in parts.loops.items():
                assert np.array_equal(got[k], L(1j * w, delay)), k


def test_lambda_max_is_eigvalsh_to_a_few_ulps():
    """The μ bound's largest eigenvalue of Hermitian matrices (`_lambda_max`: Jacobi rotations until
    the off-diagonal part is below half an ulp of the diagonal) agrees with np.linalg.eigvalsh to a
    few ulps: dense, nearly diagonal with a degenerate pair (the LQR's roll and pitch), exactly
    diagonal, zero; and the matrices still undone after max_sweeps are eigvalsh's."""
    rng = np.random.default_rng(5)
    X = rng.standard_normal((500, 4, 4)) + 1j * rng.standard_normal((500, 4, 4))
    X *= np.exp(rng.uniform(-3.0, 3.0, (500, 1, 4)))
    dense = np.conj(np.swapaxes(X, 1, 2)) @ X
    diag = np.zeros((500, 4, 4), complex)
    diag[:, range(4), range(4)] = rng.uniform(0.0, 1.0, (500, 4))
    diag[:, 1, 1] = diag[:, 2, 2]
    E = 1e-11 * (rng.standard_normal((500, 4, 4)) + 1j * rng.standard_normal((500, 4, 4)))
    near = diag + E + np.conj(np.swapaxes(E, 1, 2))
    for G in (dense, near, diag, np.zeros((3, 4, 4), complex), dense[:, :3, :3]):
        want = np.linalg.eigvalsh(G)[:, -1]
        np.testing.assert_allclose(an.frequency._lambda_max(G), want, rtol=1e-14, atol=1e-300)
    np.testing.assert_allclose(an.frequency._lambda_max(dense, max_sweeps=1), np.linalg.eigvalsh(dense)[:, -1],
                               rtol=1e-14)
    assert np.array_equal(an.frequency._lambda_max(diag), diag[:, range(4), range(4)].real.max(axis=1))


def test_mu_bound_of_a_diagonal_matrix_is_its_largest_entry():
    """Where S − I/2 is diagonal (the PD's decoupled channels) μ is max |M_ii|, with no scaling to
    search; a matrix off the diagonal by round-off gives the same bound to round-off."""
    rng = np.random.default_rng(2)
    M = np.zeros((50, 4, 4), complex)
    M[:, range(4), range(4)] = rng.standard_normal((50, 4)) + 1j * rng.standard_normal((50, 4))
    want = np.abs(np.diagonal(M, axis1=1, axis2=2)).max(axis=1)
    assert np.array_equal(an.frequency._mu_upper(M), want)
    near = M + 1e-18 * (rng.standard_normal((50, 4, 4)) + 1j * rng.standard_normal((50, 4, 4)))
    np.testing.assert_allclose(an.frequency._mu_upper(near), want, rtol=1e-12)
    mixed = np.concatenate([M[:25], near[25:]])
    np.testing.assert_allclose(an.frequency._mu_upper(mixed), want, rtol=1e-12)


def test_loop_gain_closed_form_and_its_fallback_agree_with_a_solve():
    """K·(sI − A)⁻¹·B by the hover closed form, by the batched-solve fallback (an A outside the hover
    form), on a grid, into a (16, N) array and at one frequency."""
    parts, _, _ = an.parts._parts_of(q.Scenario(gains=q.LQRGains.preset("tuned")), None, True)
    A, B, K = parts.pair.A, parts.pair.B, parts.K_law
    s = 1j * np.logspace(-1, 3, 50)
    for A_ in (A, A + np.diag(np.full(12, -1e-3))):  # the second is not of the hover form
        assert (an.linear._hover_terms(A_, B, K) is None) == (A_ is not A)
        want = K @ np.linalg.solve(s[:, None, None] * np.eye(12) - A_, np.broadcast_to(B, (len(s), 12, 4)))
        G0, G0_scalar = an.linear._loop_gain_fn(A_, B, K)
        np.testing.assert_allclose(G0(s), want, rtol=1e-9, atol=1e-12 * np.abs(want).max())
        out = G0(s, np.empty((16, len(s)), complex))
        np.testing.assert_allclose(out.T.reshape(-1, 4, 4), want, rtol=1e-9, atol=1e-12 * np.abs(want).max())
        np.testing.assert_allclose(np.array(G0_scalar(s[7])).reshape(4, 4), want[7], rtol=1e-9,
                                   atol=1e-12 * np.abs(want).max())


def test_simultaneous_disk_margin_of_decoupled_channels():
    """Where the loop at the plant input is diagonal (the PD's channels at hover) S = diag(1/(1 + L_ii))
    without an inverse: the same margins as through the inverse (an off-diagonal at round-off)."""
    parts, _, _ = an.parts._parts_of(q.Scenario(vehicle=q.Vehicle(motor_lag_per_s=30.0)), None, True)
    w = an.frequency_grid()
    Lw = an.mimo_loop_at_input(parts.pair, parts.K_law, parts.ctx, w)
    assert an.frequency._diagonal(Lw).all()
    got = an.simultaneous_disk_margin(Lw, w)
    coupled = Lw.copy()
    coupled[::2, 0, 1] = 1e-200  # not diagonal at every other frequency: the inverse there
    want = an.simultaneous_disk_margin(coupled, w)
    assert got["disk_w_rps"] == want["disk_w_rps"]
    assert got["disk_margin"] == pytest.approx(want["disk_margin"], rel=1e-12)
    assert got["per_input"] == pytest.approx(want["per_input"], rel=1e-12)
