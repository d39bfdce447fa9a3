"""The Crazyflie firmware's Mellinger controller, compiled: a port of drone-controllers'
`drone_controllers/mellinger/control.py` (utiasDSL, v0.1.0), itself a port of the firmware's
`src/modules/src/controller/controller_mellinger.c` (bitcraze/crazyflie-firmware; line numbers
below are those of that file at commit 2a18fc29, Aug 2026). Frames as the rest of the kernel: W is
z-up, q_wb = (w, x, y, z) (drone-controllers takes scipy's x, y, z, w), ω_b in rad/s.

Split as drone-controllers splits it, into the loop's two stages:

    mellinger_outer   state2attitude (control.py l. 20-132; firmware l. 145-235 and 305)
        e_p = p_d − p, e_v = v_d − v, i ← clip(i + e_p·dt, ±i_range)
        F_des = m_c(a_d + g e3) + kp∘e_p + kd∘e_v + ki∘i           [N]  (m_c the gains' mass)
        z_d = F_des/‖F_des‖, y_d = z_d × (cos ψ_d, sin ψ_d, 0)/‖·‖, x_d = y_d × z_d
        cmd = (F, roll, pitch, yaw of R_d = [x_d y_d z_d], 0)
        F = pwm2force(massThrust·(F_des·R e3), 4·f_max, pwm_max): the firmware's thrust in PWM
            (massThrust [PWM/N]) read back in N, so F ≠ F_des·R e3 unless massThrust = pwm_max/(4 f_max)
    mellinger_inner   attitude2force_torque (control.py l. 135-251; firmware l. 238-333, and
                      power_distribution_quadrotor.c's powerDistributionLegacy)
        e_R = vee(R_dᵀR − RᵀR_d) (no ½, as the firmware), e_ω = −ω (zero rate setpoint)
        d = (ω_prev − ω)/dt with d_z = 0, i_m ← clip(i_m − e_R·dt, ±i_range_m)
        τ_pwm = clip(−kR∘e_R + kw∘e_ω + ki_m∘i_m + kd_omega∘d, ±torque_pwm_max), 0 if F ≤ 0
        pwm_i = F/4·pwm_max/f_max + (τ_x/2, τ_y/2, τ_z)·S[:, i], clipped to [pwm_min, pwm_max]
            unless all four are 0
        f_i = pwm_i·f_max/pwm_max;  wrench = (Σf_i, L·S₀·f, L·S₁·f, κ·S₂·f)
    then the identified vehicles' mixer, `dynamics.mix_identified` = force_torque2rotor_vel
    (control.py l. 261-307; transform.py l. 18-32):
        f_i = (F + (τ_x/L, τ_y/L, τ_z/κ)·S[:, i])/4 clipped to [f_min, f_max] (all 0 if F = 0),
        ω_i = (−a1 + √(a1² − 4a2(a0 − f_i)))/(2a2)  [rpm]

S is the vehicle's 3×4 sign matrix (P_MIX, drone-models' `mixing_matrix`), L its moment arm
(P_L), κ the thrust-to-torque ratio (P_KAPPA), f_min, f_max the per-motor thrust limits (P_FMIN,
P_FMAX), a0..a2 the thrust polynomial in rpm (P_A0..P_A2), the PWM range P_PWM_MIN, P_PWM_MAX.
Like drone-controllers, and unlike the firmware: the firmware's pitch-axis flips (l. 264, 271,
275) and the yaw sign of its output (l. 317) are folded into S; both the position and the attitude
stage may run at their own rate (the firmware runs the whole controller at ATTITUDE_RATE, 500 Hz,
l. 135-139); the integrals are not reset when the thrust command is ≤ 0 (firmware l. 332); the D
term's first update uses ω_prev = 0 (drone-controllers' prev_ang_vel=None; the firmware skips the
D term on its first update, l. 277); the yaw setpoint is always absolute (l. 164).

Memory (mem, the loop's per-run scratch, zero at a run's start; layout.M_MEL_*): mem[0:3] the
position integral [m·s], mem[3:6] the attitude integral [s], mem[6:9] the last ω_b [rad/s].
"""

from __future__ import annotations

import math

from quadsim.kernel.jit import jit
from quadsim.kernel.layout import (
    G_MEL_I_RANGE,
    G_MEL_I_RANGE_M,
    G_MEL_KD,
    G_MEL_KD_OMEGA,
    G_MEL_KI,
    G_MEL_KI_M,
    G_MEL_KP,
    G_MEL_KR,
    G_MEL_KW,
    G_MEL_MASS,
    G_MEL_MASS_THRUST,
    G_MEL_TORQUE_PWM_MAX,
    M_MEL_ATT_I,
    M_MEL_POS_I,
    M_MEL_PREV_OMEGA,
    P_FMAX,
    P_G,
    P_KAPPA,
    P_L,
    P_MIX,
    P_PWM_MAX,
    P_PWM_MIN,
    REF_ACC,
    REF_COS_YAW,
    REF_POS,
    REF_SIN_YAW,
    REF_VEL,
)
from quadsim.kernel.rotation import quat_to_rot_tuple


@jit(inline=True)
def _clip(x, lo, hi):
    return min(max(x, lo), hi)


@jit(inline=True)
def _unit_rot(q0, q1, q2, q3):
    """R_wb (row-major 9-tuple) of the quaternion (w, x, y, z) normalised first, as scipy's
    Rotation.from_quat does."""
    n = 1.0 / math.sqrt(q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)
    return quat_to_rot_tuple(q0 * n, q1 * n, q2 * n, q3 * n)


@jit(inline=True)
def rpy_xyz_from_rot(r):
    """(roll, pitch, yaw) [rad] of a rotation matrix (row-major 9-tuple) in the 'xyz' extrinsic
    convention (scipy's as_euler("xyz")): R = Rz(yaw)·Ry(pitch)·Rx(roll), so R20 = −sin(pitch),
    (R21, R22) = cos(pitch)·(sin roll, cos roll), (R10, R00) = cos(pitch)·(sin yaw, cos yaw).
    The pitch by atan2, not asin, so it keeps full precision near ±π/2."""
    return (math.atan2(r[7], r[8]), math.atan2(-r[6], math.sqrt(r[7] * r[7] + r[8] * r[8])),
            math.atan2(r[3], r[0]))


@jit(inline=True)
def rot_from_rpy_xyz(roll, pitch, yaw):
    """R = Rz(yaw)·Ry(pitch)·Rx(roll) (row-major 9-tuple): scipy's from_euler("xyz", …)."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return (cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr,
            sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr,
            -sp, cp * sr, cp * cr)


@jit(inline=True)
def mellinger_outer(ref, k, s, gains, veh, cmd, mem, dt):
    """The position stage (drone-controllers' state2attitude, control.py l. 71-132; firmware
    controller_mellinger.c l. 145-235, 305) at reference row k for the measurement s (13-tuple),
    outer period dt [s]. Updates the position integral mem[0:3]. Returns cmd = (F [N], roll_des,
    pitch_des, yaw_des [rad] ('xyz' extrinsic angles of the desired rotation), 0.0)."""
    ep0 = ref[k, REF_POS] - s[0]
    ep1 = ref[k, REF_POS + 1] - s[1]
    ep2 = ref[k, REF_POS + 2] - s[2]
    ev0 = ref[k, REF_VEL] - s[3]
    ev1 = ref[k, REF_VEL + 1] - s[4]
    ev2 = ref[k, REF_VEL + 2] - s[5]
    i0 = _clip(mem[M_MEL_POS_I] + ep0 * dt, -gains[G_MEL_I_RANGE], gains[G_MEL_I_RANGE])
    i1 = _clip(mem[M_MEL_POS_I + 1] + ep1 * dt, -gains[G_MEL_I_RANGE + 1], gains[G_MEL_I_RANGE + 1])
    i2 = _clip(mem[M_MEL_POS_I + 2] + ep2 * dt, -gains[G_MEL_I_RANGE + 2], gains[G_MEL_I_RANGE + 2])
    mem[M_MEL_POS_I], mem[M_MEL_POS_I + 1], mem[M_MEL_POS_I + 2] = i0, i1, i2
    mass = gains[G_MEL_MASS]
    t0 = (mass * ref[k, REF_ACC] + gains[G_MEL_KP] * ep0 + gains[G_MEL_KD] * ev0 + gains[G_MEL_KI] * i0)
    t1 = (mass * ref[k, REF_ACC + 1] + gains[G_MEL_KP + 1] * ep1 + gains[G_MEL_KD + 1] * ev1
          + gains[G_MEL_KI + 1] * i1)
    t2 = (mass * (ref[k, REF_ACC + 2] + veh[P_G]) + gains[G_MEL_KP + 2] * ep2 + gains[G_MEL_KD + 2] * ev2
          + gains[G_MEL_KI + 2] * i2)
    r = _unit_rot(s[6], s[7], s[8], s[9])
    current = t0 * r[2] + t1 * r[5] + t2 * r[8]  # F_des · R e3
    n = 1.0 / math.sqrt(t0 * t0 + t1 * t1 + t2 * t2)
    z0, z1, z2 = t0 * n, t1 * n, t2 * n
    c, sn = ref[k, REF_COS_YAW], ref[k, REF_SIN_YAW]
    y0, y1, y2 = -z2 * sn, z2 * c, z0 * sn - z1 * c  # z_d × (cos ψ, sin ψ, 0)
    n = 1.0 / math.sqrt(y0 * y0 + y1 * y1 + y2 * y2)
    y0, y1, y2 = y0 * n, y1 * n, y2 * n
    x0, x1, x2 = y1 * z2 - y2 * z1, y2 * z0 - y0 * z2, y0 * z1 - y1 * z0
    roll, pitch, yaw = rpy_xyz_from_rot((x0, y0, z0, x1, y1, z1, x2, y2, z2))
    thrust = gains[G_MEL_MASS_THRUST] * current / veh[P_PWM_MAX] * (4.0 * veh[P_FMAX])
    return (thrust, roll, pitch, yaw, 0.0)


@jit(inline=True)
def _pwm_motor(force_pwm, tx, ty, tz, veh, i):
    """Motor i's PWM of the legacy power distribution (control.py l. 254-258): the collective PWM
    plus (τx/2, τy/2, τz)·S[:, i]."""
    return (force_pwm + 0.5 * tx * veh[P_MIX + i] + 0.5 * ty * veh[P_MIX + 4 + i]
            + tz * veh[P_MIX + 8 + i])


@jit(inline=True)
def mellinger_inner(ref, k, cmd, s, gains, veh, mem, dt):
    """The attitude stage (drone-controllers' attitude2force_torque, control.py l. 195-251;
    firmware controller_mellinger.c l. 238-333 and powerDistributionLegacy) for the command cmd
    (F [N], roll, pitch, yaw [rad], ·) and the measurement s (13-tuple), inner period dt [s].
    Updates the attitude integral mem[3:6] and the last rate mem[6:9]. Returns the wrench of the
    PWM-clipped motor forces (F [N], τx, τy, τz [N·m])."""
    force_des = cmd[0]
    rd = rot_from_rpy_xyz(cmd[1], cmd[2], cmd[3])
    r = _unit_rot(s[6], s[7], s[8], s[9])
    # A = R_dᵀR: A[i][j] = column i of R_d · column j of R; e_R = vee(A − Aᵀ)
    a01 = rd[0] * r[1] + rd[3] * r[4] + rd[6] * r[7]
    a10 = rd[1] * r[0] + rd[4] * r[3] + rd[7] * r[6]
    a02 = rd[0] * r[2] + rd[3] * r[5] + rd[6] * r[8]
    a20 = rd[2] * r[0] + rd[5] * r[3] + rd[8] * r[6]
    a12 = rd[1] * r[2] + rd[4] * r[5] + rd[7] * r[8]
    a21 = rd[2] * r[1] + rd[5] * r[4] + rd[8] * r[7]
    er0, er1, er2 = a21 - a12, a02 - a20, a10 - a01
    w0, w1, w2 = s[10], s[11], s[12]
    d0 = (mem[M_MEL_PREV_OMEGA] - w0) / dt  # ((ω_d − ω_d,prev) − (ω − ω_prev))/dt with ω_d = 0
    d1 = (mem[M_MEL_PREV_OMEGA + 1] - w1) / dt
    im0 = _clip(mem[M_MEL_ATT_I] - er0 * dt, -gains[G_MEL_I_RANGE_M], gains[G_MEL_I_RANGE_M])
    im1 = _clip(mem[M_MEL_ATT_I + 1] - er1 * dt, -gains[G_MEL_I_RANGE_M + 1], gains[G_MEL_I_RANGE_M + 1])
    im2 = _clip(mem[M_MEL_ATT_I + 2] - er2 * dt, -gains[G_MEL_I_RANGE_M + 2], gains[G_MEL_I_RANGE_M + 2])
    mem[M_MEL_ATT_I], mem[M_MEL_ATT_I + 1], mem[M_MEL_ATT_I + 2] = im0, im1, im2
    mem[M_MEL_PREV_OMEGA], mem[M_MEL_PREV_OMEGA + 1], mem[M_MEL_PREV_OMEGA + 2] = w0, w1, w2
    tx, ty, tz = 0.0, 0.0, 0.0
    if force_des > 0.0:
        tx = _clip(-gains[G_MEL_KR] * er0 - gains[G_MEL_KW] * w0 + gains[G_MEL_KI_M] * im0
                   + gains[G_MEL_KD_OMEGA] * d0, -gains[G_MEL_TORQUE_PWM_MAX], gains[G_MEL_TORQUE_PWM_MAX])
        ty = _clip(-gains[G_MEL_KR + 1] * er1 - gains[G_MEL_KW + 1] * w1 + gains[G_MEL_KI_M + 1] * im1
                   + gains[G_MEL_KD_OMEGA + 1] * d1, -gains[G_MEL_TORQUE_PWM_MAX + 1],
                   gains[G_MEL_TORQUE_PWM_MAX + 1])
        tz = _clip(-gains[G_MEL_KR + 2] * er2 - gains[G_MEL_KW + 2] * w2 + gains[G_MEL_KI_M + 2] * im2,
                   -gains[G_MEL_TORQUE_PWM_MAX + 2], gains[G_MEL_TORQUE_PWM_MAX + 2])
    fmax, pwm_min, pwm_max = veh[P_FMAX], veh[P_PWM_MIN], veh[P_PWM_MAX]
    force_pwm = force_des / 4.0 / fmax * pwm_max
    p0 = _pwm_motor(force_pwm, tx, ty, tz, veh, 0)
    p1 = _pwm_motor(force_pwm, tx, ty, tz, veh, 1)
    p2 = _pwm_motor(force_pwm, tx, ty, tz, veh, 2)
    p3 = _pwm_motor(force_pwm, tx, ty, tz, veh, 3)
    if p0 == 0.0 and p1 == 0.0 and p2 == 0.0 and p3 == 0.0:
        f0, f1, f2, f3 = 0.0, 0.0, 0.0, 0.0
    else:
        f0 = _clip(p0, pwm_min, pwm_max) / pwm_max * fmax
        f1 = _clip(p1, pwm_min, pwm_max) / pwm_max * fmax
        f2 = _clip(p2, pwm_min, pwm_max) / pwm_max * fmax
        f3 = _clip(p3, pwm_min, pwm_max) / pwm_max * fmax
    return motor_wrench(f0, f1, f2, f3, veh)


@jit(inline=True)
def motor_wrench(f0, f1, f2, f3, veh):
    """The wrench (Σf [N], L·S₀·f, L·S₁·f, κ·S₂·f [N·m]) of the four motor forces f [N] on the vehicle
    whose sign matrix S, moment arm L and thrust-to-torque ratio κ are P_MIX, P_L, P_KAPPA."""
    arm = veh[P_L]
    m = P_MIX
    return (f0 + f1 + f2 + f3,
            arm * (veh[m] * f0 + veh[m + 1] * f1 + veh[m + 2] * f2 + veh[m + 3] * f3),
            arm * (veh[m + 4] * f0 + veh[m + 5] * f1 + veh[m + 6] * f2 + veh[m + 7] * f3),
            veh[P_KAPPA] * (veh[m + 8] * f0 + veh[m + 9] * f1 + veh[m + 10] * f2 + veh[m + 11] * f3))
