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

from quadsim.kernel.jit import jit
from quadsim.kernel.layout import (
    N_STATE,
    P_A0,
    P_A1,
    P_A2,
    P_B0,
    P_B1,
    P_B2,
    P_DX,
    P_DY,
    P_DZ,
    P_FMAX,
    P_FMIN,
    P_G,
    P_GAMMA,
    P_IDENTIFIED,
    P_INV_2L,
    P_INV_4GAMMA,
    P_INV_IXX,
    P_INV_IYY,
    P_INV_IZZ,
    P_INV_MASS,
    P_IXX,
    P_IYY,
    P_IZZ,
    P_JPROP,
    P_KAPPA,
    P_KDN1,
    P_KDN2,
    P_KF,
    P_KUP1,
    P_KUP2,
    P_L,
    P_MIX,
    P_MOTOR_K,
    P_YAW_ROTORS,
)
from quadsim.kernel.rotation import quat_to_rot_tuple

QUAT_GAIN = 2.0  # [1/s] the course simulator's pull of |q| back to 1: q̇ += K(1 - |q|²)q


@jit(inline=True)
def mix(u_cmd, veh):
    """Commanded wrench u_cmd (F [N], M1, M2, M3 [N·m]) -> (rotor thrusts (f1..f4) [N] after the
    per-rotor limits, the wrench they produce (F, M1, M2, M3), True when any rotor hit a limit).

    Course simulator (veh yaw flag 0): F, M1, M2 are allocated to the rotors ignoring M3, each
    rotor is clamped to [Fmin, Fmax], F, M1, M2 are recomputed from the clamped thrusts and M3 is
    passed through. With the yaw flag set, M3 is allocated too (M3 = γ(F1 - F2 + F3 - F4),
    γ = kM/kF) and recomputed from the clamped thrusts. A NaN command gives minimum thrust.
    """
    inv_2l = veh[P_INV_2L]
    fmin, fmax = veh[P_FMIN], veh[P_FMAX]
    yaw = veh[P_YAW_ROTORS] > 0.5
    F, M1, M2, M3 = u_cmd[0], u_cmd[1], u_cmd[2], u_cmd[3]
    y = M3 * veh[P_INV_4GAMMA] if yaw else 0.0
    a = 0.25 * F - M2 * inv_2l + y
    b = 0.25 * F + M1 * inv_2l - y
    c = 0.25 * F + M2 * inv_2l + y
    d = 0.25 * F - M1 * inv_2l - y
    f1 = min(max(a, fmin), fmax) if a == a else fmin
    f2 = min(max(b, fmin), fmax) if b == b else fmin
    f3 = min(max(c, fmin), fmax) if c == c else fmin
    f4 = min(max(d, fmin), fmax) if d == d else fmin
    hit = f1 != a or f2 != b or f3 != c or f4 != d
    f = (f1, f2, f3, f4)
    return f, rotor_wrench(f, M3, veh), hit


@jit(inline=True)
def rotor_wrench(f, m3_passed, veh):
    """The one rotor → wrench map: rotor thrusts f (f1..f4) [N] give F = Σf_i, M1 = L(f2 − f4),
    M2 = L(f3 − f1) and, with the yaw through the rotors, M3 = γ(f1 − f2 + f3 − f4), γ = kM/kF
    (report eq. 2); else M3 = m3_passed (the course simulator's unclamped yaw moment)."""
    L = veh[P_L]
    m3 = veh[P_GAMMA] * (f[0] - f[1] + f[2] - f[3]) if veh[P_YAW_ROTORS] > 0.5 else m3_passed
    return (f[0] + f[1] + f[2] + f[3], L * (f[1] - f[3]), L * (f[2] - f[0]), m3)


@jit(inline=True)
def actuate(u_cmd, veh, veh_model, same):
    """The controller's commanded wrench u_cmd through the rotors: (rotor thrusts [N], applied
    wrench (F, M1, M2, M3), a rotor at a limit). The mixer is the controller's: the model vehicle
    veh_model's allocation and limits give the commanded rotor thrusts, hence the commanded rotor
    speeds ω = √(f/kF_model). The plant veh turns those speeds into thrust kF_plant·ω² and, with
    its own arm length and kM/kF, into the wrench. same: plant and model are the same vehicle
    (then this is `mix` exactly)."""
    thrust, wrench, sat = mix(u_cmd, veh_model)
    if not same:
        r = veh[P_KF] / veh_model[P_KF]
        thrust = (thrust[0] * r, thrust[1] * r, thrust[2] * r, thrust[3] * r)
        wrench = rotor_wrench(thrust, u_cmd[3], veh)
    return thrust, wrench, sat


@jit(inline=True)
def same_vehicle(veh, veh_model) -> bool:
    """True when two packed vehicles are equal entry by entry."""
    for i in range(veh.shape[0]):
        if veh[i] != veh_model[i]:
            return False
    return True


@jit(inline=True)
def rotor_speed(thrust, veh):
    """(ω1..ω4) [rpm] = sqrt(F_i / kF) for rotor thrusts (f1..f4) [N]."""
    kf = veh[P_KF]
    return (
        math.sqrt(max(thrust[0], 0.0) / kf),
        math.sqrt(max(thrust[1], 0.0) / kf),
        math.sqrt(max(thrust[2], 0.0) / kf),
        math.sqrt(max(thrust[3], 0.0) / kf),
    )


# ---- identified rotors (Vehicle.rotor_model "identified"; drone-models' first-principles rotor model) ----

RAD_S_PER_RPM = 2.0 * math.pi / 60.0


@jit(inline=True)
def mix_identified(u_cmd, veh):
    """Commanded wrench u_cmd (F [N], M1, M2, M3 [N·m]) -> (rotor thrusts f (4) [N] within the
    per-rotor limits, the commanded rotor speeds [rpm], True when any rotor hit a limit), with the
    mixer of an identified vehicle: f = (F + (M1/L)·S₀ + (M2/L)·S₁ + (M3/κ)·S₂)/4 for the "x" layout
    (the roll and pitch terms twice for "+", whose rows hold two rotors each), each clipped to
    [Fmin, Fmax] (all zero when F = 0, as the firmware's power distribution; a NaN command gives
    the minimum; motors off is no limit), ω the thrust polynomial's positive root: drone-controllers'
    force_torque2rotor_vel, the firmware's power distribution in SI units."""
    F, M1, M2, M3 = u_cmd[0], u_cmd[1], u_cmd[2], u_cmd[3]
    L = veh[P_L]
    t1, t2, t3 = M1 * (1.0 / L), M2 * (1.0 / L), M3 * (1.0 / veh[P_KAPPA])
    if veh[P_MIX] == 0.0 or veh[P_MIX + 2] == 0.0:  # "+": two rotors per roll / pitch row (Sᵣ·Sᵣ = 2, not 4)
        t1, t2 = 2.0 * t1, 2.0 * t2
    f0, c0, h0 = _rotor_command(veh, 0, t1, t2, t3, F)
    f1, c1, h1 = _rotor_command(veh, 1, t1, t2, t3, F)
    f2, c2, h2 = _rotor_command(veh, 2, t1, t2, t3, F)
    f3, c3, h3 = _rotor_command(veh, 3, t1, t2, t3, F)
    return (f0, f1, f2, f3), (c0, c1, c2, c3), h0 or h1 or h2 or h3


@jit(inline=True)
def _rotor_command(veh, i, t1, t2, t3, F):
    """Rotor i's share of the mixer (`mix_identified`): (thrust [N], speed [rpm], at a limit)."""
    raw = (t1 * veh[P_MIX + i] + t2 * veh[P_MIX + 4 + i] + t3 * veh[P_MIX + 8 + i] + F) / 4.0
    if F == 0.0:
        f = 0.0
    elif raw == raw:
        f = min(max(raw, veh[P_FMIN]), veh[P_FMAX])
    else:
        f = veh[P_FMIN]
    a0, a1, a2 = veh[P_A0], veh[P_A1], veh[P_A2]
    return f, (-a1 + math.sqrt(a1 * a1 - 4.0 * a2 * (a0 - f))) / (2.0 * a2), f != raw and F != 0.0


@jit(inline=True)
def identified_wrench(w, veh):
    """Rotor speeds w (4-tuple) [rpm] -> (rotor thrusts (4) [N], the wrench (F, M1, M2, M3) they
    and the rotors' drag torques give): f_i = a0 + a1·ω_i + a2·ω_i², τ_i = b0 + b1·ω_i + b2·ω_i²,
    F = Σf, M1 = L·S₀·f, M2 = L·S₁·f, M3 = S₂·τ (the gyroscopic terms: `identified_dot`)."""
    a0, a1, a2 = veh[P_A0], veh[P_A1], veh[P_A2]
    b0, b1, b2 = veh[P_B0], veh[P_B1], veh[P_B2]
    f0 = a0 + a1 * w[0] + a2 * w[0] * w[0]
    f1 = a0 + a1 * w[1] + a2 * w[1] * w[1]
    f2 = a0 + a1 * w[2] + a2 * w[2] * w[2]
    f3 = a0 + a1 * w[3] + a2 * w[3] * w[3]
    tau0 = b0 + b1 * w[0] + b2 * w[0] * w[0]
    tau1 = b0 + b1 * w[1] + b2 * w[1] * w[1]
    tau2 = b0 + b1 * w[2] + b2 * w[2] * w[2]
    tau3 = b0 + b1 * w[3] + b2 * w[3] * w[3]
    L = veh[P_L]
    m1 = L * (veh[P_MIX] * f0 + veh[P_MIX + 1] * f1 + veh[P_MIX + 2] * f2 + veh[P_MIX + 3] * f3)
    m2 = L * (veh[P_MIX + 4] * f0 + veh[P_MIX + 5] * f1 + veh[P_MIX + 6] * f2 + veh[P_MIX + 7] * f3)
    m3 = veh[P_MIX + 8] * tau0 + veh[P_MIX + 9] * tau1 + veh[P_MIX + 10] * tau2 + veh[P_MIX + 11] * tau3
    return (f0, f1, f2, f3), (f0 + f1 + f2 + f3, m1, m2, m3)


@jit(inline=True)
def rotor_rate(u, w, veh):
    """ω̇ [rpm/s] of one rotor at speed w [rpm] commanded to u [rpm]: k_up1·(u − w) + k_up2·(u² − w²)
    while u > w (spinning up), else the spin-down coefficients (drone-models' rotor dynamics)."""
    if u > w:
        return veh[P_KUP1] * (u - w) + veh[P_KUP2] * (u * u - w * w)
    return veh[P_KDN1] * (u - w) + veh[P_KDN2] * (u * u - w * w)


@jit(inline=True)
def identified_dot(x, omega_des, veh, wind):
    """ẋ as a 17-tuple for an identified vehicle: the rotor speeds x[13:17] [rpm] follow the
    commands omega_des [rpm] (`rotor_rate`), their thrusts and drag torques give the wrench
    (`identified_wrench`), and the propellers add their gyroscopic and spin-up torques: with
    s = S₂ (the yaw row: the sign of each rotor's drag torque on the body, opposite to its spin),
    h = J_p·Σ s_i·Ω_i and ḣ = J_p·Σ s_i·Ω̇_i (Ω in rad/s), the body feels
    −ω_b × (0, 0, −h) − (0, 0, −ḣ) = (q·h, −p·h, ḣ)."""
    w = (x[13], x[14], x[15], x[16])
    wd = (rotor_rate(omega_des[0], w[0], veh), rotor_rate(omega_des[1], w[1], veh),
          rotor_rate(omega_des[2], w[2], veh), rotor_rate(omega_des[3], w[3], veh))
    _, (F, M1, M2, M3) = identified_wrench(w, veh)
    s0, s1, s2, s3 = veh[P_MIX + 8], veh[P_MIX + 9], veh[P_MIX + 10], veh[P_MIX + 11]
    jp = veh[P_JPROP] * RAD_S_PER_RPM
    h = jp * (s0 * w[0] + s1 * w[1] + s2 * w[2] + s3 * w[3])
    hd = jp * (s0 * wd[0] + s1 * wd[1] + s2 * wd[2] + s3 * wd[3])
    d = rigid_body_dot(x, F, M1 + x[11] * h, M2 - x[10] * h, M3 + hd, veh, wind)
    return d + wd


@jit(inline=True)
def rk4_identified(x, omega_des, veh, dt, wind):
    """One classical RK4 step of length dt [s] of an identified vehicle's 17-tuple x, the rotor
    commands held over the step; returns the new 17-tuple."""
    k1 = k2 = k3 = k = identified_dot(x, omega_des, veh, wind)
    for stage in range(1, 4):  # stages 2-4 from one call site: numba inlines it twice, not four times
        k = identified_dot(_axpy17(x, dt if stage == 3 else 0.5 * dt, k), omega_des, veh, wind)
        if stage == 1:
            k2 = k
        elif stage == 2:
            k3 = k
    return _combine17(x, dt / 6.0, k1, k2, k3, k)


# The hot loop carries the state as tuples of floats (held in registers by numba): 3-4x faster
# than arrays, whose possible aliasing blocks the optimiser. Arrays are used at the edges only.
# With ideal motors the loop integrates the 13 rigid-body states alone (rk4_rigid); with motor
# lag it integrates all N_STATE = 17 (rk4).


@jit(inline=True)
def as_tuple(a):
    """The first N_STATE entries of array a as a tuple."""
    return (
        a[0],
        a[1],
        a[2],
        a[3],
        a[4],
        a[5],
        a[6],
        a[7],
        a[8],
        a[9],
        a[10],
        a[11],
        a[12],
        a[13],
        a[14],
        a[15],
        a[16],
    )


@jit(inline=True)
def _axpy13(x, h, k):
    """x[:13] + h·k[:13] as a 13-tuple."""
    return (
        x[0] + h * k[0],
        x[1] + h * k[1],
        x[2] + h * k[2],
        x[3] + h * k[3],
        x[4] + h * k[4],
        x[5] + h * k[5],
        x[6] + h * k[6],
        x[7] + h * k[7],
        x[8] + h * k[8],
        x[9] + h * k[9],
        x[10] + h * k[10],
        x[11] + h * k[11],
        x[12] + h * k[12],
    )


@jit(inline=True)
def _axpy17(x, h, k):
    """x + h·k for 17-tuples."""
    return _axpy13(x, h, k) + (x[13] + h * k[13], x[14] + h * k[14], x[15] + h * k[15], x[16] + h * k[16])


@jit(inline=True)
def _combine13(x, h6, k1, k2, k3, k4):
    """x + h/6·(k1 + 2k2 + 2k3 + k4) over the first 13 entries (h6 = h/6)."""
    return (
        x[0] + h6 * (k1[0] + 2.0 * (k2[0] + k3[0]) + k4[0]),
        x[1] + h6 * (k1[1] + 2.0 * (k2[1] + k3[1]) + k4[1]),
        x[2] + h6 * (k1[2] + 2.0 * (k2[2] + k3[2]) + k4[2]),
        x[3] + h6 * (k1[3] + 2.0 * (k2[3] + k3[3]) + k4[3]),
        x[4] + h6 * (k1[4] + 2.0 * (k2[4] + k3[4]) + k4[4]),
        x[5] + h6 * (k1[5] + 2.0 * (k2[5] + k3[5]) + k4[5]),
        x[6] + h6 * (k1[6] + 2.0 * (k2[6] + k3[6]) + k4[6]),
        x[7] + h6 * (k1[7] + 2.0 * (k2[7] + k3[7]) + k4[7]),
        x[8] + h6 * (k1[8] + 2.0 * (k2[8] + k3[8]) + k4[8]),
        x[9] + h6 * (k1[9] + 2.0 * (k2[9] + k3[9]) + k4[9]),
        x[10] + h6 * (k1[10] + 2.0 * (k2[10] + k3[10]) + k4[10]),
        x[11] + h6 * (k1[11] + 2.0 * (k2[11] + k3[11]) + k4[11]),
        x[12] + h6 * (k1[12] + 2.0 * (k2[12] + k3[12]) + k4[12]),
    )


@jit(inline=True)
def _combine17(x, h6, k1, k2, k3, k4):
    """x + h/6·(k1 + 2k2 + 2k3 + k4) for 17-tuples (h6 = h/6)."""
    return _combine13(x, h6, k1, k2, k3, k4) + (
        x[13] + h6 * (k1[13] + 2.0 * (k2[13] + k3[13]) + k4[13]),
        x[14] + h6 * (k1[14] + 2.0 * (k2[14] + k3[14]) + k4[14]),
        x[15] + h6 * (k1[15] + 2.0 * (k2[15] + k3[15]) + k4[15]),
        x[16] + h6 * (k1[16] + 2.0 * (k2[16] + k3[16]) + k4[16]),
    )


@jit(inline=True)
def rigid_body_dot(x, F, M1, M2, M3, veh, wind):
    """ẋ[0:13] as a 13-tuple for state x (tuple or array; entries 0..12 read) under thrust F [N]
    along b3 and body moments (M1, M2, M3) [N·m], in the wind `wind` (3-tuple, W) [m/s]:

    m·v̇_w = -m·g·e3 + R_wb·(0, 0, F) - R_wb·D·R_wbᵀ·(v_w − wind)     (report eq. 3 plus drag)
    I·ω̇_b = M - ω_b × (I·ω_b)                                        (report eq. 4)
    q̇ = ½·q ⊗ (0, ω_b) + K(1 - |q|²)·q
    """
    ixx, iyy, izz = veh[P_IXX], veh[P_IYY], veh[P_IZZ]
    vx, vy, vz = x[3], x[4], x[5]
    ax, ay, az = vx - wind[0], vy - wind[1], vz - wind[2]  # velocity relative to the air
    qw, qx, qy, qz = x[6], x[7], x[8], x[9]
    p, q, r = x[10], x[11], x[12]
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = quat_to_rot_tuple(qw, qx, qy, qz)
    # drag: v_b = R_wbᵀ (v_w − wind), f_b = -D v_b (+ thrust along b3), f_w = R_wb f_b
    vbx = r00 * ax + r10 * ay + r20 * az
    vby = r01 * ax + r11 * ay + r21 * az
    vbz = r02 * ax + r12 * ay + r22 * az
    fbx = -veh[P_DX] * vbx
    fby = -veh[P_DY] * vby
    fbz = -veh[P_DZ] * vbz + F
    inv_m = veh[P_INV_MASS]
    kq = QUAT_GAIN * (1.0 - (qw * qw + qx * qx + qy * qy + qz * qz))
    return (
        vx,
        vy,
        vz,
        (r00 * fbx + r01 * fby + r02 * fbz) * inv_m,
        (r10 * fbx + r11 * fby + r12 * fbz) * inv_m,
        (r20 * fbx + r21 * fby + r22 * fbz) * inv_m - veh[P_G],
        0.5 * (-qx * p - qy * q - qz * r) + kq * qw,
        0.5 * (qw * p + qy * r - qz * q) + kq * qx,
        0.5 * (qw * q - qx * r + qz * p) + kq * qy,
        0.5 * (qw * r + qx * q - qy * p) + kq * qz,
        (M1 - (izz - iyy) * q * r) * veh[P_INV_IXX],
        (M2 - (ixx - izz) * r * p) * veh[P_INV_IYY],
        (M3 - (iyy - ixx) * p * q) * veh[P_INV_IZZ],
    )


@jit(inline=True)
def state_dot(x, wrench, omega_des, veh, wind):
    """ẋ as a 17-tuple for state x (17-tuple or array), applied wrench (F [N], M1, M2, M3 [N·m])
    and rotor speed command omega_des (4,) [rpm] (both arrays or 4-tuples).
    With motor lag (veh motor gain k > 0): ω̇_i = k(ω_des,i - ω_i), and F, M1, M2 (and M3 when the
    yaw goes through the rotors) come from the rotor states, F_i = kF·ω_i²; else ω̇ = 0 and the
    wrench acts directly."""
    k_motor = veh[P_MOTOR_K]
    if k_motor > 0.0:
        kf = veh[P_KF]
        w = rotor_wrench((kf * x[13] * x[13], kf * x[14] * x[14], kf * x[15] * x[15], kf * x[16] * x[16]),
                         wrench[3], veh)
        d = rigid_body_dot(x, w[0], w[1], w[2], w[3], veh, wind)
        return d + (
            k_motor * (omega_des[0] - x[13]),
            k_motor * (omega_des[1] - x[14]),
            k_motor * (omega_des[2] - x[15]),
            k_motor * (omega_des[3] - x[16]),
        )
    d = rigid_body_dot(x, wrench[0], wrench[1], wrench[2], wrench[3], veh, wind)
    return d + (0.0, 0.0, 0.0, 0.0)


@jit
def derivative(x, wrench, omega_des, veh, wind, out) -> None:
    """Array form of state_dot (of identified_dot for an identified vehicle, whose wrench comes
    from its rotors: `wrench` is then unused): ẋ (N_STATE,) into out for x (N_STATE,), wind (3,) [m/s]."""
    if veh[P_IDENTIFIED] > 0.5:
        d = identified_dot(as_tuple(x), omega_des, veh, (wind[0], wind[1], wind[2]))
    else:
        d = state_dot(as_tuple(x), wrench, omega_des, veh, (wind[0], wind[1], wind[2]))
    for i in range(N_STATE):
        out[i] = d[i]


@jit(inline=True)
def rk4_rigid(x, wrench, veh, dt, wind):
    """One classical RK4 step of length dt [s] of the rigid-body state x[:13] (tuple) under a
    wrench held over the step (zero-order hold, ideal motors); returns the new 13-tuple."""
    F, M1, M2, M3 = wrench[0], wrench[1], wrench[2], wrench[3]
    k1 = k2 = k3 = k = rigid_body_dot(x, F, M1, M2, M3, veh, wind)
    for stage in range(1, 4):  # stages 2-4 from one call site: numba inlines it twice, not four times
        k = rigid_body_dot(_axpy13(x, dt if stage == 3 else 0.5 * dt, k), F, M1, M2, M3, veh, wind)
        if stage == 1:
            k2 = k
        elif stage == 2:
            k3 = k
    return _combine13(x, dt / 6.0, k1, k2, k3, k)


@jit(inline=True)
def rk4(x, wrench, omega_des, veh, dt, wind):
    """One classical RK4 step of length dt [s] of the full 17-tuple x (rotor states included),
    inputs held over the step; returns the new 17-tuple."""
    k1 = k2 = k3 = k = state_dot(x, wrench, omega_des, veh, wind)
    for stage in range(1, 4):  # stages 2-4 from one call site: numba inlines it twice, not four times
        k = state_dot(_axpy17(x, dt if stage == 3 else 0.5 * dt, k), wrench, omega_des, veh, wind)
        if stage == 1:
            k2 = k
        elif stage == 2:
            k3 = k
    return _combine17(x, dt / 6.0, k1, k2, k3, k)


@jit
def rk4_step(x, wrench, omega_des, veh, dt) -> None:
    """Array form of rk4: one step in place on x (N_STATE,)."""
    y = rk4(as_tuple(x), wrench, omega_des, veh, dt, (0.0, 0.0, 0.0))
    for i in range(N_STATE):
        x[i] = y[i]


def state_derivative(
    x: np.ndarray, wrench: np.ndarray, vehicle, *, omega_des_rpm: np.ndarray | None = None,
    wind_mps=(0.0, 0.0, 0.0),
) -> np.ndarray:
    """ẋ (N_STATE,) of state x (N_STATE,) for a quadsim.Vehicle under an applied wrench (4,) = (F [N], M [N·m]) in the
    wind wind_mps (3,) [m/s] — no rotor limits applied here (see `mix`)."""
    out = np.empty(N_STATE)
    od = np.zeros(4) if omega_des_rpm is None else np.asarray(omega_des_rpm, dtype=float)
    derivative(np.asarray(x, dtype=float), np.asarray(wrench, dtype=float), od, vehicle.packed(),
               np.asarray(wind_mps, dtype=float), out)
    return out
