"""The control laws as the loop calls them, and the one place where the kernel's integer
controller id meets them (`LAWS`; every other layer reads the registry in
`quadsim.model.controllers`).

The controller sees the measured rigid-body state m (13-tuple) = (p_w [m], v_w [m/s], q_wb
(w, x, y, z), ω_b = (p, q, r) [rad/s]) and the reference table ref (N, REF_COLS) of
`trajectories` (flat outputs up to snap, yaw, its rate and acceleration), read at row k; the laws
that use Euler angles extract them. It runs as two loops (docs/internals.md §2.2): the outer
loop (position; SimConfig.outer_rate_hz) writes the command tuple cmd (N_CMD floats); the inner
loop (attitude; SimConfig.inner_rate_hz) turns it into the commanded wrench (F [N], M1, M2, M3
[N·m]). Single-loop controllers (LQR, SE(3)) do all their work in the inner loop.

Every law has one signature per stage, so that the loop calls whichever its variant was
specialised with (`loop.one_run` binds `LAWS[ctrl]`; only that law is compiled into the variant):

    outer(ref, k, m, gains, veh, cmd, mem, dt) -> cmd
    inner(ref, k, cmd, m, gains, veh, mem, dt) -> wrench

mem (N_MEM,) is the run's controller memory (integrators, last values; zero at the start: the
stateful laws' only), dt [s] the stage's period.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from quadsim.kernel.jit import jit
from quadsim.kernel.layout import (
    CTRL_LQR,
    CTRL_MEL,
    CTRL_PD,
    CTRL_PID,
    CTRL_SE3,
    G_COS_YAW0,
    G_FEEDFORWARD,
    G_K,
    G_KD_ATT,
    G_KD_POS,
    G_KP_ATT,
    G_KP_POS,
    G_SIN_YAW0,
    N_MEM,
    P_G,
    P_INV_G,
    P_IXX,
    P_IYY,
    P_IZZ,
    P_MASS,
    REF_ACC,
    REF_COS_YAW,
    REF_POS,
    REF_SIN_YAW,
    REF_VEL,
    REF_YAW,
    REF_YAW_RATE,
)
from quadsim.kernel.mellinger_law import mellinger_inner, mellinger_outer
from quadsim.kernel.pid_law import pid_inner, pid_outer
from quadsim.kernel.rotation import euler_zxy_from_quat, wrap_angle
from quadsim.kernel.se3_law import se3_law


@jit(inline=True)
def pd_outer(ref, k, s, gains, veh, cmd, mem, dt):  # s: the measurement (only p, v are read)
    """Position loop, report eqs. (6)-(10), at reference row ref[k]:
    r̈_des = r̈_T + Kd∘(ṙ_T - ṙ) + Kp∘(r_T - r);  u1 = m(g + r̈_des,3);
    φ_des = (r̈1 sinψ_T - r̈2 cosψ_T)/g,  θ_des = (r̈1 cosψ_T + r̈2 sinψ_T)/g.
    Returns cmd = (u1 [N], φ_des, θ_des, ψ_des [rad], r_des [rad/s])."""
    m, g, inv_g = veh[P_MASS], veh[P_G], veh[P_INV_G]
    a0 = (ref[k, REF_ACC] + gains[G_KD_POS] * (ref[k, REF_VEL] - s[3])
          + gains[G_KP_POS] * (ref[k, REF_POS] - s[0]))
    a1 = (ref[k, REF_ACC + 1] + gains[G_KD_POS + 1] * (ref[k, REF_VEL + 1] - s[4])
          + gains[G_KP_POS + 1] * (ref[k, REF_POS + 1] - s[1]))
    a2 = (ref[k, REF_ACC + 2] + gains[G_KD_POS + 2] * (ref[k, REF_VEL + 2] - s[5])
          + gains[G_KP_POS + 2] * (ref[k, REF_POS + 2] - s[2]))
    psi_t = ref[k, REF_YAW]
    sp, cp = ref[k, REF_SIN_YAW], ref[k, REF_COS_YAW]
    return m * (g + a2), (a0 * sp - a1 * cp) * inv_g, (a0 * cp + a1 * sp) * inv_g, psi_t, ref[k, REF_YAW_RATE]


@jit(inline=True)
def pd_inner(ref, k, cmd, m, gains, veh, mem, dt):
    """Attitude loop, report eq. (11) and Table 1: M = I·(Kp∘(γ_des - γ) + Kd∘(ω_des - ω_b)),
    γ the Z-X-Y angles of the measured quaternion, ω_des = (0, 0, ψ̇_T); the yaw error is wrapped
    to [-π, π). Returns the wrench (F, M1, M2, M3)."""
    phi, theta, psi = euler_zxy_from_quat(m[6], m[7], m[8], m[9])
    return (
        cmd[0],
        veh[P_IXX] * (gains[G_KP_ATT] * (cmd[1] - phi) - gains[G_KD_ATT] * m[10]),
        veh[P_IYY] * (gains[G_KP_ATT + 1] * (cmd[2] - theta) - gains[G_KD_ATT + 1] * m[11]),
        veh[P_IZZ] * (gains[G_KP_ATT + 2] * wrap_angle(cmd[3] - psi) + gains[G_KD_ATT + 2] * (cmd[4] - m[12])),
    )


@jit(inline=True)
def _dot12(g, o, e):
    """Σ_j g[o + j]·e[j] over a 12-tuple e (unrolled: a tuple indexed in a loop spills to memory)."""
    return (g[o] * e[0] + g[o + 1] * e[1] + g[o + 2] * e[2] + g[o + 3] * e[3] + g[o + 4] * e[4]
            + g[o + 5] * e[5] + g[o + 6] * e[6] + g[o + 7] * e[7] + g[o + 8] * e[8] + g[o + 9] * e[9]
            + g[o + 10] * e[10] + g[o + 11] * e[11])


@jit(inline=True)
def lqr_inner(ref, k, cmd, m, gains, veh, mem, dt):
    """u = u_ff + K·(q_des - q) (report eqs. 12-13), K designed on A(ψ0), ψ0 = design yaw.

    q_des = (r_T, ṙ_T, φ_ff, θ_ff, ψ_T, 0, 0, ψ̇_T); u_ff = (m·g, 0, 0, 0), or with feedforward
    u_ff = (m(g + r̈_T,3), 0, 0, 0) and (φ_ff, θ_ff) the flat-output tilt of r̈_T (eqs. 7-8).
    The horizontal errors are rotated by ψ_T - ψ0 into the design frame: exact for A(ψ_T)
    whenever Q weights x and y alike (the hover model is yaw-symmetric).
    Returns the wrench (F, M1, M2, M3).
    """
    mass, g = veh[P_MASS], veh[P_G]
    phi, theta, psi = euler_zxy_from_quat(m[6], m[7], m[8], m[9])
    psi_t = ref[k, REF_YAW]
    sp, cp = ref[k, REF_SIN_YAW], ref[k, REF_COS_YAW]
    s0, c0 = gains[G_SIN_YAW0], gains[G_COS_YAW0]
    c, sn = cp * c0 + sp * s0, sp * c0 - cp * s0  # cos, sin of ψ_T - ψ0
    phi_ff = 0.0
    theta_ff = 0.0
    f_ff = mass * g
    if gains[G_FEEDFORWARD] > 0.5:
        ax, ay = ref[k, REF_ACC], ref[k, REF_ACC + 1]
        phi_ff = (ax * sp - ay * cp) / g
        theta_ff = (ax * cp + ay * sp) / g
        f_ff = mass * (g + ref[k, REF_ACC + 2])
    ex = ref[k, REF_POS] - m[0]
    ey = ref[k, REF_POS + 1] - m[1]
    evx = ref[k, REF_VEL] - m[3]
    evy = ref[k, REF_VEL + 1] - m[4]
    # world -> design frame: rotate by -(ψ_T - ψ0)
    e = (c * ex + sn * ey, -sn * ex + c * ey, ref[k, REF_POS + 2] - m[2],
         c * evx + sn * evy, -sn * evx + c * evy, ref[k, REF_VEL + 2] - m[5],
         phi_ff - phi, theta_ff - theta, wrap_angle(psi_t - psi),
         -m[10], -m[11], ref[k, REF_YAW_RATE] - m[12])
    return (_dot12(gains, G_K, e) + f_ff, _dot12(gains, G_K + 12, e), _dot12(gains, G_K + 24, e),
            _dot12(gains, G_K + 36, e))


@jit(inline=True)
def se3_inner(ref, k, cmd, m, gains, veh, mem, dt):
    """The SE(3) law (se3_law), a single-loop controller: the wrench (F [N], M1, M2, M3 [N·m])."""
    return se3_law(ref, k, m, gains, veh)


@jit(inline=True)
def hold(ref, k, m, gains, veh, cmd, mem, dt):
    """The outer stage of a single-loop controller: the command unchanged."""
    return cmd


class Law(NamedTuple):
    """A compiled law: its name (the variants' prefix: pd_ideal, …) and its two stages."""

    name: str
    outer: Callable
    inner: Callable


LAWS = {  # controller id -> its law: the kernel's one list of laws (a gains record's ctrl_id names one)
    CTRL_PD: Law("pd", pd_outer, pd_inner),
    CTRL_LQR: Law("lqr", hold, lqr_inner),
    CTRL_SE3: Law("se3", hold, se3_inner),
    CTRL_MEL: Law("mellinger", mellinger_outer, mellinger_inner),
    CTRL_PID: Law("pid", pid_outer, pid_inner),
}


def controller_outer(ctrl_id, ref, k, m, gains, veh, cmd, mem=None, dt=0.0):
    """Outer-loop update of controller ctrl_id (called from Python: the reference integrator,
    tests): the new command (N_CMD-tuple). mem: the controller memory (default: zeros)."""
    return LAWS[int(ctrl_id)].outer(ref, k, m, gains, veh, cmd, np.zeros(N_MEM) if mem is None else mem, dt)


def controller_inner(ctrl_id, ref, k, cmd, m, gains, veh, mem=None, dt=0.0):
    """Inner-loop update of controller ctrl_id (called from Python): the commanded wrench
    (F [N], M1, M2, M3 [N·m])."""
    return LAWS[int(ctrl_id)].inner(ref, k, cmd, m, gains, veh, np.zeros(N_MEM) if mem is None else mem, dt)
