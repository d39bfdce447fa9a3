"""Rigid-body quadrotor dynamics (report eqs. 3-4), rotor mixing with per-rotor thrust limits as the
course simulator applies them, body-frame linear drag and optional first-order motor lag.

State x (N_STATE,) in world W / body b frames:
    x[0:3]   p_w      position [m]
    x[3:6]   v_w      velocity [m/s]
    x[6:10]  q_wb     unit quaternion (w, x, y, z), body to world
    x[10:13] omega_b  body rates (p, q, r) [rad/s]
    x[13:17] rotor speeds ω_i [rpm] (integrated only with motor lag; else the commanded speeds)
Wrench u (4,) = (F [N], M1, M2, M3 [N·m]): total thrust along b3 and body moments.

The kernel functions take the packed vehicle vector of `Vehicle.packed()` and write into
preallocated outputs, so that numba compiles them without heap allocation in the inner loop.
"""

from __future__ import annotations

import math

import numpy as np

from quadsim._jit import jit
from quadsim.params import (
    P_DX,
    P_DY,
    P_DZ,
    P_FMAX,
    P_FMIN,
    P_G,
    P_IXX,
    P_IYY,
    P_IZZ,
    P_KF,
    P_KM,
    P_L,
    P_MASS,
    P_MOTOR_K,
    P_YAW_ROTORS,
    Vehicle,
)

N_STATE = 17
QUAT_GAIN = 2.0  # [1/s] the course simulator's pull of |q| back to 1: q̇ += K(1 - |q|²)q


@jit
def mix(u_cmd, veh, thrust_out, wrench_out) -> bool:
    """Commanded wrench u_cmd (4,) -> clamped rotor thrusts thrust_out (4,) [N] and the wrench
    they produce, wrench_out (4,). Returns True when any rotor hit a thrust limit.

    Course simulator (veh yaw flag 0): F, M1, M2 are allocated to the rotors ignoring M3, each
    rotor is clamped to [Fmin, Fmax], F, M1, M2 are recomputed from the clamped thrusts and M3 is
    passed through. With the yaw flag set, M3 is allocated too (M3 = γ(F1 - F2 + F3 - F4),
    γ = kM/kF) and recomputed from the clamped thrusts.
    """
    L = veh[P_L]
    fmin, fmax = veh[P_FMIN], veh[P_FMAX]
    yaw = veh[P_YAW_ROTORS] > 0.5
    gamma = veh[P_KM] / veh[P_KF]
    F, M1, M2, M3 = u_cmd[0], u_cmd[1], u_cmd[2], u_cmd[3]
    y = M3 / (4.0 * gamma) if yaw else 0.0
    thrust_out[0] = 0.25 * F - M2 / (2.0 * L) + y
    thrust_out[1] = 0.25 * F + M1 / (2.0 * L) - y
    thrust_out[2] = 0.25 * F + M2 / (2.0 * L) + y
    thrust_out[3] = 0.25 * F - M1 / (2.0 * L) - y
    hit = False
    for i in range(4):
        f = thrust_out[i]
        if f < fmin:
            thrust_out[i] = fmin
            hit = True
        elif f > fmax:
            thrust_out[i] = fmax
            hit = True
        elif not (f == f):  # NaN command: no thrust rather than NaN thrust
            thrust_out[i] = fmin
            hit = True
    f1, f2, f3, f4 = thrust_out[0], thrust_out[1], thrust_out[2], thrust_out[3]
    wrench_out[0] = f1 + f2 + f3 + f4
    wrench_out[1] = L * (f2 - f4)
    wrench_out[2] = L * (f3 - f1)
    wrench_out[3] = gamma * (f1 - f2 + f3 - f4) if yaw else M3
    return hit


@jit
def derivative(x, wrench, omega_des, veh, out) -> None:
    """ẋ (N_STATE,) into out, for state x, applied wrench (4,) and rotor speed command omega_des (4,)
    [rpm] (used only with motor lag; then the thrust and moments come from the rotor states).

    m·v̇_w = -m·g·e3 + R_wb·(0, 0, F) - R_wb·D·R_wbᵀ·v_w              (report eq. 3 plus drag)
    I·ω̇_b = M - ω_b × (I·ω_b)                                        (report eq. 4)
    q̇ = ½·q ⊗ (0, ω_b) + K(1 - |q|²)·q
    """
    m, g = veh[P_MASS], veh[P_G]
    ixx, iyy, izz = veh[P_IXX], veh[P_IYY], veh[P_IZZ]
    k_motor = veh[P_MOTOR_K]
    F, M1, M2, M3 = wrench[0], wrench[1], wrench[2], wrench[3]
    if k_motor > 0.0:
        kf, L = veh[P_KF], veh[P_L]
        f1, f2, f3, f4 = (kf * x[13] * x[13], kf * x[14] * x[14], kf * x[15] * x[15], kf * x[16] * x[16])
        F = f1 + f2 + f3 + f4
        M1 = L * (f2 - f4)
        M2 = L * (f3 - f1)
        if veh[P_YAW_ROTORS] > 0.5:
            M3 = veh[P_KM] / kf * (f1 - f2 + f3 - f4)
        for i in range(4):
            out[13 + i] = k_motor * (omega_des[i] - x[13 + i])
    else:
        for i in range(4):
            out[13 + i] = 0.0
    qw, qx, qy, qz = x[6], x[7], x[8], x[9]
    p, q, r = x[10], x[11], x[12]
    # R_wb columns (quaternion to rotation, as rotation.quat_to_rot, inlined: no allocation)
    r00 = 1.0 - 2.0 * (qy * qy + qz * qz)
    r01 = 2.0 * (qx * qy - qw * qz)
    r02 = 2.0 * (qx * qz + qw * qy)
    r10 = 2.0 * (qx * qy + qw * qz)
    r11 = 1.0 - 2.0 * (qx * qx + qz * qz)
    r12 = 2.0 * (qy * qz - qw * qx)
    r20 = 2.0 * (qx * qz - qw * qy)
    r21 = 2.0 * (qy * qz + qw * qx)
    r22 = 1.0 - 2.0 * (qx * qx + qy * qy)
    vx, vy, vz = x[3], x[4], x[5]
    # drag: v_b = R_wbᵀ v_w, f_b = -D v_b, f_w = R_wb f_b
    vbx = r00 * vx + r10 * vy + r20 * vz
    vby = r01 * vx + r11 * vy + r21 * vz
    vbz = r02 * vx + r12 * vy + r22 * vz
    fbx = -veh[P_DX] * vbx
    fby = -veh[P_DY] * vby
    fbz = -veh[P_DZ] * vbz + F
    out[0], out[1], out[2] = vx, vy, vz
    out[3] = (r00 * fbx + r01 * fby + r02 * fbz) / m
    out[4] = (r10 * fbx + r11 * fby + r12 * fbz) / m
    out[5] = (r20 * fbx + r21 * fby + r22 * fbz) / m - g
    kq = QUAT_GAIN * (1.0 - (qw * qw + qx * qx + qy * qy + qz * qz))
    out[6] = 0.5 * (-qx * p - qy * q - qz * r) + kq * qw
    out[7] = 0.5 * (qw * p + qy * r - qz * q) + kq * qx
    out[8] = 0.5 * (qw * q - qx * r + qz * p) + kq * qy
    out[9] = 0.5 * (qw * r + qx * q - qy * p) + kq * qz
    out[10] = (M1 - (q * izz * r - r * iyy * q)) / ixx
    out[11] = (M2 - (r * ixx * p - p * izz * r)) / iyy
    out[12] = (M3 - (p * iyy * q - q * ixx * p)) / izz


@jit
def rk4_step(x, wrench, omega_des, veh, dt, k1, k2, k3, k4, xt) -> None:
    """One classical RK4 step of length dt [s] in place on x, inputs held (zero-order hold)."""
    n = x.shape[0]
    derivative(x, wrench, omega_des, veh, k1)
    for i in range(n):
        xt[i] = x[i] + 0.5 * dt * k1[i]
    derivative(xt, wrench, omega_des, veh, k2)
    for i in range(n):
        xt[i] = x[i] + 0.5 * dt * k2[i]
    derivative(xt, wrench, omega_des, veh, k3)
    for i in range(n):
        xt[i] = x[i] + dt * k3[i]
    derivative(xt, wrench, omega_des, veh, k4)
    for i in range(n):
        x[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])


@jit
def rotor_speed_command(thrust, veh, out) -> None:
    """ω_i = sqrt(F_i / kF) [rpm] for rotor thrusts thrust (4,) [N]."""
    kf = veh[P_KF]
    for i in range(4):
        out[i] = math.sqrt(max(thrust[i], 0.0) / kf)


def initial_state(vehicle: Vehicle, position_m, *, velocity_mps=(0.0, 0.0, 0.0),
                  quat_wb=(1.0, 0.0, 0.0, 0.0), omega_b=(0.0, 0.0, 0.0)) -> np.ndarray:
    """(N_STATE,) state at position_m (3,) [m]; at rest and level by default, rotors at hover speed."""
    from quadsim import _validate as v

    x = np.zeros(N_STATE)
    x[0:3] = v.vector("start", position_m, 3)
    x[3:6] = v.vector("velocity_mps", velocity_mps, 3)
    q = np.asarray(v.vector("quat_wb", quat_wb, 4))
    nq = float(np.linalg.norm(q))
    if nq == 0.0:
        raise ValueError("quat_wb: must be non-zero")
    x[6:10] = q / nq
    x[10:13] = v.vector("omega_b", omega_b, 3)
    x[13:17] = vehicle.rotor_speed_rpm(vehicle.hover_thrust_N / 4.0)
    return x


def state_derivative(x: np.ndarray, wrench: np.ndarray, vehicle: Vehicle, *,
                     omega_des_rpm: np.ndarray | None = None) -> np.ndarray:
    """ẋ (N_STATE,) of state x (N_STATE,) under an applied wrench (4,) = (F [N], M [N·m]) —
    no rotor limits applied here (see `mix`)."""
    out = np.empty(N_STATE)
    od = np.zeros(4) if omega_des_rpm is None else np.asarray(omega_des_rpm, dtype=float)
    derivative(np.asarray(x, dtype=float), np.asarray(wrench, dtype=float), od, vehicle.packed(), out)
    return out
