"""Compiled controller dispatch.

The controller sees the report's 12-state s (12,) = (p_w [m], v_w [m/s], (φ, θ, ψ) [rad],
ω_b = (p, q, r) [rad/s]) and the reference row ref (REF_COLS,) of `trajectories`.
It runs as two loops (DESIGN §1): the outer loop (position; SimConfig.outer_rate_hz) writes the
command vector cmd (N_CMD,); the inner loop (attitude; SimConfig.inner_rate_hz) turns it into the
commanded wrench (F [N], M1, M2, M3 [N·m]). Single-loop controllers (LQR) do all their work in
the inner loop.
"""

from __future__ import annotations

import math

from quadsim._jit import jit
from quadsim.params import P_G, P_IXX, P_IYY, P_IZZ, P_MASS
from quadsim.rotation import wrap_angle
from quadsim.trajectories import REF_ACC, REF_POS, REF_VEL, REF_YAW, REF_YAW_RATE

CTRL_PD, CTRL_LQR = 0, 1
N_GAINS = 64  # length of every packed gain vector
N_CMD = 5  # outer-loop command: (F [N], φ_des, θ_des, ψ_des [rad], r_des [rad/s])

# PD gain layout
G_KP_POS, G_KD_POS, G_KP_ATT, G_KD_ATT = 0, 3, 6, 9
# LQR gain layout: K (4, 12) row-major, then flags
G_K, G_FEEDFORWARD, G_DESIGN_YAW = 0, 48, 49


@jit
def _pd_outer(ref, s, gains, veh, cmd) -> None:
    """Position loop, report eqs. (6)-(10):
    r̈_des = r̈_T + Kd∘(ṙ_T - ṙ) + Kp∘(r_T - r);  u1 = m(g + r̈_des,3);
    φ_des = (r̈1 sinψ_T - r̈2 cosψ_T)/g,  θ_des = (r̈1 cosψ_T + r̈2 sinψ_T)/g."""
    m, g = veh[P_MASS], veh[P_G]
    a0 = ref[REF_ACC] + gains[G_KD_POS] * (ref[REF_VEL] - s[3]) + gains[G_KP_POS] * (ref[REF_POS] - s[0])
    a1 = (ref[REF_ACC + 1] + gains[G_KD_POS + 1] * (ref[REF_VEL + 1] - s[4])
          + gains[G_KP_POS + 1] * (ref[REF_POS + 1] - s[1]))
    a2 = (ref[REF_ACC + 2] + gains[G_KD_POS + 2] * (ref[REF_VEL + 2] - s[5])
          + gains[G_KP_POS + 2] * (ref[REF_POS + 2] - s[2]))
    psi_t = ref[REF_YAW]
    sp, cp = math.sin(psi_t), math.cos(psi_t)
    cmd[0] = m * (g + a2)
    cmd[1] = (a0 * sp - a1 * cp) / g
    cmd[2] = (a0 * cp + a1 * sp) / g
    cmd[3] = psi_t
    cmd[4] = ref[REF_YAW_RATE]


@jit
def _pd_inner(cmd, s, gains, veh, wrench) -> None:
    """Attitude loop, report eq. (11) and Table 1: M = I·(Kp∘(γ_des - γ) + Kd∘(ω_des - ω_b)),
    ω_des = (0, 0, ψ̇_T); the yaw error is wrapped to [-π, π)."""
    wrench[0] = cmd[0]
    wrench[1] = veh[P_IXX] * (gains[G_KP_ATT] * (cmd[1] - s[6]) - gains[G_KD_ATT] * s[9])
    wrench[2] = veh[P_IYY] * (gains[G_KP_ATT + 1] * (cmd[2] - s[7]) - gains[G_KD_ATT + 1] * s[10])
    wrench[3] = veh[P_IZZ] * (gains[G_KP_ATT + 2] * wrap_angle(cmd[3] - s[8])
                              + gains[G_KD_ATT + 2] * (cmd[4] - s[11]))


@jit
def _lqr(ref, s, gains, veh, wrench) -> None:
    """u = u_ff + K·(q_des - q) (report eqs. 12-13), K designed on A(ψ0), ψ0 = design yaw.

    q_des = (r_T, ṙ_T, φ_ff, θ_ff, ψ_T, 0, 0, ψ̇_T); u_ff = (m·g, 0, 0, 0), or with feedforward
    u_ff = (m(g + r̈_T,3), 0, 0, 0) and (φ_ff, θ_ff) the flat-output tilt of r̈_T (eqs. 7-8).
    The horizontal errors are rotated by ψ_T - ψ0 into the design frame: exact for A(ψ_T)
    whenever Q weights x and y alike (the hover model is yaw-symmetric).
    """
    m, g = veh[P_MASS], veh[P_G]
    psi_t = ref[REF_YAW]
    dpsi = psi_t - gains[G_DESIGN_YAW]
    c, sn = math.cos(dpsi), math.sin(dpsi)
    ff = gains[G_FEEDFORWARD] > 0.5
    phi_ff = 0.0
    theta_ff = 0.0
    f_ff = m * g
    if ff:
        ax, ay = ref[REF_ACC], ref[REF_ACC + 1]
        sp, cp = math.sin(psi_t), math.cos(psi_t)
        phi_ff = (ax * sp - ay * cp) / g
        theta_ff = (ax * cp + ay * sp) / g
        f_ff = m * (g + ref[REF_ACC + 2])
    ex = ref[REF_POS] - s[0]
    ey = ref[REF_POS + 1] - s[1]
    evx = ref[REF_VEL] - s[3]
    evy = ref[REF_VEL + 1] - s[4]
    # world -> design frame: rotate by -(ψ_T - ψ0)
    e0 = c * ex + sn * ey
    e1 = -sn * ex + c * ey
    e2 = ref[REF_POS + 2] - s[2]
    e3 = c * evx + sn * evy
    e4 = -sn * evx + c * evy
    e5 = ref[REF_VEL + 2] - s[5]
    e6 = phi_ff - s[6]
    e7 = theta_ff - s[7]
    e8 = wrap_angle(psi_t - s[8])
    e9 = -s[9]
    e10 = -s[10]
    e11 = ref[REF_YAW_RATE] - s[11]
    for i in range(4):
        k = gains[G_K + 12 * i: G_K + 12 * i + 12]
        wrench[i] = (k[0] * e0 + k[1] * e1 + k[2] * e2 + k[3] * e3 + k[4] * e4 + k[5] * e5
                     + k[6] * e6 + k[7] * e7 + k[8] * e8 + k[9] * e9 + k[10] * e10 + k[11] * e11)
    wrench[0] += f_ff


@jit
def controller_outer(ctrl_id, ref, s, gains, veh, cmd) -> None:
    """Outer-loop update of controller ctrl_id into cmd (N_CMD,)."""
    if ctrl_id == CTRL_PD:
        _pd_outer(ref, s, gains, veh, cmd)


@jit
def controller_inner(ctrl_id, ref, cmd, s, gains, veh, wrench) -> None:
    """Inner-loop update of controller ctrl_id: commanded wrench (4,) into wrench."""
    if ctrl_id == CTRL_PD:
        _pd_inner(cmd, s, gains, veh, wrench)
    elif ctrl_id == CTRL_LQR:
        _lqr(ref, s, gains, veh, wrench)
