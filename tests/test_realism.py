"""Realism: the plant the physics flies vs the model the controller believes in, checked against
closed forms and the independent reference integrator."""

from __future__ import annotations

import numpy as np
import pytest

import quadsim as q
from quadsim.simulation.reference import simulate_reference

HOVER = q.Hover(position_m=(0.0, 0.0, 1.0), duration_s=20.0)
LONG = q.SimConfig(max_time_s=20.0)


def hover(**kw) -> q.Result:
    return q.simulate(q.Scenario(trajectory=HOVER, config=LONG, **kw))


def test_heavier_plant_settles_below_the_reference_by_the_closed_form():
    """PD hover, plant 10 % heavier than the model: m_model(g + kp·e) = m_plant·g, so the vehicle
    settles e = (m_plant/m_model − 1)·g/kp_z below the reference: 0.0530 m for Table 1."""
    nominal = q.Vehicle()
    r = hover(vehicle=nominal.with_errors(mass_pct=10.0), controller_vehicle=nominal)
    expected = 0.1 * nominal.gravity_mps2 / q.PDGains().kp_pos[2]
    assert expected == pytest.approx(0.0530, abs=1e-4)
    assert 1.0 - r.pos_m[-1, 2] == pytest.approx(expected, rel=0.02)
    assert np.abs(r.pos_m[-1, :2]).max() < 1e-9 and np.abs(r.vel_mps[-1]).max() < 1e-6


def test_weaker_rotors_settle_by_the_thrust_ratio():
    """kF of the plant 10 % low: the delivered thrust is 0.9 × the commanded one, so
    0.9·m(g + kp·e) = m·g and e = (1/0.9 − 1)·g/kp_z."""
    nominal = q.Vehicle()
    r = hover(vehicle=nominal.with_errors(k_f_pct=-10.0), controller_vehicle=nominal)
    assert 1.0 - r.pos_m[-1, 2] == pytest.approx((1 / 0.9 - 1) * nominal.gravity_mps2 / 18.5, rel=0.02)


def test_a_perfect_model_is_the_plant_itself():
    nominal = q.Vehicle()
    a = q.simulate(q.Scenario())
    b = q.simulate(q.Scenario(controller_vehicle=q.Vehicle()))
    np.testing.assert_array_equal(a.pos_m, b.pos_m)
    assert q.Scenario(controller_vehicle=nominal).design_vehicle is nominal
    assert q.Scenario().design_vehicle == nominal


@pytest.mark.slow
def test_plant_model_mismatch_agrees_with_the_reference_integrator():
    nominal = q.Vehicle()
    plant = nominal.with_errors(mass_pct=8.0, inertia_pct=-15.0, k_f_pct=5.0, arm_pct=4.0)
    sc = q.Scenario(vehicle=plant, controller_vehicle=nominal)
    r = q.simulate(sc)
    ref = simulate_reference(sc)
    assert ref.status == r.status and ref.iterations == r.metrics.iterations
    assert np.linalg.norm(ref.pos_m - r.pos_m, axis=1).max() < 2e-4
    assert r.metrics.mse_m2 != q.simulate(q.Scenario()).metrics.mse_m2


def test_the_lqr_is_designed_on_the_model():
    nominal = q.Vehicle()
    heavy = nominal.with_errors(mass_pct=20.0)
    g = q.LQRGains.preset("tuned")
    sc = q.Scenario(gains=g, vehicle=heavy, controller_vehicle=nominal)
    from quadsim.simulation.packing import kernel_args

    np.testing.assert_array_equal(kernel_args(sc)["gains"], g.packed(nominal))
    assert not np.array_equal(kernel_args(sc)["gains"], g.packed(heavy))


@pytest.mark.parametrize("field", ["mass_pct", "inertia_pct", "k_f_pct", "arm_pct"])
def test_relative_errors_are_checked(field):
    with pytest.raises(ValueError, match=f"errors.{field}: must be > -100"):
        q.Vehicle().with_errors(**{field: -100.0})
    with pytest.raises(ValueError, match=f"errors.{field}"):
        q.Vehicle().with_errors(**{field: float("nan")})


# ---- wind, turbulence, noise, latency ---------------------------------------------------------------

from quadsim.model.disturbance import (  # noqa: E402
    Disturbance,
    Gust,
    Turbulence,
    analytic_autocorrelation,
    dryden_filters,
    frozen_airspeed,
    rng_stream,
)


def test_calm_world_reproduces_the_perfect_world_exactly():
    base = q.simulate(q.Scenario())
    calm = q.simulate(q.Scenario(disturbance=Disturbance(seed=123)))
    np.testing.assert_array_equal(calm.pos_m, base.pos_m)
    assert np.all(calm.wind_mps == 0.0)
    # and the perfect world is the one before the disturbance code: the report's diamond as it was
    assert base.metrics.iterations == 180 and base.metrics.mse_m2 == pytest.approx(0.012636348962573521, rel=1e-12)


def test_constant_wind_offsets_the_hover_by_the_drag_closed_form():
    """Report-PD hover in a constant 0.5 m/s wind along +x, drag D = 0.05 N·s/m on the velocity
    relative to the air: at rest, D·w = m·kp_x·x, so x = D·w/(m·kp_x) ≈ +0.135 m downwind."""
    veh = q.Vehicle()
    r = hover(disturbance=Disturbance(wind_mps=(0.5, 0.0, 0.0)))
    expected = veh.drag_Nspm[0] * 0.5 / (veh.mass_kg * q.PDGains().kp_pos[0])
    assert expected == pytest.approx(0.1346, abs=1e-4)
    assert r.pos_m[-1, 0] == pytest.approx(expected, rel=0.03)
    assert np.allclose(r.wind_mps, (0.5, 0.0, 0.0))


def test_gust_is_the_one_minus_cosine_bump():
    g = Gust(amplitude_mps=(0.0, 2.0, 0.0), start_s=1.0, length_s=0.5)
    r = q.simulate(q.Scenario(trajectory=HOVER, config=q.SimConfig(max_time_s=3.0), disturbance=Disturbance(gust=g)))
    t = r.t_s
    inside = (t >= 1.0) & (t <= 1.5)
    expected = np.where(inside, 2.0 * 0.5 * (1.0 - np.cos(2 * np.pi * (t - 1.0) / 0.5)), 0.0)
    np.testing.assert_allclose(r.wind_mps[:, 1], expected, atol=1e-12)
    assert r.wind_mps[:, 1].max() == pytest.approx(2.0, abs=1e-9)
    assert r.pos_m[150, 1] > 0.005  # the vehicle is blown along +y


def test_latency_delays_what_the_controller_sees_exactly():
    lat = q.simulate(q.Scenario(disturbance=Disturbance(latency_s=0.02)))
    from quadsim.kernel.rotation import euler_zxy_from_quat

    # with no noise, the measured view at sample n is the true state two samples (20 ms) earlier
    view = np.column_stack([lat.pos_m, lat.vel_mps, np.array([euler_zxy_from_quat(*qq) for qq in lat.quat_wb]),
                            lat.omega_b])
    np.testing.assert_allclose(lat.measured[2:], view[:-2], rtol=0, atol=1e-12)
    np.testing.assert_allclose(lat.measured[:2, :3], np.tile(lat.pos_m[0], (2, 1)), atol=1e-12)
    # 20 ms is too much for Table 1's stiff attitude loop (kp 1000/s²): it ends in a saturating limit cycle
    assert lat.metrics.rotor_limit_fraction > 0.3 and q.simulate(q.Scenario()).metrics.rotor_limit_fraction == 0.0


def test_sensor_noise_has_the_given_sigma_and_is_seeded():
    d = Disturbance(noise_pos_m=0.01, noise_att_rad=0.002, seed=7)
    sc = q.Scenario(trajectory=HOVER, config=q.SimConfig(max_time_s=20.0), disturbance=d)
    r = q.simulate(sc)
    from quadsim.kernel.rotation import euler_zxy_from_quat

    # the controller updates at every physics step, so each sample's measurement is a fresh draw
    e_pos = r.measured[:, 0:3] - r.pos_m
    e_att = r.measured[:, 6:9] - np.array([euler_zxy_from_quat(*qq) for qq in r.quat_wb])
    assert np.std(e_pos) == pytest.approx(0.01, rel=0.05) and abs(np.mean(e_pos)) < 0.001
    assert np.std(e_att) == pytest.approx(0.002, rel=0.05)
    np.testing.assert_array_equal(r.measured[:, 3:6], r.vel_mps)  # σ = 0: no noise there
    again = q.simulate(sc)
    np.testing.assert_array_equal(again.pos_m, r.pos_m)  # same seed, same run: identical
    other = q.simulate(sc, run_index=1)
    assert not np.array_equal(other.pos_m, r.pos_m)
    reseeded = q.simulate(sc.with_(disturbance=d.with_(seed=8)))
    assert not np.array_equal(reseeded.pos_m, r.pos_m)


def test_rng_streams_differ_per_seed_and_run():
    streams = {rng_stream(s, i) for s in range(20) for i in range(50)}
    assert len(streams) == 1000 and all(inc % 2 == 1 for _, inc in streams)
    from quadsim.kernel.rng import normals

    z = normals(rng_stream(0, 0), 400_000)
    assert abs(z.mean()) < 0.01 and z.std() == pytest.approx(1.0, abs=0.01)
    assert np.mean(z**4) == pytest.approx(3.0, abs=0.05)  # Gaussian kurtosis
    from scipy import stats

    assert stats.kstest(z, "norm").pvalue > 0.01  # the ziggurat's layers, wedges and tail together
    tail = np.mean(np.abs(z) > 3.442619855899)  # beyond the ziggurat's base: the tail method
    assert tail == pytest.approx(2 * stats.norm.sf(3.442619855899), rel=0.15)


def _long_turbulence(rate_hz: float, severity: str = "moderate", airspeed: float = 30.0):
    """A 3600 s hover in Dryden turbulence at physics rate rate_hz: the recorded wind samples."""
    t = Turbulence(severity, airspeed_mps=airspeed)
    cfg = q.SimConfig(physics_rate_hz=rate_hz, outer_rate_hz=rate_hz, inner_rate_hz=rate_hz, max_time_s=3600.0)
    sc = q.Scenario(trajectory=q.Hover(position_m=(0, 0, 1), duration_s=3600.0), config=cfg,
                    disturbance=Disturbance(turbulence=t, seed=11))
    r = q.simulate(sc)
    assert r.status == "timeout"
    sigma, length = t.sigma_and_scale(1.0)
    return r, sigma, length


@pytest.mark.slow
@pytest.mark.parametrize("rate_hz", [500.0, 2000.0])
def test_dryden_sigma_matches_the_spec_at_any_physics_rate(rate_hz):
    r, sigma, length = _long_turbulence(rate_hz)
    np.testing.assert_allclose(np.std(r.wind_mps, axis=0), sigma, rtol=0.05)
    assert np.abs(np.mean(r.wind_mps, axis=0)).max() < 0.1 * sigma.max()


@pytest.mark.slow
def test_dryden_autocorrelation_matches_the_analytic_form():
    r, sigma, length = _long_turbulence(1000.0)
    w = r.wind_mps - r.wind_mps.mean(axis=0)
    dt = r.scenario.config.sample_s
    lags = np.array([0.0, 0.25, 0.5, 1.0, 2.0]) * length[0] / 30.0  # in units of L_u/V
    for lag in lags:
        k = int(round(lag / dt))
        emp = np.mean(w[: len(w) - k] * w[k:], axis=0)
        ana = analytic_autocorrelation(sigma, length, 30.0, [k * dt])[0]
        assert np.all(np.abs(emp - ana) <= 0.06 * sigma**2), (lag, emp, ana)


def test_dryden_discretisation_is_exact_for_any_step():
    sigma, length = Turbulence("light").sigma_and_scale(1.0)
    for step in (0.001, 0.01, 0.1):
        ad, ld, c, p = dryden_filters(sigma, length, 5.0, step)
        # the stationary covariance is invariant under the discrete update, and gives σ² at the output
        np.testing.assert_allclose(ad @ p @ ad.T + ld @ ld.T, p, rtol=1e-9, atol=1e-14)
        np.testing.assert_allclose(np.diag(c @ p @ c.T), sigma**2, rtol=1e-9)


def test_dryden_spec_follows_mil_f_8785c_low_altitude():
    t = Turbulence("moderate")
    sigma, length = t.sigma_and_scale(3.048)  # 10 ft: the spec's floor
    w20 = 30 * 0.514444
    assert sigma[2] == pytest.approx(0.1 * w20)
    assert sigma[0] == pytest.approx(0.1 * w20 / (0.177 + 0.000823 * 10) ** 0.4)
    assert length[2] == pytest.approx(3.048) and length[0] == pytest.approx(10 / (0.177 + 0.00823) ** 1.2 * 0.3048)
    assert Turbulence("light", sigma_mps=(1, 2, 3), length_m=(4, 5, 6)).sigma_and_scale(1.0)[0].tolist() == [1, 2, 3]
    assert frozen_airspeed(Disturbance(turbulence=Turbulence(airspeed_mps=0.2)), q.Hover()) == 1.0  # the floor


def test_disturbance_fields_are_checked():
    with pytest.raises(ValueError, match="disturbance.noise_pos_m"):
        Disturbance(noise_pos_m=-1.0)
    with pytest.raises(ValueError, match="disturbance.turbulence.severity"):
        Turbulence("hurricane")
    with pytest.raises(ValueError, match="disturbance.latency_s: must be a whole number"):
        q.Scenario(disturbance=Disturbance(latency_s=0.0005))
    with pytest.raises(ValueError, match="disturbance.seed"):
        Disturbance(seed=-1)
    with pytest.raises(ValueError, match="disturbance.gust.length_s"):
        Gust(length_s=0.0)
    with pytest.raises(ValueError, match="disturbance: unknown .* for the presets"):
        Disturbance.preset("mars")


# ---- Monte-Carlo ------------------------------------------------------------------------------------

WINDY = Disturbance.preset("indoor").with_(turbulence=Turbulence("light"), seed=5)


def test_montecarlo_runs_are_the_seeded_single_runs_whatever_the_threads_and_batch():
    sc = q.Scenario(disturbance=WINDY)
    one = q.montecarlo(sc, runs=12, threads=1)
    two = q.montecarlo(sc, runs=12, threads=2)
    np.testing.assert_array_equal(one.mse_m2, two.mse_m2)
    np.testing.assert_array_equal(one.mse_m2, q.montecarlo(sc, runs=12, threads=5).mse_m2)  # more threads than cores
    assert len(set(one.mse_m2)) == 12  # every run its own stream
    from quadsim.simulation.batch import simulate_batch

    subset = simulate_batch(sc, run_indices=[9, 3])  # another batch composition and order
    assert subset.mse_m2.tolist() == [one.mse_m2[9], one.mse_m2[3]]
    assert q.simulate(sc, run_index=3).metrics == one.metrics[3]
    reseeded = q.montecarlo(sc, runs=12, seed=6)
    assert not np.any(reseeded.mse_m2 == one.mse_m2) and reseeded.seed == 6


def test_montecarlo_summary_and_kept_paths():
    sc = q.Scenario(disturbance=WINDY)
    mc = q.montecarlo(sc, runs=30, keep=2)
    s = mc.summary()
    mse = mc.mse_m2
    assert s["runs"] == 30 and s["seed"] == 5
    assert s["mse_m2_mean"] == pytest.approx(mse.mean()) and s["mse_m2_median"] == pytest.approx(np.median(mse))
    assert s["mse_m2_p95"] == pytest.approx(np.percentile(mse, 95)) and s["mse_m2_max"] == mse.max()
    assert s["success_rate"] == np.mean(mc.status == "reached_goal")
    assert s["n_reached_goal"] + s["n_diverged"] + s["n_timeout"] == 30
    assert sorted(mc.paths) == [0, 1] and mc.paths[1].metrics == mc.metrics[1]
    assert mc.mse_m2.min() > q.simulate(q.Scenario()).metrics.mse_m2  # the world costs tracking accuracy


def test_a_calm_montecarlo_is_the_perfect_run_every_time():
    mc = q.montecarlo(q.Scenario(), runs=4)
    assert np.all(mc.mse_m2 == q.simulate(q.Scenario()).metrics.mse_m2) and mc.success_rate == 1.0


def test_montecarlo_arguments_are_checked():
    with pytest.raises(ValueError, match="runs: expected an integer"):
        q.montecarlo(q.Scenario(), runs=0)
    with pytest.raises(ValueError, match="keep: at most runs"):
        q.montecarlo(q.Scenario(), runs=2, keep=3)


def test_actuate_turns_the_models_commands_into_the_plants_thrust_and_moments():
    """Hand-computed: the mixer of the model (arm L_m, kM/kF of the model, its limits) gives the
    commanded rotor thrusts f; the ESCs spin the rotors at ω = √(f/kF_model); the plant makes
    kF_plant·ω² per rotor and, with its own arm and kM/kF, the moments."""
    from quadsim.kernel.dynamics import actuate, mix

    model = q.Vehicle()
    plant = model.with_errors(mass_pct=5.0, k_f_pct=-10.0, arm_pct=4.0)
    u = (0.29, 1e-4, -2e-4, 3e-6)  # F [N], M1, M2, M3 [N·m], inside the rotor limits
    f_cmd, _, sat = mix(u, model.packed())
    assert not sat
    omega2 = np.asarray(f_cmd) / model.k_f
    f = plant.k_f * omega2
    L, gamma = plant.arm_length_m, plant.k_m / plant.k_f
    expected = (f.sum(), L * (f[1] - f[3]), L * (f[2] - f[0]), gamma * (f[0] - f[1] + f[2] - f[3]))
    thrust, wrench, sat2 = actuate(u, plant.packed(), model.packed(), False)
    np.testing.assert_allclose(thrust, f, rtol=1e-12)
    np.testing.assert_allclose(wrench, expected, rtol=1e-12, atol=1e-18)
    assert not sat2 and wrench[0] == pytest.approx(0.9 * 0.29, rel=1e-12)  # 10 % weaker rotors
    same = actuate(u, model.packed(), model.packed(), True)
    assert same[0] == tuple(f_cmd) and same[1] == mix(u, model.packed())[1]
