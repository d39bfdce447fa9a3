"""The whole loop: the report's table, termination, divergence, metrics, batch and compiled/plain
equality, and the distance to a tight continuous-control solve_ivp run."""

import json
import math
import os
import re
import subprocess
import sys

import numpy as np
import pytest

import quadsim as q
from quadsim.files import CSV_COLUMNS, result_table
from quadsim.kernel.rotation import euler_zxy_from_quat
from quadsim.simulation.batch import simulate_batch
from quadsim.simulation.metrics import mse_from_series
from quadsim.simulation.reference import simulate_reference
from quadsim.studies.report import case_scenario

REPORT_START = dict(start=(0.0, 0.0, 0.0), stop=(1.0, 0.0, 0.0))


def run(ctrl, preset, traj, start=None, stop=None, **kw):
    return q.simulate(case_scenario(ctrl, preset, traj, start, stop, **kw))


@pytest.fixture(scope="module")
def pd_diamond():
    return run("pd", "report", "diamond", **REPORT_START)


def test_report_pd_diamond(pd_diamond):
    m = pd_diamond.metrics
    assert (m.iterations, m.status) == (180, "reached_goal")
    assert m.flight_time_s == pytest.approx(9.0)
    assert m.mse_m2 == pytest.approx(0.0126, rel=0.03)


def test_report_pd_circle_with_the_diamonds_start_and_stop():
    m = run("pd", "report", "circle", **REPORT_START).metrics
    assert (m.iterations, m.status) == (600, "timeout")
    assert m.mse_m2 == pytest.approx(0.0280, rel=0.03)


def test_pd_circle_from_its_own_start():
    m = run("pd", "report", "circle").metrics
    assert (m.iterations, m.status) == (157, "reached_goal")
    assert m.mse_m2 == pytest.approx(0.0156, rel=0.03)


@pytest.mark.parametrize("traj", ["diamond", "circle"])
def test_report_lqr_runs_to_the_end_bounded(traj):
    r = run("lqr", "report", traj)
    assert r.status != "diverged"
    assert np.all(np.isfinite(r.pos_m)) and r.metrics.max_error_m < 3.0  # bounded (a relay: ~1.5 m)
    assert r.metrics.rotor_limit_fraction > 0.9  # the gains are far beyond what the rotors give


def test_report_lqr_diverges_with_the_course_yaw_shortcut():
    """Why yaw goes through the rotors by default: the unclamped yaw moment of Table 2's gains."""
    r = run("lqr", "report", "diamond", vehicle=q.Vehicle(yaw_through_rotors=False))
    assert r.status == "diverged" and r.metrics.flight_time_s < 0.1
    assert not np.all(np.isfinite(r.final_state))  # the state itself blew up
    assert r.failure == "non-finite"
    assert r.reason == "diverged at t = 0.01 s: non-finite state (numerical blow-up)"


def test_course_yaw_shortcut_leaves_the_pd_runs_unchanged(pd_diamond):
    r = run("pd", "report", "diamond", vehicle=q.Vehicle(yaw_through_rotors=False), **REPORT_START)
    assert r.metrics.iterations == 180
    np.testing.assert_allclose(r.pos_m, pd_diamond.pos_m, atol=1e-12)


@pytest.mark.parametrize("traj,start,stop", [("diamond", None, None), ("circle", None, None),
                                             ("circle", (0.0, 0.0, 0.0), (1.0, 0.0, 0.0))])
def test_tuned_lqr_beats_pd_without_chatter(traj, start, stop):
    lqr = run("lqr", "tuned", traj, start, stop).metrics
    pd = run("pd", "report", traj, start, stop).metrics
    assert lqr.status == pd.status
    assert lqr.mse_m2 <= pd.mse_m2
    # rotors off their limits; from a 1 m start offset only during the first ~0.1 s
    assert lqr.rotor_limit_fraction <= (0.0 if start is None else 0.01)


def test_metrics_agree_with_the_time_series(pd_diamond):
    r, m = pd_diamond, pd_diamond.metrics
    assert len(r.t_s) == m.n_samples == 5 * m.iterations == 900
    assert m.mse_m2 == pytest.approx(mse_from_series(r.pos_m, r.ref.pos_m), rel=1e-12)
    np.testing.assert_allclose(m.mse_axis_m2, np.mean(r.error_m**2, axis=0), rtol=1e-12)
    assert m.rmse_m == pytest.approx(math.sqrt(m.mse_m2))
    assert m.max_error_m == pytest.approx(np.linalg.norm(r.error_m, axis=1).max())
    # reached goal means the final state passes the goal test ...
    stop = np.array(r.scenario.stop)
    assert np.linalg.norm(r.final_state[0:3] - stop) < 0.05 and np.linalg.norm(r.final_state[3:6]) < 0.05
    assert m.goal_distance_m == pytest.approx(np.linalg.norm(r.final_state[0:3] - stop))
    # ... and the state after iteration 179 (the first sample of iteration 180) did not
    x179 = np.concatenate([r.pos_m[895], r.vel_mps[895]])
    assert np.linalg.norm(x179[0:3] - stop) >= 0.05 or np.linalg.norm(x179[3:6]) >= 0.05
    # the Euler angles of the samples are those of the stored quaternions (Z-X-Y, report eq. 5)
    for k in (0, 123, 450, 899):
        np.testing.assert_allclose(r.euler_rad[k], euler_zxy_from_quat(*r.quat_wb[k]), atol=1e-15)
    assert np.abs(r.euler_rad[:, 0]).max() > 0.2  # the diamond's sideways legs need real roll
    # thrusts within limits and the wrench their sum
    lo, hi = r.scenario.vehicle.rotor_thrust_limits_N
    assert np.all(r.rotor_thrust_N >= lo - 1e-15) and np.all(r.rotor_thrust_N <= hi + 1e-15)
    np.testing.assert_allclose(r.wrench[:, 0], r.rotor_thrust_N.sum(axis=1), rtol=1e-12)
    assert result_table(r).shape == (900, len(CSV_COLUMNS))


def _extrema(s):
    """Indices where the slope of s changes sign (a plain local-extremum test, no hysteresis)."""
    d = np.diff(s)
    return np.where(np.sign(d[1:]) * np.sign(d[:-1]) < 0)[0] + 1


def test_divergence_is_detected_and_keeps_the_partial_result():
    gains = q.PDGains(kp_pos=(60.0, 60.0, 18.5), kd_pos=(0.0, 0.0, 22.0))  # undamped, fast: unstable
    r = q.simulate(q.Scenario(gains=gains, config=q.SimConfig(diverge_error_m=0.5)))
    assert r.status == "diverged"
    assert 0 < len(r.t_s) < 900 and np.linalg.norm(r.error_m, axis=1).max() <= 0.5
    assert r.metrics.flight_time_s < 9.0
    # how: a growing oscillation of the y error (the undamped lateral loop), rotors mostly within limits
    assert r.failure == "oscillation"
    m = re.fullmatch(r"diverged at t = (\S+) s: growing oscillation \(y error peaks (\S+) → (\S+) m, "
                     r"period ≈ (\S+) s\); the tracking error then passed the 0.5 m bound", r.reason)
    assert m, r.reason
    assert float(m.group(1)) == pytest.approx(r.metrics.n_samples * 0.01)
    assert np.mean(r.rotor_saturated[-100:]) < 0.5
    # independent check on the samples: the last lateral swings grow, at the stated period
    ey = r.error_m[:, 1]
    ext = _extrema(ey)
    ext = ext[np.abs(ey[ext]) > 0.01]  # the real swings, not sample wiggles
    swings = np.abs(np.diff(ey[ext]))[-3:]
    assert np.all(swings[1:] >= 1.2 * swings[:-1])
    assert float(m.group(3)) > 3 * float(m.group(2))
    zero = np.where(np.sign(ey[1:]) != np.sign(ey[:-1]))[0]
    tz = r.t_s[zero[zero > 100]]  # zero crossings after the first second: two per period
    assert float(m.group(4)) == pytest.approx(2 * np.mean(np.diff(tz)), rel=0.2)


def test_a_relay_lqr_on_a_9_m_step_diverges_saturated():
    """Table 2's LQR asks for ~7e3 N/m: a 9 m step drives every rotor to a limit, and it overshoots."""
    r = q.simulate(q.Scenario(trajectory=q.Step(to_m=(9.0, 0.0, 0.0), step_time_s=1.0), gains=q.LQRGains()))
    assert r.status == "diverged" and r.failure == "saturated"
    m = re.fullmatch(r"diverged at t = (\S+) s: rotors saturated \(at a limit in (\d+) % of the last second's "
                     r"samples\): the gains ask for more than the rotors can give; the tracking error then passed "
                     r"the 10 m bound", r.reason)
    assert m, r.reason
    # independent of the kernel's flag: samples with a rotor thrust at its bound in the last second
    lo, hi = r.scenario.vehicle.rotor_thrust_limits_N
    f = r.rotor_thrust_N[-100:]
    at_limit = np.any((np.abs(f - lo) < 1e-12) | (np.abs(f - hi) < 1e-12), axis=1)
    assert int(m.group(2)) == round(100 * np.mean(at_limit)) and np.mean(at_limit) >= 0.5
    assert np.linalg.norm(r.error_m[-1]) > 9.0  # it did leave through the bound, not through NaN


def test_no_position_feedback_on_x_drifts_out_of_the_bound():
    """x gains 0: the feedforward alone flies a 20 m diamond, drag holds the vehicle back, the x error
    grows steadily (no oscillation, rotors within limits) until it passes 10 m."""
    gains = q.PDGains(kp_pos=(0.0, 9.0, 18.5), kd_pos=(0.0, 7.0, 22.0))
    r = q.simulate(q.Scenario(trajectory=q.DiamondHelix(length_m=20.0), gains=gains))
    assert r.status == "diverged" and r.failure == "drift"
    t = r.metrics.n_samples * 0.01
    assert r.reason == (f"diverged at t = {t:.2f} s: left the 10 m bound around the reference "
                        "(no growing oscillation; rotors within their limits)")
    ex = r.error_m[:, 0]
    assert np.all(np.diff(np.abs(ex[-100:])) > 0)  # monotone growth over the last second
    assert abs(ex[-1]) > 9.0 and not r.rotor_saturated.any()


def test_growing_oscillation_criterion_on_known_signals():
    """metrics.growing_oscillation: found in a growing sine (with seeded noise) at its period, never in
    a decaying or steady sine, a ramp or noise alone."""
    from quadsim.simulation.metrics import growing_oscillation

    t = np.arange(0.0, 6.0, 0.01)
    rng = np.random.default_rng(7)
    noise = 2e-4 * rng.standard_normal(t.size)
    growing = 0.01 * np.exp(0.6 * t) * np.sin(2 * np.pi * t / 0.8) + noise
    osc = growing_oscillation(t, growing, min_swing=0.1)
    assert osc is not None and osc.period_s == pytest.approx(0.8, rel=0.03)
    assert osc.swings >= 6 and osc.last_peak == pytest.approx(0.01 * np.exp(0.6 * 5.8), rel=0.15)
    assert growing_oscillation(t, growing, min_swing=10.0) is None  # never reaches a 10 m swing
    for s in (np.exp(-0.6 * t) * np.sin(2 * np.pi * t / 0.8), np.sin(2 * np.pi * t / 0.8) + noise,
              0.5 * t**2, np.exp(t), noise):
        assert growing_oscillation(t, s, min_swing=1e-3) is None


def test_a_start_beyond_the_divergence_bound_is_refused():
    with pytest.raises(ValueError) as exc:
        q.Scenario(start_m=(999.0, 0.0, 0.0))
    assert str(exc.value) == ("start_m: (999, 0, 0) is 999 m from the reference at t = 0, beyond "
                              "config.diverge_error_m = 10 m (the run would end at once)")
    # the distance is to the reference at t = 0 (the circle starts at (1, 0, 0)), bound included
    with pytest.raises(ValueError, match=r"start_m: \(11, 0, 0\) is 10 m from"):
        q.Scenario(trajectory=q.CircleHelix(), start_m=(11.0, 0.0, 0.0))
    assert q.Scenario(trajectory=q.CircleHelix(), start_m=(10.9, 0.0, 0.0)).start == (10.9, 0.0, 0.0)
    with pytest.raises(ValueError, match=r"beyond config.diverge_error_m = 0.5 m"):
        q.Scenario(start_m=(0.3, 0.4, 0.0), config=q.SimConfig(diverge_error_m=0.5))
    # a start within the bound flies, its first sample recorded
    r = q.simulate(q.Scenario(start_m=(0.3, 0.3, 0.0), config=q.SimConfig(diverge_error_m=0.5, max_time_s=1.0)))
    assert r.metrics.n_samples >= 1
    base = case_scenario("pd", "report", "diamond", None, None)
    with pytest.raises(ValueError, match=r"^starts\[1\]: \(0, 0, 20\) is 20 m from the reference at t = 0"):
        simulate_batch(base, starts=[(0.0, 0.0, 0.0), (0.0, 0.0, 20.0)])


def test_separate_loop_rates_and_motor_lag():
    base = case_scenario("pd", "report", "diamond", None, None)
    slow = q.simulate(base.with_(config=q.SimConfig(outer_rate_hz=100.0, inner_rate_hz=500.0)))
    assert slow.status == "reached_goal" and slow.metrics.mse_m2 == pytest.approx(0.0126, rel=0.1)
    lag = q.simulate(base.with_(vehicle=q.Vehicle(motor_lag_per_s=1000.0)))
    assert lag.status == "reached_goal" and lag.metrics.mse_m2 == pytest.approx(0.0126, rel=0.05)
    # with lag the recorded thrusts and wrench are those of the rotor states: F = Σ kF·ω²
    np.testing.assert_allclose(lag.rotor_thrust_N, lag.scenario.vehicle.k_f * lag.rotor_speed_rpm**2, rtol=1e-12)
    np.testing.assert_allclose(lag.wrench[:, 0], lag.rotor_thrust_N.sum(axis=1), rtol=1e-12)
    L = lag.scenario.vehicle.arm_length_m
    f = lag.rotor_thrust_N
    np.testing.assert_allclose(lag.wrench[:, 1], L * (f[:, 1] - f[:, 3]), rtol=1e-9, atol=1e-15)
    sluggish = q.simulate(base.with_(vehicle=q.Vehicle(motor_lag_per_s=5.0)))
    assert sluggish.metrics.mse_m2 > lag.metrics.mse_m2
    with pytest.raises(ValueError, match="config.inner_rate_hz"):
        q.SimConfig(inner_rate_hz=300.0)
    with pytest.raises(ValueError, match="config.physics_rate_hz"):
        q.SimConfig(physics_rate_hz=0.0)
    with pytest.raises(ValueError, match="config.outer_rate_hz"):
        q.SimConfig(outer_rate_hz=-5.0)


def test_hover_and_step_run_their_duration_before_the_goal_test():
    h = q.simulate(q.Scenario(trajectory=q.Hover(position_m=(0.0, 0.0, 1.0), duration_s=5.0)))
    assert h.status == "reached_goal" and h.metrics.iterations == 100 and h.metrics.mse_m2 < 1e-20
    climb = q.simulate(q.Scenario(trajectory=q.Hover(position_m=(0.0, 0.0, 1.0), duration_s=2.0), start_m=(0, 0, 0)))
    assert climb.status == "reached_goal" and climb.metrics.iterations >= 40
    assert abs(climb.final_state[2] - 1.0) < 0.05
    s = q.simulate(q.Scenario(trajectory=q.Step(from_m=(0, 0, 0), to_m=(0.5, 0, 0.5), step_time_s=1.0)))
    assert s.status == "reached_goal" and s.metrics.iterations > 20
    assert np.abs(s.pos_m[:19] - 0.0).max() < 1e-9  # at rest before the step


@pytest.mark.parametrize("ctrl,preset", [("pd", "report"), ("lqr", "tuned")])
def test_a_yawed_reference_is_tracked_like_the_unyawed_one(ctrl, preset):
    """Yaw is a symmetry of the model: flying the diamond with ψ_T = 0.7 rad must track about as
    well as with ψ_T = 0 (the start is level at yaw 0, so the run first turns to 0.7 rad)."""
    yaw = 0.7
    sc = q.Scenario(trajectory=q.DiamondHelix(yaw_rad=yaw), gains=q.default_gains(ctrl, preset))
    r0 = q.simulate(sc.with_(trajectory=q.DiamondHelix()))
    r = q.simulate(sc)  # starts level at yaw 0: turns to 0.7 rad first
    assert r.status == "reached_goal"
    np.testing.assert_allclose(r.euler_rad[-50:, 2], yaw, atol=0.02)
    assert r.metrics.mse_m2 == pytest.approx(r0.metrics.mse_m2, rel=0.1)


def test_timeout_iterations_and_time_limit():
    base = case_scenario("pd", "report", "circle", (0.0, 0.0, 0.0), (1.0, 0.0, 0.0))
    assert q.simulate(base.with_(config=q.SimConfig(max_time_s=2.02))).metrics.iterations == 41  # ceil
    with pytest.raises(ValueError, match="config.max_time_s: must be <= 3600"):
        q.SimConfig(max_time_s=1e7)


def test_batch_equals_single_runs():
    base = case_scenario("pd", "report", "diamond", None, None)
    gains = [q.PDGains(kp_pos=(k, 9.0, 18.5)) for k in (3.0, 6.19, 12.0)]
    starts = [(0.0, 0.0, 0.0), (0.1, -0.1, 0.0), (0.0, 0.2, 0.1)]
    b = simulate_batch(base, gains=gains, starts=starts)
    for g, s, m in zip(gains, starts, b.metrics, strict=True):
        single = q.simulate(base.with_(gains=g, start_m=s)).metrics
        assert m == single
    lq = simulate_batch(case_scenario("lqr", "tuned", "circle", None, None), gains=[q.LQRGains.preset("tuned")] * 2)
    assert lq.metrics[0] == lq.metrics[1] == run("lqr", "tuned", "circle").metrics
    with pytest.raises(ValueError, match="batch: gains, starts and stops must have one length"):
        simulate_batch(base, gains=gains, starts=starts[:2])
    with pytest.raises(ValueError, match="gains: every run"):
        simulate_batch(base, gains=[q.PDGains(), q.LQRGains()])


def test_compiled_and_plain_python_paths_agree(tmp_path, pd_diamond):
    code = ("import json, quadsim as q\n"
            "from quadsim.studies.report import case_scenario\n"
            "r = q.simulate(case_scenario('pd', 'report', 'diamond', (0.0, 0.0, 0.0), (1.0, 0.0, 0.0)))\n"
            "print(json.dumps({'pos': r.pos_m.tolist(), 'mse': r.metrics.mse_m2, 'it': r.metrics.iterations}))\n")
    env = dict(os.environ, QUADSIM_NO_JIT="1")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300, check=True)
    plain = json.loads(out.stdout)
    assert plain["it"] == pd_diamond.metrics.iterations
    np.testing.assert_allclose(np.array(plain["pos"]), pd_diamond.pos_m, rtol=0, atol=1e-12)
    assert plain["mse"] == pytest.approx(pd_diamond.metrics.mse_m2, rel=1e-12)


@pytest.mark.slow
def test_fixed_step_kernel_is_close_to_continuous_solve_ivp():
    """The course integrated with ode45 and the controller inside the ODE; our 1 kHz zero-order
    hold differs by O(dt): on the circle from its own start by under 1e-5 m."""
    sc = case_scenario("pd", "report", "circle", None, None)
    ref = simulate_reference(sc, rtol=1e-9, atol=1e-11)
    r = q.simulate(sc)
    assert ref.status == r.status and ref.iterations == r.metrics.iterations
    assert np.linalg.norm(ref.pos_m - r.pos_m, axis=1).max() < 1e-5
    assert r.metrics.mse_m2 == pytest.approx(ref.mse_m2, rel=1e-4)


def test_bad_scenarios_name_the_field():
    with pytest.raises(ValueError, match=r"start\[1\]: must be finite"):
        q.Scenario(start_m=(0.0, float("nan"), 0.0))
    with pytest.raises(ValueError, match="stop: expected 3 numbers"):
        q.Scenario(stop_m=(1.0, 2.0))
    with pytest.raises(ValueError, match="gains: expected PDGains or LQRGains"):
        q.Scenario(gains="pd")
    with pytest.raises(ValueError, match="controller: unknown 'mpc'"):
        q.default_gains("mpc")


def test_kernel_cache_is_keyed_on_the_kernel_package_alone(tmp_path):
    """numba keys its cache on the jitted function's own file only; an edit of an inlined callee
    in another kernel file must still land in a new cache directory (else a stale kernel runs
    silently), while an edit outside the kernel package (a CLI help text) reuses the compiled one."""
    import shutil

    from quadsim.kernel.jit import KERNEL_DIR, cache_dir, source_digest

    tree = tmp_path / "quadsim"
    shutil.copytree(KERNEL_DIR.parent, tree, ignore=shutil.ignore_patterns("__pycache__"))
    kernel = tree / "kernel"
    before = source_digest(kernel)
    assert before == source_digest(KERNEL_DIR)
    cli = tree / "cli" / "main.py"
    cli.write_text(cli.read_text().replace("compile and cache the simulation kernel", "compile the kernel"))
    assert source_digest(kernel) == before  # outside the kernel: the same cache
    laws = kernel / "laws.py"
    text = laws.read_text()
    laws.write_text(text + "\n# an edit\n")
    assert source_digest(kernel) != before  # an inlined callee's file
    laws.write_text(text)
    assert source_digest(kernel) == before  # contents, not timestamps: an unchanged tree reuses its cache
    laws.rename(kernel / "laws2.py")
    assert source_digest(kernel) != before  # file names count too
    assert cache_dir().endswith(f"numba-{source_digest(KERNEL_DIR)}")


def test_compiled_code_reads_nothing_outside_the_kernel_package():
    """What the cache key covers is all the compiled code can see: the kernel's modules import
    from quadsim.kernel only (at module level and inside functions)."""
    import ast

    from quadsim.kernel.jit import KERNEL_DIR

    outside = []
    for path in sorted(KERNEL_DIR.glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("quadsim"):
                if not node.module.startswith("quadsim.kernel"):
                    outside.append(f"{path.name}: from {node.module}")
            elif isinstance(node, ast.Import):
                outside += [f"{path.name}: import {a.name}" for a in node.names if a.name.startswith("quadsim")
                            and not a.name.startswith("quadsim.kernel")]
    assert not outside, outside


def test_importing_quadsim_and_building_records_loads_no_numba():
    code = ("import sys, quadsim; quadsim.Scenario(); quadsim.PDGains(); quadsim.LQRGains.preset('tuned'); "
            "quadsim.SE3Gains(); quadsim.Vehicle().packed(); quadsim.Disturbance.preset('outdoor-light'); "
            "quadsim.MinimumSnap(); quadsim.Scenario().initial_state(); import quadsim.files, quadsim.cli; "
            "assert 'numba' not in sys.modules, 'numba loaded'; quadsim.simulate(); "
            "assert 'numba' in sys.modules; print('ok')")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600)
    assert p.returncode == 0 and p.stdout.strip() == "ok", p.stderr[-2000:]


def test_the_reference_integrator_refuses_what_it_does_not_model():
    from quadsim.simulation.reference import simulate_reference

    cf = q.Vehicle.preset("cf2x_L250")
    with pytest.raises(ValueError, match="^vehicle: .*identified"):
        simulate_reference(q.Scenario(vehicle=cf))
    with pytest.raises(ValueError, match="^controller_vehicle: "):
        simulate_reference(q.Scenario(controller_vehicle=cf))
