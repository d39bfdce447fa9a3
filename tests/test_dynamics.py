"""Rigid-body dynamics, rotor mixing and the RK4 integrator against closed forms and solve_ivp."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from quadsim.kernel.dynamics import derivative, mix, rk4_step, state_derivative
from quadsim.kernel.layout import N_STATE
from quadsim.kernel.rotation import euler_zxy_to_rot, rot_to_quat
from quadsim.model.scenario import initial_state
from quadsim.model.vehicle import Vehicle

VEH = Vehicle()
MG = VEH.mass_kg * VEH.gravity_mps2


def test_hover_is_an_equilibrium():
    x = initial_state(VEH, (0.3, -0.2, 1.0))
    d = state_derivative(x, np.array([MG, 0, 0, 0]), VEH)
    np.testing.assert_allclose(d, 0.0, atol=1e-15)


def test_free_fall_is_minus_g():
    x = initial_state(VEH, (0, 0, 0))
    d = state_derivative(x, np.zeros(4), VEH)
    np.testing.assert_allclose(d[3:6], [0, 0, -VEH.gravity_mps2], atol=1e-15)


def test_thrust_acts_along_body_z_and_drag_in_body_xy():
    R = euler_zxy_to_rot(0.2, -0.3, 0.7)
    x = initial_state(VEH, (0, 0, 0), velocity_mps=(1.0, -2.0, 0.5), quat_wb=rot_to_quat(R))
    F = 0.4
    d = state_derivative(x, np.array([F, 0, 0, 0]), VEH)
    v = x[3:6]
    D = np.diag(VEH.drag_Nspm)
    expected = (R @ np.array([0, 0, F]) - R @ D @ R.T @ v) / VEH.mass_kg - np.array([0, 0, VEH.gravity_mps2])
    np.testing.assert_allclose(d[3:6], expected, rtol=1e-13, atol=1e-13)


def test_euler_equation_with_gyroscopic_term():
    I = np.diag(VEH.inertia_kgm2)
    w = np.array([3.0, -2.0, 5.0])
    M = np.array([1e-4, -2e-4, 3e-5])
    x = initial_state(VEH, (0, 0, 0), omega_b=w)
    d = state_derivative(x, np.array([0.0, *M]), VEH)
    np.testing.assert_allclose(d[10:13], np.linalg.solve(I, M - np.cross(w, I @ w)), rtol=1e-12)
    # quaternion kinematics: q̇ = ½ q ⊗ (0, ω)
    np.testing.assert_allclose(d[6:10], 0.5 * np.array([0, *w]), atol=1e-15)


def test_mix_inverts_allocation_and_clamps_like_the_course():
    L, lo, hi = VEH.arm_length_m, *VEH.rotor_thrust_limits_N
    gamma = VEH.k_m / VEH.k_f
    u = (MG, 2e-4, -1e-4, 3e-5)
    for yaw in (False, True):
        veh = Vehicle(yaw_through_rotors=yaw).packed()
        f, w, hit = mix(u, veh)
        assert not hit
        np.testing.assert_allclose(w, u, rtol=1e-12)
        assert all(lo <= fi <= hi for fi in f)
        if yaw:
            assert math.isclose(gamma * (f[0] - f[1] + f[2] - f[3]), u[3], rel_tol=1e-12)
    # saturate roll: rotors 2 and 4 clamp, F and M1 are recomputed; course mode passes M3 through
    f, w, hit = mix((MG, 1.0, 0.0, 5.0), Vehicle(yaw_through_rotors=False).packed())
    assert hit and f[1] == hi and f[3] == lo
    assert math.isclose(w[1], L * (hi - lo)) and math.isclose(w[0], sum(f)) and w[3] == 5.0
    f, w, hit = mix((MG, 0.0, 0.0, 5.0), Vehicle(yaw_through_rotors=True).packed())
    assert hit and math.isclose(w[3], gamma * 2 * (hi - lo))
    f, w, hit = mix((math.nan, 0.0, 0.0, 0.0), VEH.packed())
    assert hit and all(fi == lo for fi in f)


@pytest.mark.slow
def test_quaternion_stays_unit_in_a_tumble():
    x = initial_state(VEH, (0, 0, 0), omega_b=(20.0, -13.0, 7.0))
    wr = np.array([MG, 1e-5, -2e-5, 1e-6])
    veh = VEH.packed()
    for _ in range(20000):  # 20 s at 1 kHz, about 60 turns
        rk4_step(x, wr, np.zeros(4), veh, 1e-3)
    assert abs(np.linalg.norm(x[6:10]) - 1.0) < 1e-9


def test_torque_free_rotation_conserves_energy_and_momentum():
    veh = Vehicle(inertia_kgm2=(1.4e-5, 2.0e-5, 2.9e-5))
    x = initial_state(veh, (0, 0, 0), omega_b=(5.0, 0.3, -2.0))
    I = np.diag(veh.inertia_kgm2)

    def invariants(x):
        from quadsim.kernel.rotation import quat_to_rot
        w = x[10:13]
        return 0.5 * w @ I @ w, quat_to_rot(x[6:10]) @ I @ w

    e0, h0 = invariants(x)
    for _ in range(5000):
        rk4_step(x, np.zeros(4), np.zeros(4), veh.packed(), 1e-3)
    e1, h1 = invariants(x)
    assert abs(e1 - e0) / e0 < 1e-9
    np.testing.assert_allclose(h1, h0, rtol=1e-8, atol=1e-14)


def test_rk4_agrees_with_tight_solve_ivp_open_loop():
    """A fixed wrench sequence (held per step), RK4 at 1 kHz vs DOP853 at rtol 1e-12."""
    veh = VEH.packed()
    x = initial_state(VEH, (0, 0, 0), velocity_mps=(0.5, 0, 0), omega_b=(1.0, -0.5, 0.2))
    x_ref = x.copy()
    out = np.empty(N_STATE)
    dt = 1e-3
    for k in range(2000):
        t = k * dt
        wr = np.array([MG * (1 + 0.2 * math.sin(3 * t)), 2e-6 * math.cos(5 * t), -1e-6, 5e-7])
        rk4_step(x, wr, np.zeros(4), veh, dt)

        def f(_t, y, wr=wr):
            derivative(y, wr, np.zeros(4), veh, np.zeros(3), out)
            return out.copy()

        x_ref = solve_ivp(f, (t, t + dt), x_ref, method="DOP853", rtol=1e-12, atol=1e-14).y[:, -1]
    assert np.abs(x[0:3] - x_ref[0:3]).max() < 1e-9
    assert np.abs(x[6:13] - x_ref[6:13]).max() < 1e-8


def test_motor_lag_is_first_order():
    """Rotor speed follows ω(t) = ω_d + (ω0 - ω_d)e^{-kt} under a held command."""
    k = 20.0
    veh = Vehicle(motor_lag_per_s=k)
    x = initial_state(veh, (0, 0, 0))
    w0 = x[13]
    wd = np.full(4, 1.3 * w0)
    for _ in range(100):
        rk4_step(x, np.zeros(4), wd, veh.packed(), 1e-3)
    np.testing.assert_allclose(x[13:17], wd + (w0 - wd) * math.exp(-k * 0.1), rtol=1e-10)


@pytest.mark.parametrize("field,value", [("mass_kg", 0.0), ("inertia_kgm2", (1e-5, -1e-5, 1e-5)),
                                         ("arm_length_m", float("nan")), ("motor_lag_per_s", -1.0),
                                         ("drag_Nspm", (0.1, 0.1)), ("thrust_max_frac", 0.01)])
def test_bad_vehicle_names_the_field(field, value):
    with pytest.raises(ValueError, match=f"vehicle.{field}"):
        Vehicle(**{field: value})
