"""Z-X-Y Euler angles, quaternions and body rates against the report's closed forms."""

import math

import numpy as np
import pytest

from quadsim.kernel.rotation import (
    body_rates_to_euler_rates,
    euler_rates_to_body_rates,
    euler_zxy_from_quat,
    euler_zxy_to_rot,
    quat_to_rot,
    rot_to_quat,
    wrap_angle,
)

rng = np.random.default_rng(7)
ANGLES = [tuple(a) for a in rng.uniform([-1.4, -3.0, -3.0], [1.4, 3.0, 3.0], size=(25, 3))]


def rz(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def rx(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0, 0], [0, c, -s], [0, s, c]])


def ry(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1.0, 0], [-s, 0, c]])


@pytest.mark.parametrize("phi,theta,psi", ANGLES)
def test_eq5_is_z_x_y_product_and_round_trips(phi, theta, psi):
    R = euler_zxy_to_rot(phi, theta, psi)
    np.testing.assert_allclose(R, rz(psi) @ rx(phi) @ ry(theta), atol=1e-14)
    q = rot_to_quat(R)
    assert abs(np.linalg.norm(q) - 1.0) < 1e-14
    np.testing.assert_allclose(quat_to_rot(q), R, atol=1e-13)
    np.testing.assert_allclose(euler_zxy_from_quat(*q), (phi, theta, psi), atol=1e-12)


@pytest.mark.parametrize("phi,theta,psi", ANGLES[:8])
def test_body_rates_match_finite_difference_of_rotation(phi, theta, psi):
    """ω_b^ = Rᵀ Ṙ for Euler rates (φ̇, θ̇, ψ̇): the report's rate matrix is the exact kinematics."""
    rates = np.array([0.3, -0.7, 1.1])
    h = 1e-6
    a = np.array([phi, theta, psi])
    Rdot = (euler_zxy_to_rot(*(a + h * rates)) - euler_zxy_to_rot(*(a - h * rates))) / (2 * h)
    W = euler_zxy_to_rot(*a).T @ Rdot
    omega_fd = np.array([W[2, 1], W[0, 2], W[1, 0]])
    omega = np.array(euler_rates_to_body_rates(phi, theta, *rates))
    np.testing.assert_allclose(omega, omega_fd, atol=1e-8)
    np.testing.assert_allclose(body_rates_to_euler_rates(phi, theta, *omega), rates, atol=1e-12)


def test_wrap_angle():
    for a in np.linspace(-20, 20, 101):
        w = wrap_angle(a)
        assert -math.pi <= w < math.pi
        assert abs(math.remainder(a - w, 2 * math.pi)) < 1e-12
