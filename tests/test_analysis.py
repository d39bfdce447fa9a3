"""quadsim.analysis: closed-form loop margins, python-control cross-checks, the delay margin, step
metrics, LQR and PD closed-loop poles (against eig and against the nonlinear simulator), parameter
errors, the Monte-Carlo companion, bad inputs, and the app's Analysis panel."""

from __future__ import annotations

import json
import math

import control
import numpy as np
import pytest
from scipy.optimize import brentq

import quadsim as q
from quadsim import analysis as an
from quadsim.simulation.metrics import step_metrics

T_HALF = 0.5e-3  # half a period of the default 1 kHz loops [s]


@pytest.fixture(scope="module")
def pd():
    return an.analyze(q.Scenario())


@pytest.fixture(scope="module")
def lqr():
    return an.analyze(q.Scenario(gains=q.LQRGains.preset("report")), drag=False)


def pd_closed_form(kp: float, kd: float) -> tuple[float, float]:
    """(ωc [rad/s], PM [deg]) of L = (kd·s + kp)/s²: ω⁴ = kd²ω² + kp², PM = atan(kd·ωc/kp)."""
    wc = math.sqrt((kd**2 + math.sqrt(kd**4 + 4.0 * kp**2)) / 2.0)
    return wc, math.degrees(math.atan(kd * wc / kp))


# ---- closed forms ---------------------------------------------------------------------------

def test_z_loop_closed_form(pd):
    wc, pm = pd_closed_form(18.5, 22.0)
    assert wc == pytest.approx(22.016, abs=5e-4) and pm == pytest.approx(87.81, abs=5e-3)
    z = pd.loops["z"]
    assert z.wc_rps_no_delay == pytest.approx(wc, rel=1e-10)
    assert z.pm_deg_no_delay == pytest.approx(pm, abs=1e-8)
    assert z.gm_db_no_delay == math.inf  # the phase never reaches −180° without the delay
    s = 1j * np.array([0.1, 3.0, 50.0])
    assert np.allclose(pd.loop_fn("z", delay=False)(s), (22.0 * s + 18.5) / s**2, rtol=1e-13)


def test_roll_pitch_loop_closed_form(pd):
    wc, pm = pd_closed_form(1000.0, 80.0)
    assert wc == pytest.approx(80.95, abs=5e-3) and pm == pytest.approx(81.22, abs=5e-3)
    for axis in ("roll", "pitch"):
        m = pd.loops[axis]
        assert m.wc_rps_no_delay == pytest.approx(wc, rel=1e-10)
        assert m.pm_deg_no_delay == pytest.approx(pm, abs=1e-8)
    wc, pm = pd_closed_form(300.0, 60.0)
    assert pd.loops["yaw"].wc_rps_no_delay == pytest.approx(wc, rel=1e-10)
    assert pd.loops["yaw"].pm_deg_no_delay == pytest.approx(pm, abs=1e-8)


def test_the_hold_delay_lowers_the_pm_by_wc_times_half_a_period(pd):
    for name in ("z", "roll", "pitch", "yaw"):
        m = pd.loops[name]
        assert m.wc_rps == pytest.approx(m.wc_rps_no_delay, rel=1e-12)  # a delay leaves |L| alone
        assert math.radians(m.pm_deg_no_delay - m.pm_deg) == pytest.approx(m.wc_rps * T_HALF, rel=1e-9)
        assert m.dm_s_no_delay - m.dm_s == pytest.approx(T_HALF, rel=1e-9)
    # slower loops: the outer rate's hold on the position paths (z), the inner rate's on attitude
    cfg = q.SimConfig(outer_rate_hz=100.0, inner_rate_hz=500.0)
    a = an.analyze(q.Scenario(config=cfg))
    for name, half in (("z", 0.5 / 100.0), ("roll", 0.5 / 500.0)):
        m = a.loops[name]
        assert m.delay_s == half
        assert math.radians(m.pm_deg_no_delay - m.pm_deg) == pytest.approx(m.wc_rps * half, rel=1e-9)
    assert a.settings["inner_delay_s"] == 1e-3 and a.settings["outer_delay_s"] == 5e-3


def test_x_y_loops_close_the_attitude_loop_inside(pd):
    a = an.analyze(q.Scenario(), drag=False)
    s = 1j * np.logspace(-1, 3, 9)
    t_att = 1000.0 / (s**2 + 80.0 * s + 1000.0)  # the derivative on the measurement: no zero
    assert np.allclose(a.loop_fn("x", delay=False)(s), (6.9 * s + 6.19) * t_att / s**2, rtol=1e-12)
    assert np.allclose(a.loop_fn("y", delay=False)(s), (7.0 * s + 9.0) * t_att / s**2, rtol=1e-12)
    d = 0.05 / 0.030  # with the plant's drag D/m
    assert np.allclose(pd.loop_fn("x", delay=False)(s), (6.9 * s + 6.19) * t_att / (s * (s + d)), rtol=1e-12)
    # with the delays: the position path held at the outer rate, the attitude loop at the inner one
    e = np.exp(-s * T_HALF)
    t_del = 1000.0 * e / (s**2 + e * (80.0 * s + 1000.0))
    assert np.allclose(a.loop_fn("x")(s), (6.9 * s + 6.19) * t_del / s**2, rtol=1e-12)


def test_margins_match_python_control_on_delay_free_loops(lqr):
    # the PD x loop (an upper gain margin) as a transfer function
    L = control.tf(np.polymul([6.9, 6.19], [1000.0]), np.polymul([1.0, 80.0, 1000.0], [1.0, 0.0, 0.0]))
    gm, pm, _, wpc, wgc, _ = control.stability_margins(L)
    m = an.margins(lambda s: np.asarray(L(s)))
    assert m["pm_deg"] == pytest.approx(pm, abs=1e-7) and m["wc_rps"] == pytest.approx(wgc, rel=1e-9)
    assert m["gm_db"] == pytest.approx(20 * math.log10(gm), abs=1e-7) and m["wpc_rps"] == pytest.approx(wpc, rel=1e-9)
    a = an.analyze(q.Scenario(), drag=False)
    assert a.loops["x"].pm_deg_no_delay == pytest.approx(pm, abs=1e-7)
    assert a.loops["x"].gm_db_no_delay == pytest.approx(20 * math.log10(gm), abs=1e-7)
    # the LQR channels, loop at a time, as state space: K_i (sI − A + B_o K_o)⁻¹ B_i
    for gains in (q.LQRGains.preset("tuned"), q.LQRGains.preset("report")):
        a = an.analyze(q.Scenario(gains=gains), drag=False)
        d = gains.design(q.Vehicle(), 0.0)
        for i, name in enumerate(an.LQR_LOOPS):
            o = [j for j in range(4) if j != i]
            sys = control.ss(d.A - d.B[:, o] @ d.K[o], d.B[:, [i]], d.K[[i]], 0.0)
            s = 1j * np.array([0.5, 20.0, 700.0])
            want = np.array([complex(sys(x)) for x in s])
            assert np.allclose(a.loop_fn(name, delay=False)(s), want, rtol=1e-9)
            gm, pm, _, _, wgc, _ = control.stability_margins(sys)
            m = a.loops[name]
            assert m.pm_deg_no_delay == pytest.approx(pm, abs=1e-6)
            assert m.wc_rps_no_delay == pytest.approx(wgc, rel=1e-8)
            assert m.gm_db_no_delay == pytest.approx(20 * math.log10(gm), abs=1e-6)


def test_a_delay_equal_to_the_delay_margin_puts_the_loop_on_the_boundary(pd):
    a = an.analyze(q.Scenario(gains=q.LQRGains.preset("tuned")))
    for res, names in ((pd, ("x", "z", "roll", "yaw")), (a, an.LQR_LOOPS)):
        for name in names:
            m = res.loops[name]
            assert 0.0 < m.dm_s < math.inf
            wc = m.wc_rps
            L = complex(res.loop_fn(name)(np.array([1j * wc]))[0])
            assert abs(L) == pytest.approx(1.0, abs=1e-9)
            assert abs(1.0 + L * np.exp(-1j * wc * m.dm_s)) < 1e-8, name
            assert m.dm_s == pytest.approx(math.radians(m.pm_deg) / wc, rel=1e-12)


def test_report_pd_has_comfortable_margins_and_no_warnings(pd):
    assert pd.warnings == ()
    for m in pd.loops.values():
        assert m.pm_deg > 45.0 and m.gm_db > 15.0
    assert pd.K is None and np.all(pd.poles.real < 0.0)
    json.dumps(pd.to_dict(), allow_nan=False)
    table = pd.format_table()
    assert all(name in table for name in an.PD_LOOPS)


def test_report_lqr_is_unstable_at_1_khz_and_says_so():
    a = an.analyze(q.Scenario(gains=q.LQRGains.preset("report")))
    assert a.loops["thrust"].pm_deg < 0.0
    for name in an.LQR_LOOPS:
        m = a.loops[name]
        assert m.pm_deg_no_delay == pytest.approx(90.0, abs=1.0)  # delay free: LQR's 60°+ guarantee
        assert m.dm_s_no_delay < 1e-4  # ... but it tolerates less than the 0.5 ms hold
        assert any(w.startswith(f"{name}: unstable at this control rate") for w in a.warnings)
    json.dumps(a.to_dict(), allow_nan=False)


# ---- poles ----------------------------------------------------------------------------------

def assert_same_poles(got, want, rtol=1e-7):
    assert len(got) == len(want)
    left = list(got)
    for p in want:
        k = int(np.argmin([abs(p - g) for g in left]))
        assert abs(p - left[k]) <= rtol * max(1.0, abs(p)), (p, left[k])
        left.pop(k)


def test_lqr_poles_are_eig_of_a_minus_bk_in_the_left_half_plane(lqr):
    gains = q.LQRGains.preset("report")
    d = gains.design(q.Vehicle(), 0.0)
    assert np.array_equal(lqr.K, d.K)
    want = np.linalg.eigvals(d.A - d.B @ d.K)
    assert_same_poles(lqr.poles, want)
    assert_same_poles(lqr.poles, d.eigenvalues)
    assert np.all(lqr.poles.real < 0.0)
    # with the plant's drag, the plant matrix differs from the design's
    a = an.analyze(q.Scenario(gains=gains))
    A = d.A.copy()
    A[3, 3] = A[4, 4] = -0.05 / 0.030
    assert_same_poles(a.poles, np.linalg.eigvals(A - d.B @ d.K))
    assert a.to_dict()["K"] == d.K.tolist() and len(a.to_dict()["poles"][0]) == 2


def test_pd_poles_are_the_roots_of_one_plus_the_loops(pd):
    """Each pole of the 12-state PD closed loop is a root of 1 + L for the x, y, z or yaw loop
    (delay free; the x and y loops contain their attitude loop)."""
    assert len(pd.poles) == 12
    fns = [pd.loop_fn(n, delay=False) for n in ("x", "y", "z", "yaw")]
    for p in pd.poles:
        s = np.array([p])
        assert min(abs(1.0 + f(s)[0]) / (1.0 + abs(f(s)[0])) for f in fns) < 1e-8, p


def test_motor_lag_and_parameter_errors_enter_the_loops(pd):
    nominal = q.Vehicle()
    lag = an.analyze(q.Scenario(vehicle=q.Vehicle(motor_lag_per_s=40.0)))
    s = 1j * np.array([1.0, 30.0, 200.0])
    assert np.allclose(lag.loop_fn("roll")(s), pd.loop_fn("roll")(s) / (s / 40.0 + 1.0), rtol=1e-12)
    assert np.allclose(lag.loop_fn("z")(s), pd.loop_fn("z")(s) / (s / 40.0 + 1.0), rtol=1e-12)
    assert len(lag.poles) == 16 and np.all(lag.poles.real < 0) and lag.settings["motor_tau_s"] == 1.0 / 40.0
    assert lag.loops["roll"].pm_deg < pd.loops["roll"].pm_deg
    plant = nominal.with_errors(mass_pct=20.0, inertia_pct=10.0, k_f_pct=-10.0, arm_pct=5.0)
    err = an.analyze(q.Scenario(vehicle=plant, controller_vehicle=nominal))
    assert np.allclose(err.loop_fn("z")(s), pd.loop_fn("z")(s) * 0.9 / 1.2, rtol=1e-12)
    assert np.allclose(err.loop_fn("roll")(s), pd.loop_fn("roll")(s) * 0.9 * 1.05 / 1.1, rtol=1e-12)
    assert np.allclose(err.loop_fn("yaw")(s), pd.loop_fn("yaw")(s) * 0.9 / 1.1, rtol=1e-12)
    # the latency adds to every path
    lat = an.analyze(q.Scenario(disturbance=q.Disturbance(latency_s=0.004)))
    m = lat.loops["roll"]
    assert m.delay_s == pytest.approx(0.0045)
    assert math.radians(m.pm_deg_no_delay - m.pm_deg) == pytest.approx(m.wc_rps * 0.0045, rel=1e-9)


# ---- step metrics ---------------------------------------------------------------------------

def second_order(t, zeta=0.5, wn=2.0):
    wd = wn * math.sqrt(1 - zeta**2)
    return 1.0 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / math.sqrt(1 - zeta**2) * np.sin(wd * t))


def test_step_metrics_of_the_second_order_step():
    zeta = 0.5
    t = np.arange(0.0, 12.0, 1e-3)
    m = step_metrics(t, second_order(t), y_from=0.0, y_to=1.0, t_step_s=0.0)
    assert m["overshoot_pct"] == pytest.approx(100 * math.exp(-math.pi * zeta / math.sqrt(1 - zeta**2)), abs=1e-3)
    assert m["overshoot_pct"] == pytest.approx(16.30, abs=0.01)
    t10 = brentq(lambda x: second_order(np.array([x]))[0] - 0.1, 0.0, 1.0)
    t90 = brentq(lambda x: second_order(np.array([x]))[0] - 0.9, 0.0, 1.5)
    assert m["rise_time_s"] == pytest.approx(t90 - t10, abs=1e-5)
    assert m["peak_time_s"] == pytest.approx(math.pi / (2.0 * math.sqrt(1 - zeta**2)), abs=1e-3)
    fine = np.arange(0.0, 8.0, 1e-5)
    outside = np.nonzero(np.abs(second_order(fine) - 1.0) > 0.02)[0]
    assert m["settling_time_s"] == pytest.approx(fine[outside[-1]], abs=1e-4)
    assert abs(m["steady_state_error"]) < 1e-4
    # the same step downwards, from 3 to 1 at t = 1 s, samples before the step ignored
    t2 = np.arange(0.0, 13.0, 1e-3)
    y2 = np.where(t2 < 1.0, 3.0, 3.0 - 2.0 * second_order(np.maximum(t2 - 1.0, 0.0)))
    m2 = step_metrics(t2, y2, y_from=3.0, y_to=1.0, t_step_s=1.0)
    for k in ("overshoot_pct", "rise_time_s", "settling_time_s", "peak_time_s"):
        assert m2[k] == pytest.approx(m[k], abs=2e-3), k
    assert abs(m2["steady_state_error"]) < 2e-4


def test_step_metrics_undefined_values_are_nan():
    t = np.linspace(0.0, 5.0, 501)
    osc = step_metrics(t, 1.0 - np.cos(3.0 * t), y_from=0.0, y_to=1.0, t_step_s=0.0)
    assert math.isnan(osc["settling_time_s"]) and osc["overshoot_pct"] == pytest.approx(100.0, abs=0.1)
    slow = step_metrics(t, 0.5 * (1 - np.exp(-t)), y_from=0.0, y_to=1.0, t_step_s=0.0)
    assert math.isnan(slow["rise_time_s"]) and math.isnan(slow["settling_time_s"])
    assert slow["overshoot_pct"] == 0.0 and math.isnan(slow["peak_time_s"])
    assert slow["steady_state_error"] == pytest.approx(0.5, abs=0.01)


# ---- the linear model against the simulator ------------------------------------------------

@pytest.mark.parametrize("axis", [2, 0])
def test_linear_pd_model_matches_the_simulator_on_a_small_step(pd, axis):
    to = [0.0, 0.0, 1.0]
    to[axis] += 0.01
    cfg = q.SimConfig(goal_pos_tol_m=1e-9, goal_vel_tol_mps=1e-9, max_time_s=8.0)  # never "reached"
    sc = q.Scenario(trajectory=q.Step(from_m=(0.0, 0.0, 1.0), to_m=tuple(to), step_time_s=0.2, duration_s=9.0),
                    config=cfg)
    r = q.simulate(sc)
    t = r.t_s
    ref = np.zeros((12, len(t)))
    ref[axis] = np.where(t >= 0.2, 0.01, 0.0)
    lin = control.forced_response(pd.closed_loop_ss(), t, ref).outputs[axis]
    y = r.pos_m[:, axis] - (1.0 if axis == 2 else 0.0)
    assert np.max(np.abs(y - lin)) < 0.01 * 0.01  # within 1 % of the step (0.35 % measured)
    ms = step_metrics(t, y, y_from=0.0, y_to=0.01, t_step_s=0.2)
    ml = step_metrics(t, lin, y_from=0.0, y_to=0.01, t_step_s=0.2)
    for k in ("rise_time_s", "settling_time_s"):
        assert math.isfinite(ml[k]) and ms[k] == pytest.approx(ml[k], rel=0.01), k


# ---- Monte-Carlo ----------------------------------------------------------------------------

def test_margins_under_errors_is_seeded_and_brackets_the_nominal(pd):
    sc = q.Scenario()
    e1 = an.margins_under_errors(sc, n=30, seed=3)
    e2 = an.margins_under_errors(sc, n=30, seed=3)
    assert np.array_equal(e1.errors_pct, e2.errors_pct) and e1.loops == e2.loops
    assert e1.errors_pct.shape == (30, 4) and np.all(e1.errors_pct[:, 3] == 0.0)  # arm error 0 by default
    for name, d in e1.loops.items():
        assert d["pm_deg_min"] <= d["pm_deg_p5"] <= np.max(e1.pm_deg[name])
        assert d["gm_db_min"] <= d["gm_db_p5"]
        assert np.min(e1.pm_deg[name]) <= pd.loops[name].pm_deg <= np.max(e1.pm_deg[name])  # brackets it
    # each draw is the analysis of that plant under the nominal model (an independent call)
    m, i, k, arm = e1.errors_pct[0]
    plant = sc.vehicle.with_errors(mass_pct=m, inertia_pct=i, k_f_pct=k, arm_pct=arm)
    one = an.analyze(q.Scenario(vehicle=plant, controller_vehicle=sc.vehicle))
    for name in e1.loops:
        assert e1.pm_deg[name][0] == pytest.approx(one.loops[name].pm_deg, rel=1e-9)
    zero = an.margins_under_errors(sc, n=3, mass_error=0.0, inertia_error=0.0, kf_error=0.0)
    for name, d in zero.loops.items():
        assert d["pm_deg_min"] == pytest.approx(pd.loops[name].pm_deg, abs=1e-9)
        assert d["gm_db_p5"] == pytest.approx(pd.loops[name].gm_db, abs=1e-9)
    json.dumps(e1.to_dict(), allow_nan=False)
    assert "roll" in e1.format_table()
    lq = an.margins_under_errors(q.Scenario(gains=q.LQRGains.preset("tuned")), n=5, seed=1)
    assert set(lq.loops) == set(an.LQR_LOOPS)


# ---- bad inputs -----------------------------------------------------------------------------

class _OtherGains:
    name = "mpc"


def test_bad_inputs_raise_value_error(pd):
    with pytest.raises(ValueError, match="scenario"):
        an.analyze("not a scenario")
    sc = q.Scenario()
    object.__setattr__(sc, "gains", _OtherGains())  # any controller without a registered analysis
    with pytest.raises(ValueError, match="analysis: no linear analysis for controller 'mpc'"):
        an.analyze(sc)
    with pytest.raises(ValueError, match="analysis: no linear analysis"):
        an.margins_under_errors(sc, n=2)
    with pytest.raises(ValueError, match="loop"):
        pd.bode("thrust")
    with pytest.raises(ValueError, match="n:"):
        an.margins_under_errors(q.Scenario(), n=0)
    with pytest.raises(ValueError, match="mass_error"):
        an.margins_under_errors(q.Scenario(), n=2, mass_error=-1.0)
    t = np.linspace(0.0, 1.0, 11)
    for kwargs, match in (({"y_to": 0.0}, "no step"), ({"t_step_s": 2.0}, "fewer than 2"),
                          ({"t_step_s": math.nan}, "finite")):
        args = {"y_from": 0.0, "y_to": 1.0, "t_step_s": 0.0, **kwargs}
        with pytest.raises(ValueError, match=match):
            step_metrics(t, t, **args)
    with pytest.raises(ValueError, match="length"):
        step_metrics(t, t[:-1], y_from=0.0, y_to=1.0, t_step_s=0.0)
    with pytest.raises(ValueError, match="increasing"):
        step_metrics(t[::-1], t, y_from=0.0, y_to=1.0, t_step_s=0.0)


def test_bode_is_the_loop_on_a_log_grid(pd):
    w, mag, ph = pd.bode("z")
    assert len(w) == len(mag) == len(ph) == an.W_POINTS and w[0] == pytest.approx(1e-2)
    k = int(np.argmin(np.abs(w - pd.loops["z"].wc_rps)))
    assert abs(mag[k]) < 0.1 and ph[k] == pytest.approx(pd.loops["z"].pm_deg - 180.0, abs=0.5)
    assert -270.0 < ph[0] <= 90.0 and np.all(np.abs(np.diff(ph)) < 90.0)  # unwrapped
    w2, mag2, _ = pd.bode("roll", np.array([1.0, 10.0]), delay=False)
    assert np.allclose(mag2, 20 * np.log10(np.abs((80j * w2 + 1000.0) / (1j * w2) ** 2)))


# ---- the app panel --------------------------------------------------------------------------

def test_analysis_panel_shows_switches_and_clears(pd):
    viser = pytest.importorskip("viser")
    from quadsim_app.analysis import AnalysisPanel

    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        panel = AnalysisPanel(server.gui)
        panel.show(pd)
        assert "| z |" in panel.table.content and panel.loop.options == an.PD_LOOPS
        assert panel.warning.visible is False
        before = np.array(panel.magnitude.data[1])
        panel.loop.value = "roll"
        after = np.array(panel.magnitude.data[1])
        assert len({len(a) for a in panel.magnitude.data}) == 1 and not np.array_equal(before, after)
        assert len({len(a) for a in panel.poles.data}) == 1
        lq = an.analyze(q.Scenario(gains=q.LQRGains.preset("report")))
        panel.show(lq)
        assert panel.loop.options == an.LQR_LOOPS and panel.warning.visible
        panel.loop.value = "M3"
        panel.show_error("analysis: no linear analysis for controller 'mpc'")
        assert "mpc" in panel.warning.content
        panel.clear()
        panel.show(pd)
    finally:
        server.stop()


@pytest.mark.slow
def test_se3_hover_linearisation_is_the_compiled_laws_jacobian():
    """The SE(3) analysis's linear law K_law (u = K·(q_des − q)) equals the central-difference
    Jacobian of the compiled se3_law at hover, in the report's 12-state (p, v, Z-X-Y angles, ω);
    and the law runs at the inner rate, so with a slower outer rate only the PD's position path
    carries the outer loop's hold."""
    from quadsim.kernel.rotation import euler_zxy_to_rot, rot_to_quat
    from quadsim.kernel.se3_law import se3_law

    veh, g = q.Vehicle(), q.default_gains("se3")
    hover = q.Hover(position_m=(0.0, 0.0, 1.0))
    ref = hover.evaluate(np.zeros(1)).packed()

    def u(x):
        quat = rot_to_quat(euler_zxy_to_rot(*x[6:9]))
        m = (*(x[0:3] + np.array([0.0, 0.0, 1.0])), *x[3:6], *quat, *x[9:12])
        return np.array(se3_law(ref, 0, m, g.packed(), veh.packed()))

    h = 1e-7
    J = np.column_stack([(u(e) - u(-e)) / (2 * h) for e in h * np.eye(12)])
    K = an.analyze(q.Scenario(gains=g, trajectory=hover)).K_law
    np.testing.assert_allclose(-J, K, atol=1e-7 * np.abs(K).max())
    cfg = q.SimConfig(outer_rate_hz=100.0)
    se3 = an.analyze(q.Scenario(gains=g, trajectory=hover, config=cfg))
    pd = an.analyze(q.Scenario(gains=q.PDGains(kp_pos=g.kx, kd_pos=g.kv, kp_att=g.kr, kd_att=g.kw),
                               trajectory=hover, config=cfg))
    assert se3.loops["x"].pm_deg > pd.loops["x"].pm_deg + 1.0  # 0.5 ms of hold, not the PD's 5 ms
    assert se3.loops["roll"].pm_deg == pytest.approx(pd.loops["roll"].pm_deg, rel=1e-12)


# ---- pinned numbers ---------------------------------------------------------------------------

def test_pinned_analyses_are_unchanged():
    """Every output recorded in tests/data/analysis_pinned.json (tests/analysis_pins.py: the
    benchmark's four scenarios, the CLI's PD and SE(3) at motor lags 13.9 and 7.36 1/s, the lifted
    multirate, latency, identified-vehicle, no-drag and parameter-error paths; the margins under
    errors and the tuner's constraint check) is computed again: every bit where the numerics
    fingerprint is the recorded one; elsewhere each number within the tolerance measured from nudged
    re-analyses (tests/numerics.py), poles and crossovers order-free, booleans, strings and the
    inf / nan distinction exactly. The CLI's JSON is analyze's, bit for bit, in either mode."""
    import analysis_pins as pins
    import numerics

    recorded = json.loads(pins.PATH.read_text(encoding="utf-8"))
    mode, differ = numerics.pin_mode(recorded["environment"])
    for name, args in pins.CLI_CASES.items():
        assert pins.cli_json(args) == json.loads(json.dumps(pins.cases()[f"cli/{name}"][1](pins.cli_scenario(args))))
    if mode == "bit-exact":
        today = pins.compute()
        numerics.report("pinned analyses", mode, f"{sum(len(v) for v in today.values())} records, every bit")
        assert today == {k: v for k, v in recorded.items() if k != "environment"}
        return
    bad, worst, where, n = [], 0.0, "", 0
    for key, (sc, fn) in pins.cases().items():
        section, name = key.split("/", 1)
        got, spread = numerics.spread_of(lambda s, sc=sc, fn=fn: json.loads(json.dumps(fn(s or sc))),
                                         lambda rng, sc=sc: numerics.nudge_scenario(sc, rng), sets=pins.SETS,
                                         probes=5)
        c = numerics.compare(got, recorded[section][name], spread, sets=pins.SETS)
        bad += [f"{key}{m}" for m in c.mismatches]
        n += c.compared
        if c.worst > worst:
            worst, where = c.worst, f"{key}{c.worst_at}"
    numerics.report("pinned analyses", mode, f"{n} numbers, worst |Δ|/tolerance {worst:.2g} at {where} "
                    f"(fingerprint differs in {', '.join(differ)})")
    assert not bad, "\n".join(bad[:40])


def test_loop_margins_are_analyzes_numbers():
    """`loop_margins` (what the tuner's constraints read) gives exactly the numbers of `analyze`:
    per loop disk_margin, dm_s, delay_s, pm_deg, gm_db, and the sampled closed loop's stability."""
    for sc in (q.Scenario(), q.Scenario(gains=q.LQRGains.preset("tuned")),
               q.Scenario(gains=q.SE3Gains(), vehicle=q.Vehicle(motor_lag_per_s=13.9)),
               q.Scenario(disturbance=q.Disturbance(latency_s=0.01, position_latency_s=0.05, position_rate_hz=10.0),
                          config=q.SimConfig(outer_rate_hz=100.0, inner_rate_hz=500.0))):
        a, m = an.analyze(sc), an.loop_margins(sc)
        assert m.controller == a.controller and list(m.loops) == list(a.loops)
        assert (m.stable, m.max_abs_pole_z, m.pole_re_per_s) == (a.stable, a.max_abs_pole_z, a.pole_re_per_s)
        for k, d in m.loops.items():
            assert d == {f: getattr(a.loops[k], f) for f in ("disk_margin", "dm_s", "delay_s", "pm_deg", "gm_db")}
        assert json.loads(json.dumps(m.to_dict(), allow_nan=False))["stable"] == a.stable
    with pytest.raises(ValueError, match="no linear analysis"):
        an.loop_margins(q.Scenario(gains=q.default_gains("mellinger"), vehicle=q.Vehicle.preset("cf2x_L250")))
