"""Controllers: the LQR model against a numerical Jacobian of the nonlinear dynamics, the LQR gain
against an independent Riccati solve, the PD law against its formula."""

import math

import numpy as np
import pytest
from numerics import lqr_gain_tolerance
from scipy.linalg import solve_continuous_are

from quadsim.kernel.dynamics import state_derivative
from quadsim.kernel.laws import controller_inner, controller_outer
from quadsim.kernel.loop import controller_view, measurement
from quadsim.kernel.rotation import body_rates_to_euler_rates, euler_zxy_from_quat, euler_zxy_to_rot, rot_to_quat
from quadsim.model.controllers import LQRGains, PDGains, hover_linearization, lqr_gain
from quadsim.model.scenario import initial_state
from quadsim.model.trajectories import FlatOutputs
from quadsim.model.vehicle import Vehicle

VEH = Vehicle(drag_Nspm=(0.0, 0.0, 0.0))  # the report's linear model has no drag


def f12(q, u, yaw0):
    """Nonlinear dynamics in the report's 12-state (r, ṙ, φ, θ, ψ, p, q, r) with u = (u1 - mg, M)."""
    phi, theta, psi = q[6:9]
    x = initial_state(VEH, q[0:3], velocity_mps=q[3:6], quat_wb=rot_to_quat(euler_zxy_to_rot(phi, theta, psi)),
                      omega_b=q[9:12])
    d = state_derivative(x, np.array([u[0] + VEH.hover_thrust_N, *u[1:]]), VEH)
    return np.concatenate([d[0:6], body_rates_to_euler_rates(phi, theta, *q[9:12]), d[10:13]])


@pytest.mark.parametrize("yaw", [0.0, 0.7, -2.5])
def test_A_B_equal_numerical_jacobian_at_hover(yaw):
    A, B = hover_linearization(VEH, yaw)
    q0 = np.zeros(12)
    q0[8] = yaw
    h = 1e-6
    A_fd = np.column_stack([(f12(q0 + h * e, np.zeros(4), yaw) - f12(q0 - h * e, np.zeros(4), yaw)) / (2 * h)
                            for e in np.eye(12)])
    B_fd = np.column_stack([(f12(q0, h * e, yaw) - f12(q0, -h * e, yaw)) / (2 * h) for e in np.eye(4)])
    np.testing.assert_allclose(A, A_fd, atol=1e-6)
    np.testing.assert_allclose(B, B_fd, rtol=1e-6, atol=1e-6)


@pytest.mark.parametrize("gains", [LQRGains(), LQRGains.preset("tuned")], ids=["report", "tuned"])
def test_lqr_gain_matches_riccati_and_is_stable(gains):
    d = gains.design(VEH)
    S_u = gains.input_scale(VEH)
    Bs = d.B * S_u
    R = np.diag(gains.r_diag)
    P = solve_continuous_are(d.A, Bs, np.diag(gains.q_diag), R)
    K = S_u[:, None] * np.linalg.solve(R, Bs.T @ P)
    assert np.abs(d.K - K).max() <= lqr_gain_tolerance(gains, VEH)  # tests/numerics.py
    eig = np.linalg.eigvals(d.A - d.B @ d.K)
    assert np.all(eig.real < 0)
    np.testing.assert_allclose(np.sort_complex(eig), np.sort_complex(d.eigenvalues), rtol=1e-6)


def test_report_lqr_gains_are_as_large_as_stated():
    K = LQRGains().design(Vehicle()).K
    assert math.isclose(K[0, 2], math.sqrt(500 / 1e-5), rel_tol=1e-6)  # z: ≈ 7.07e3 N/m
    assert math.isclose(K[3, 8], math.sqrt(1000 / 1e-5), rel_tol=1e-6)  # yaw: 1e4 N·m/rad


def _ref_row(pos, vel, acc, yaw):
    t, z = np.zeros(1), np.zeros((1, 3))
    return FlatOutputs(t, np.array([pos]), np.array([vel]), np.array([acc]), z, z, np.array([yaw]), np.zeros(1),
                       np.zeros(1)).packed()


@pytest.mark.slow
def test_lqr_law_honours_A_of_reference_yaw():
    """With a reference yaw ψ_T, the kernel law (gain designed at ψ0 = 0, errors rotated) equals
    u = K(ψ_T)·(q_des - q) of a design on A(ψ_T) — the Q here weights x and y alike."""
    veh = Vehicle()
    gains = LQRGains.preset("tuned")
    psi_t = 0.9
    x = initial_state(veh, (0.1, -0.2, 0.05), velocity_mps=(0.3, 0.1, -0.2),
                      quat_wb=rot_to_quat(euler_zxy_to_rot(0.02, -0.03, psi_t + 0.01)), omega_b=(0.1, -0.2, 0.05))
    ref = _ref_row((0, 0, 0), (0, 0, 0), (0, 0, 0), psi_t)
    u = controller_inner(gains.ctrl_id, ref, 0, (0.0,) * 5, measurement(x), gains.packed(veh, design_yaw_rad=0.0),
                         veh.packed())
    K = gains.design(veh, psi_t).K
    q = np.array(controller_view(x))
    q_des = np.zeros(12)
    q_des[8] = psi_t
    np.testing.assert_allclose(u, K @ (q_des - q) + [veh.hover_thrust_N, 0, 0, 0], rtol=1e-9, atol=1e-12)


def test_pd_law_is_report_equations():
    veh = Vehicle()
    g = PDGains()
    x = initial_state(veh, (0.1, -0.2, 0.3), velocity_mps=(0.5, -0.1, 0.2),
                      quat_wb=rot_to_quat(euler_zxy_to_rot(0.05, -0.04, 0.1)), omega_b=(0.3, -0.2, 0.1))
    pos_t, vel_t, acc_t = np.array([0.2, 0.1, 0.25]), np.array([0.4, 0.0, 0.1]), np.array([0.5, -0.3, 0.2])
    ref = _ref_row(pos_t, vel_t, acc_t, 0.0)
    s = measurement(x)
    cmd = controller_outer(g.ctrl_id, ref, 0, s, g.packed(), veh.packed(), (0.0,) * 5)
    a = acc_t + np.array(g.kd_pos) * (vel_t - x[3:6]) + np.array(g.kp_pos) * (pos_t - x[0:3])
    gg = veh.gravity_mps2
    np.testing.assert_allclose(cmd, [veh.mass_kg * (gg + a[2]), -a[1] / gg, a[0] / gg, 0.0, 0.0], rtol=1e-12)
    w = controller_inner(g.ctrl_id, ref, 0, cmd, s, g.packed(), veh.packed())
    phi, theta, psi = euler_zxy_from_quat(*x[6:10])
    I = np.array(veh.inertia_kgm2)
    expected = I * np.array([g.kp_att[0] * (cmd[1] - phi) - g.kd_att[0] * x[10],
                             g.kp_att[1] * (cmd[2] - theta) - g.kd_att[1] * x[11],
                             g.kp_att[2] * (0.0 - psi) + g.kd_att[2] * (0.0 - x[12])])
    np.testing.assert_allclose(w, [cmd[0], *expected], rtol=1e-12)


@pytest.mark.parametrize("kw,field", [
    (dict(kp_pos=(1.0, float("nan"), 1.0)), "gains.pd.kp_pos"),
    (dict(kd_att=(1.0, 1.0, float("inf"))), "gains.pd.kd_att"),
    (dict(kp_att=(-1.0, 1.0, 1.0)), "gains.pd.kp_att"),
    (dict(kd_pos=(1.0, 1.0)), "gains.pd.kd_pos"),
])
def test_bad_pd_gains(kw, field):
    with pytest.raises(ValueError, match=field.replace(".", r"\.")):
        PDGains(**kw)


def test_bad_lqr_weights():
    with pytest.raises(ValueError, match=r"gains\.lqr\.q_diag\[3\]"):
        LQRGains(q_diag=(1.0, 1, 1, -1, 1, 1, 1, 1, 1, 1, 1, 1))
    with pytest.raises(ValueError, match=r"gains\.lqr\.r_diag\[0\]"):
        LQRGains(r_diag=(0.0, 1, 1, 1))
    with pytest.raises(ValueError, match=r"gains\.lqr\.input_units"):
        LQRGains(input_units="furlongs")
    A, B = hover_linearization(VEH)
    Q = np.eye(12)
    Q[0, 1] = 0.5
    with pytest.raises(ValueError, match="Q: must be symmetric"):
        lqr_gain(A, B, Q, np.eye(4))
    Q = np.eye(12)
    Q[0, 1] = Q[1, 0] = 2.0
    with pytest.raises(ValueError, match="Q: must be positive semi-definite"):
        lqr_gain(A, B, Q, np.eye(4))
    with pytest.raises(ValueError, match="R: must be positive definite"):
        lqr_gain(A, B, np.eye(12), np.diag([1.0, 1.0, 0.0, 1.0]))
