"""The geometric SE(3) controller against independent truth: the flatness map against finite
differences of R_d(t), e_R in a hover, recovery from a 170° roll, exponential decay of the
tracking error, and the target against the report's PD."""

import math

import numpy as np
import pytest

import quadsim as q
from quadsim.kernel.rotation import quat_to_rot, rot_to_quat
from quadsim.kernel.se3_law import attitude_errors, desired_attitude, se3_law
from quadsim.model.controllers import SE3Gains

VEH = q.Vehicle()


def _desired(traj, t):
    f = traj.evaluate(np.array([t]))
    m, g = VEH.mass_kg, VEH.gravity_mps2
    F = m * (f.acc_mps2[0] + [0.0, 0.0, g])
    rd, w, dw = desired_attitude(tuple(F), tuple(m * f.jerk_mps3[0]), tuple(m * f.snap_mps4[0]), f.yaw_rad[0],
                                 f.yaw_rate_radps[0], f.yaw_acc_radps2[0])
    return np.array(rd).reshape(3, 3), np.array(w), np.array(dw)


@pytest.mark.parametrize("traj", [q.CircleHelix(yaw_mode="velocity"), q.make_trajectory("figure8", yaw_rad=0.4),
                                  q.make_trajectory("minsnap", yaw_mode="velocity")], ids=lambda t: t.name)
def test_flatness_map_matches_finite_differences(traj):
    """hat(Ω_d) = R_dᵀ·Ṙ_d and Ω̇_d = d/dt Ω_d, by central differences of the map itself; R_d is a
    rotation whose b3 is the direction of m(ẍ_d + g e3)."""
    h = 1e-5
    for t in np.linspace(0.3, traj.duration_s - 0.3, 7):
        R, w, dw = _desired(traj, t)
        Rp, wp, _ = _desired(traj, t + h)
        Rm, wm, _ = _desired(traj, t - h)
        W = R.T @ (Rp - Rm) / (2 * h)
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-13)
        np.testing.assert_allclose([W[2, 1], W[0, 2], W[1, 0]], w, atol=2e-7 * max(1.0, np.abs(w).max()))
        np.testing.assert_allclose((wp - wm) / (2 * h), dw, atol=1e-5 * max(1.0, np.abs(dw).max()))
        acc = traj.evaluate(np.array([t])).acc_mps2[0] + [0, 0, VEH.gravity_mps2]
        np.testing.assert_allclose(R[:, 2], acc / np.linalg.norm(acc), atol=1e-14)


def test_law_on_the_reference_commands_the_feedforward_wrench():
    """On the reference (x = x_d, R = R_d, Ω = Ω_d) the moments are J·Ω̇_d + Ω_d × JΩ_d and the
    thrust ‖F‖ (no drag compensation: F = m(ẍ_d + g e3))."""
    traj = q.CircleHelix()
    t = np.array([3.1])
    f = traj.evaluate(t)
    R, w, dw = _desired(traj, 3.1)
    x = (*f.pos_m[0], *f.vel_mps[0], *rot_to_quat(R), *w)
    gains = SE3Gains(drag_compensation=False).packed()
    u = se3_law(f.packed(), 0, x, gains, VEH.packed())
    J = np.array(VEH.inertia_kgm2)
    F = VEH.mass_kg * (f.acc_mps2[0] + [0, 0, VEH.gravity_mps2])
    np.testing.assert_allclose(u[0], np.linalg.norm(F), rtol=1e-12)
    np.testing.assert_allclose(u[1:], J * dw + np.cross(w, J * w), rtol=1e-9, atol=1e-15)


def test_attitude_error_is_the_papers():
    """e_R = ½ vee(R_dᵀR − RᵀR_d): for R = Rx(α), R_d = I it is (sin α, 0, 0)."""
    a = 0.7
    R = np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])
    e_r, e_w, _, _ = attitude_errors(tuple(R.reshape(-1)), tuple(np.eye(3).reshape(-1)), (0.1, 0, 0), (0, 0, 0))
    np.testing.assert_allclose(e_r, (math.sin(a), 0, 0), atol=1e-15)
    np.testing.assert_allclose(e_w, (0.1, 0, 0))


def test_e_R_is_exactly_zero_in_a_hover():
    r = q.simulate(q.Scenario(trajectory=q.Hover(duration_s=2.0), gains=SE3Gains(),
                              config=q.SimConfig(max_time_s=3.0)))
    assert r.status == "reached_goal"
    for qq in r.quat_wb:
        R = quat_to_rot(qq)
        e_r, _, _, _ = attitude_errors(tuple(R.reshape(-1)), tuple(np.eye(3).reshape(-1)), (0, 0, 0), (0, 0, 0))
        assert e_r == (0.0, 0.0, 0.0)
    assert np.all(r.wrench[:, 1:] == 0.0)


def test_recovers_from_a_170_degree_roll_and_returns_to_its_hover_point():
    sc = q.Scenario(trajectory=q.Hover(position_m=(0, 0, 1), duration_s=5.0), gains=SE3Gains(),
                    initial_euler_rad=(math.radians(170.0), 0.0, 0.0), config=q.SimConfig(max_time_s=10.0))
    r = q.simulate(sc)
    assert r.status == "reached_goal", r.reason
    up = np.array([quat_to_rot(qq)[2, 2] for qq in r.quat_wb])  # b3·e3: −0.98 at the start
    assert up[0] < -0.98
    turned = np.flatnonzero(up > math.cos(math.radians(10.0)))[0]
    assert r.t_s[turned] < 1.0  # upright within 10° in under a second
    np.testing.assert_allclose(r.pos_m[-1], (0, 0, 1), atol=0.01)


def test_tracking_errors_decay_exponentially_from_an_offset_start():
    """From 0.3 m off a hover point, ‖e_x‖ falls by a constant factor per interval: the log of the
    error is a straight line (rate within 5 % across the decay), at the rate the linear
    closed loop s² + kv s + kx predicts for the slower pole (a drag-free vehicle: drag would add
    damping the law does not cancel in a hover)."""
    g = SE3Gains(kx=(4.0, 4.0, 4.0), kv=(5.0, 5.0, 5.0))  # real poles: −1, −4
    sc = q.Scenario(trajectory=q.Hover(position_m=(0, 0, 1), duration_s=8.0), gains=g, start_m=(0.3, 0, 1),
                    vehicle=q.Vehicle(drag_Nspm=(0.0, 0.0, 0.0)), config=q.SimConfig(max_time_s=8.0))
    r = q.simulate(sc)
    e = np.linalg.norm(r.error_m, axis=1)
    t = r.t_s
    windows = [(2.0, 3.0), (3.0, 4.0), (4.0, 5.0)]
    rates = [math.log(e[np.searchsorted(t, a)] / e[np.searchsorted(t, b)]) / (b - a) for a, b in windows]
    assert rates == pytest.approx([1.0] * 3, rel=0.05)


@pytest.mark.parametrize("traj", [q.DiamondHelix(), q.CircleHelix()], ids=["diamond", "circle"])
def test_preset_beats_the_report_pd_five_times_with_no_rotor_at_a_limit(traj):
    """The issue's target, on the report's diamond and on the circle from its own start."""
    pd = q.simulate(q.Scenario(trajectory=traj)).metrics
    se3 = q.simulate(q.Scenario(trajectory=traj, gains=SE3Gains.preset("crazyflie"))).metrics
    assert se3.status == "reached_goal" and se3.rotor_limit_fraction == 0.0
    assert se3.mse_m2 <= pd.mse_m2 / 5.0


def test_gains_are_checked():
    with pytest.raises(ValueError, match=r"gains.se3.kr\[1\]"):
        SE3Gains(kr=(1.0, -1.0, 1.0))
    with pytest.raises(ValueError, match="gains.se3.feedforward"):
        SE3Gains(feedforward="yes")
    with pytest.raises(ValueError, match="preset: unknown 'report' for se3"):
        SE3Gains.preset("report")
