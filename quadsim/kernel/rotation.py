"""Rotations in one place: unit quaternions q = (w, x, y, z) (scalar first, the same order viser
uses) mapping body to world, R_wb, and the report's Z-X-Y Euler angles (ψ about z, then φ about x,
then θ about y: R_wb = Rz(ψ)·Rx(φ)·Ry(θ), report eq. 5).

Every function here is numba-compilable (scalar maths, no allocation beyond small outputs).
"""

from __future__ import annotations

import math

import numpy as np

from quadsim.kernel.jit import jit


@jit(inline=True)
def quat_to_rot_tuple(w: float, x: float, y: float, z: float):
    """R_wb of the unit quaternion (w, x, y, z) as a row-major 9-tuple (r00, r01, …, r22)."""
    return (1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y),
            2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x),
            2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y))


@jit
def quat_to_rot(q: np.ndarray) -> np.ndarray:
    """R_wb (3, 3) from a unit quaternion q (4,) = (w, x, y, z)."""
    r = quat_to_rot_tuple(q[0], q[1], q[2], q[3])
    R = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            R[i, j] = r[3 * i + j]
    return R


@jit(inline=True)
def euler_zxy_from_quat(w: float, x: float, y: float, z: float) -> tuple[float, float, float]:
    """(φ, θ, ψ) [rad] of the unit quaternion (w, x, y, z), Z-X-Y convention.

    From eq. 5: R21 = sinφ, (R20, R22) = cosφ·(-sinθ, cosθ), (R01, R11) = cosφ·(-sinψ, cosψ).
    φ is in [-π/2, π/2]; θ and ψ in (-π, π].
    """
    r21 = 2.0 * (y * z + w * x)
    r21 = min(1.0, max(-1.0, r21))
    r20 = 2.0 * (x * z - w * y)
    r22 = 1.0 - 2.0 * (x * x + y * y)
    r01 = 2.0 * (x * y - w * z)
    r11 = 1.0 - 2.0 * (x * x + z * z)
    return math.asin(r21), math.atan2(-r20, r22), math.atan2(-r01, r11)


@jit
def euler_zxy_to_rot(phi: float, theta: float, psi: float) -> np.ndarray:
    """R_wb (3, 3) of Z-X-Y Euler angles [rad], exactly report eq. (5)."""
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    cp, sp = math.cos(psi), math.sin(psi)
    R = np.empty((3, 3))
    R[0, 0] = cp * ct - sf * sp * st
    R[0, 1] = -cf * sp
    R[0, 2] = cp * st + ct * sf * sp
    R[1, 0] = ct * sp + cp * sf * st
    R[1, 1] = cf * cp
    R[1, 2] = sp * st - cp * ct * sf
    R[2, 0] = -cf * st
    R[2, 1] = sf
    R[2, 2] = cf * ct
    return R


@jit
def rot_to_quat(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (4,) = (w, x, y, z) with w >= 0 of a rotation matrix R_wb (3, 3)."""
    q = np.empty(4)
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    if tr > 0.0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q[0] = 0.25 * s
        q[1] = (R[2, 1] - R[1, 2]) / s
        q[2] = (R[0, 2] - R[2, 0]) / s
        q[3] = (R[1, 0] - R[0, 1]) / s
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q[0] = (R[2, 1] - R[1, 2]) / s
        q[1] = 0.25 * s
        q[2] = (R[0, 1] + R[1, 0]) / s
        q[3] = (R[0, 2] + R[2, 0]) / s
    elif R[1, 1] > R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        q[0] = (R[0, 2] - R[2, 0]) / s
        q[1] = (R[0, 1] + R[1, 0]) / s
        q[2] = 0.25 * s
        q[3] = (R[1, 2] + R[2, 1]) / s
    else:
        s = 2.0 * math.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        q[0] = (R[1, 0] - R[0, 1]) / s
        q[1] = (R[0, 2] + R[2, 0]) / s
        q[2] = (R[1, 2] + R[2, 1]) / s
        q[3] = 0.25 * s
    if q[0] < 0.0:
        q *= -1.0
    return q / math.sqrt(q[0] ** 2 + q[1] ** 2 + q[2] ** 2 + q[3] ** 2)


@jit
def euler_rates_to_body_rates(phi: float, theta: float, dphi: float, dtheta: float,
                              dpsi: float) -> tuple[float, float, float]:
    """ω_b = (p, q, r) [rad/s] from Z-X-Y Euler rates (φ̇, θ̇, ψ̇) [rad/s]:
    [p; q; r] = [[cθ, 0, -cφ·sθ], [0, 1, sφ], [sθ, 0, cφ·cθ]]·[φ̇; θ̇; ψ̇]."""
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    return ct * dphi - cf * st * dpsi, dtheta + sf * dpsi, st * dphi + cf * ct * dpsi


@jit
def body_rates_to_euler_rates(phi: float, theta: float, p: float, q: float,
                              r: float) -> tuple[float, float, float]:
    """(φ̇, θ̇, ψ̇) [rad/s] from ω_b = (p, q, r): the inverse of euler_rates_to_body_rates
    (singular at φ = ±π/2, the Z-X-Y gimbal lock)."""
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    dpsi = (-st * p + ct * r) / cf
    dphi = ct * p + st * r
    dtheta = q - sf * dpsi
    return dphi, dtheta, dpsi


@jit(inline=True)
def wrap_angle(a: float) -> float:
    """a [rad] wrapped to [-π, π) (floor, not fmod: this runs in the hot loop)."""
    two_pi = 2.0 * math.pi
    return a - two_pi * math.floor((a + math.pi) / two_pi)
