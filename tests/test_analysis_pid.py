"""The firmware PID cascade's linear analysis (quadsim.analysis.firmware_pid) against independent
truth: a discrete integrator's margins in closed form; the rate and attitude loops against the
plant's zero-order-hold transfer function (scipy's cont2discrete) and pid.c's PID written as
z-transforms; the linear model's flight from an offset against the kernel's nonlinear flight;
and the gain margins against the sampled closed loop and the kernel, which go unstable where
the margin says."""

import dataclasses
import math

import numpy as np
import pytest
from scipy.signal import cont2discrete

import quadsim as q
from quadsim.analysis import analyze, loop_margins
from quadsim.analysis.firmware_pid import LOOPS, _discrete_margins, command_wrench, nyquist_rps, step_response
from quadsim.analysis.linear import motor_tau_s
from quadsim.model.config import SimConfig
from quadsim.model.controllers import FirmwarePIDGains
from quadsim.model.trajectories import make_trajectory

DEG = 180.0 / math.pi
CFG = SimConfig(outer_rate_hz=100.0, inner_rate_hz=500.0, max_time_s=12.0)


def scenario(vehicle="cf2x_L250", gains=None, start=(0.0, 0.0, 1.0), duration_s=5.0, disturbance=None):
    v = q.Vehicle.preset(vehicle)
    g = FirmwarePIDGains.preset(f"firmware-{vehicle}") if gains is None else gains
    return q.Scenario(trajectory=make_trajectory("hover", duration_s=duration_s), gains=g, vehicle=v, config=CFG,
                      start_m=start, disturbance=disturbance or q.Disturbance())


# the indoor world's measurement timing without its noise: IMU 1 ms late, motion capture at 100 Hz, 11 ms late
MOCAP = q.Disturbance(latency_s=0.001, position_latency_s=0.011, position_rate_hz=100.0)


def hover_pwm(v):
    """The thrust command that carries the weight: m·g/(4·f_max)·65535 [PWM]."""
    return v.mass_kg * v.gravity_mps2 / command_wrench(v)[0, 0]


def test_a_discrete_integrators_margins_are_its_closed_forms():
    """L(z) = K·T/(z − 1): |L| = K·T/(2 sin(ωT/2)) is 1 at ωc = (2/T)·asin(K·T/2), where its phase
    −(90° + ωc·T/2) leaves PM = 90° − ωc·T/2 [deg]; at Nyquist L = −K·T/2 is real: GM = 20·log10(2/(K·T))."""
    T, K = 0.01, 30.0
    m = _discrete_margins(lambda s: K * T / (np.exp(np.asarray(s) * T) - 1.0), T)
    wc = 2.0 / T * math.asin(K * T / 2.0)
    assert m["wc_rps"] == pytest.approx(wc, rel=1e-9)
    assert m["pm_deg"] == pytest.approx(90.0 - math.degrees(wc * T / 2.0), rel=1e-9)
    assert m["gm_db"] == pytest.approx(20.0 * math.log10(2.0 / (K * T)), rel=1e-9)
    assert m["wpc_rps"] == pytest.approx(nyquist_rps(T))


def _pid_z(kp, ki, kd, T, z):
    """pid.c's feedback path as a z-transform (unfiltered): kp + ki·T/(1 − z⁻¹) + kd·(1 − z⁻¹)/T."""
    return kp + ki * T / (1.0 - 1.0 / z) + kd * (1.0 - 1.0 / z) / T


def test_the_rate_and_attitude_loops_are_the_zoh_plant_and_the_pid_as_z_transforms():
    """Roll on cf2x_L250 in calm air (no latency): the command c makes M1 = w·c through the motor lag
    τ, ṗ = M1/Ixx, measured p·180/π deg/s: P_rate(s) = w·DEG/(Ixx·s·(τs + 1)), P_att = P_rate/s; each
    discretised with a zero-order hold at 500 Hz (scipy). Then L_rate = C_rate·P_rate and
    L_att = C_att·C_rate,sp·P_att/(1 + C_rate·P_rate), C_rate,sp the rate PID's setpoint path
    kp + ki·T/(1 − z⁻¹) + kff."""
    sc = scenario()
    a = analyze(sc)
    v, g = sc.vehicle, sc.gains
    w_cmd, Ixx, tau, T = command_wrench(v)[1, 1], v.inertia_kgm2[0], motor_tau_s(v), 1.0 / 500.0
    num = [w_cmd * DEG / Ixx]

    def zoh(den):
        nd, dd, _ = cont2discrete((num, den), T, method="zoh")
        return lambda z: np.polyval(np.ravel(nd), z) / np.polyval(dd, z)

    p_rate, p_att = zoh([tau, 1.0, 0.0]), zoh([tau, 1.0, 0.0, 0.0])
    kp, ki, kd, kff = g.pid("rate", 0)[:4]
    ap, ai, ad = g.pid("att", 0)[:3]
    w = np.array([0.3, 3.0, 30.0, 300.0, 1500.0])
    z = np.exp(1j * w * T)
    c_rate = _pid_z(kp, ki, kd, T, z)
    want_rate = c_rate * p_rate(z)
    want_att = _pid_z(ap, ai, ad, T, z) * (c_rate - kd * (1.0 - 1.0 / z) / T + kff) * p_att(z) / (1.0 + want_rate)
    # the polynomial form loses digits near Nyquist, where |L_att| ~ 1e-6 is a difference of terms
    # of order 1 (7e-7 relative seen): a wrong sign, factor, hold or rate would be of order 1
    np.testing.assert_allclose(a.loop_fn("rate_roll")(1j * w), want_rate, rtol=1e-7)
    np.testing.assert_allclose(a.loop_fn("att_roll")(1j * w), want_att, rtol=1e-5)


def test_every_loop_is_named_stable_and_ends_at_its_nyquist_frequency():
    a = analyze(scenario())
    assert tuple(a.loops) == LOOPS and a.controller == "pid" and a.stable and a.K is None
    assert a.max_abs_pole_z < 1.0 and a.pole_re_per_s < 0.0 and a.sampled["period_s"] == pytest.approx(0.01)
    for name, m in a.loops.items():
        top = nyquist_rps(1 / 500 if name.startswith(("rate", "att")) else 1 / 100)
        assert a.w_max[name] == pytest.approx(top)
        w, _, _ = a.bode(name)
        assert w[-1] == pytest.approx(top)
        assert 0.0 < m.pm_deg < 180.0 and m.gm_db > 0.0 and 0.0 < m.disk_margin < 2.0, name
    # the firmware's rate loop on its own identified rotors: ~27° of phase at its ~29 rad/s crossover
    assert a.loops["rate_roll"].pm_deg == pytest.approx(26.7, abs=0.1)
    assert any("rate_roll: phase margin" in w for w in a.warnings)
    m = loop_margins(scenario())
    assert m.stable == a.stable and all(m.loops[k]["gm_db"] == a.loops[k].gm_db for k in LOOPS)
    with pytest.raises(ValueError, match="discrete law"):
        a.closed_loop_ss()


@pytest.mark.parametrize("vehicle, disturbance", [("cf2x_L250", None), ("cf21B_500", None), ("cf21B_500", MOCAP)])
def test_the_linear_model_flies_as_the_kernel_from_an_offset(vehicle, disturbance):
    """From hover 5, −3, 2 cm off its setpoint, thrust base at the hover thrust (so the start is an
    equilibrium but for the offset), with the true state or behind motion capture's latencies:
    x and y within 1 % of their excursion. z within 1 % on the cf21B_500, within 7 % on the
    cf2x_L250, whose rotors spin up at 7.4 1/s and down at 9.3 1/s (the linear model's one lag is
    their mean, exact only for symmetric excursions, as x and y command them: one rotor pair up,
    the other down)."""
    v = q.Vehicle.preset(vehicle)
    g = dataclasses.replace(FirmwarePIDGains.preset(f"firmware-{vehicle}"), thrust_base=hover_pwm(v))
    off = np.array([0.05, -0.03, 0.02])
    sc = scenario(vehicle, g, start=tuple(off + [0.0, 0.0, 1.0]), disturbance=disturbance)
    r = q.simulate(sc)
    t, lin = step_response(sc, off, 5.0)
    k = np.searchsorted(r.t_s, t[t <= r.t_s[-1]])
    assert len(k) > 400 and np.allclose(r.t_s[k], t[:len(k)])
    err = np.abs(r.pos_m[k] - [0.0, 0.0, 1.0] - lin[:len(k)]).max(axis=0) / np.ptp(lin, axis=0)
    assert err[0] < 0.01 and err[1] < 0.01, err
    assert err[2] < (0.01 if vehicle == "cf21B_500" else 0.07), err


def test_the_cold_start_sink_is_the_thrust_base_below_hover():
    """The firmware's defaults on cf2x_L250: thrust base 36000 PWM where hover needs 42.7k, so from
    rest the vehicle sinks until the z velocity PID's integral carries the rest; the linear model
    flies the same sink (its depth within 5 %)."""
    sc = scenario()
    r = q.simulate(sc)
    t, lin = step_response(sc, (0.0, 0.0, 0.0), 5.0)
    sink_kernel, sink_linear = 1.0 - r.pos_m[:, 2].min(), -lin[:, 2].min()
    assert 0.05 < sink_linear and sink_kernel == pytest.approx(sink_linear, rel=0.05)


@pytest.mark.parametrize("loop", ["pos_x", "pos_z"])
def test_the_outermost_loops_gain_margin_is_where_the_flight_goes_unstable(loop):
    """Scaling the position PID of an axis (kp, ki, kd) by k scales its loop gain by k: the sampled
    closed loop is stable 3 % below 10^(GM/20) and unstable 3 % above; the kernel's flight from an
    offset settles at 0.8× and grows at 1.25×."""
    axis = "xyz".index(loop[-1])
    sc = scenario("cf21B_500", start=(0.02, 0.0, 1.0), duration_s=10.0)
    k = 10.0 ** (analyze(sc).loops[loop].gm_db / 20.0)

    def scaled(f):
        rep = {}
        for name in ("pos_kp", "pos_ki", "pos_kd"):
            vals = list(getattr(sc.gains, name))
            vals[axis] *= f * k
            rep[name] = tuple(vals)
        return dataclasses.replace(sc, gains=dataclasses.replace(sc.gains, **rep))

    assert analyze(scaled(0.97)).stable and not analyze(scaled(1.03)).stable
    calm, grow = (np.abs(q.simulate(scaled(f)).pos_m[-100:] - [0.0, 0.0, 1.0]).max() for f in (0.8, 1.25))
    assert calm < 0.02 < 0.05 < grow, (calm, grow)
