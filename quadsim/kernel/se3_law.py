"""Geometric tracking control on SE(3), compiled (Lee, Leok & McClamroch, "Geometric tracking
control of a quadrotor UAV on SE(3)", CDC 2010), in this project's frames: W is z-up, so gravity
is −g·e3 and the thrust +f·b3. Gains are normalised by the mass and the inertia (kx, kR in 1/s²,
kv, kΩ in 1/s), as the PD's, so one preset suits vehicles of any size.

    e_x = x − x_d,  e_v = v − v_d
    F   = m(−kx∘e_x − kv∘e_v + g·e3 + ẍ_d) + R·D·Rᵀ·ẋ_d            desired force (W) [N]
    f   = max(F·R e3, ¼·m·g)                                      thrust [N]
    b3d = F/‖F‖,  b2d = b3d × b1c/‖·‖,  b1d = b2d × b3d,  b1c = (cos ψ_d, sin ψ_d, 0)
    e_R = ½ vee(R_dᵀR − RᵀR_d),  e_Ω = Ω − RᵀR_d Ω_d
    M   = J∘(−kR∘e_R − kΩ∘e_Ω) + Ω × JΩ − J(Ω̂ RᵀR_d Ω_d − RᵀR_d Ω̇_d)

The desired body rate Ω_d and acceleration Ω̇_d come from the flatness map (`desired_attitude`)
applied to the first two time derivatives of F: m·x⃛_d and m·x⃜_d, the reference's jerk and snap.
The paper's Ḟ also holds the error terms −kx∘ė_x − kv∘ė_v, which need the measured acceleration
(and F̈ its derivative); predicting ė_v from the commanded dynamics instead turns any unmodelled
force into a standing rotation demand (measured: 10× the MSE in a 0.5 m/s wind), so they are left
out. feedforward = 0 drops the feed-forward (Ω_d = Ω̇_d = 0), as a public peer implementation does.

The thrust floor (¼ of hover, beyond the paper) matters only when b3 is more than ~75° from F:
rotors commanded to zero thrust produce no moment either, so a vehicle upside down would never
turn over; with the floor it does, at the cost of a short push along −b3 (tests/test_se3.py).

Drag compensation (drag = 1; beyond the paper, after Faessler et al. 2018): the model's body
drag at the reference velocity, R·D·Rᵀ·ẋ_d with the measured R, is added to F, and its time
derivatives with R held fixed (R·D·Rᵀ·ẍ_d, R·D·Rᵀ·x⃛_d) to Ḟ and F̈. The Crazyflie's drag
(0.05 N·s/m on 30 g) is 1.7 m/s² per m/s: the largest unmodelled force in the report's runs.
"""

from __future__ import annotations

import math

from quadsim.kernel.jit import jit
from quadsim.kernel.layout import (
    G_DRAG,
    G_FF,
    G_KR,
    G_KV,
    G_KW,
    G_KX,
    P_DX,
    P_DY,
    P_DZ,
    P_G,
    P_IXX,
    P_IYY,
    P_IZZ,
    P_MASS,
    REF_ACC,
    REF_JERK,
    REF_POS,
    REF_SNAP,
    REF_VEL,
    REF_YAW,
    REF_YAW_ACC,
    REF_YAW_RATE,
)
from quadsim.kernel.rotation import quat_to_rot_tuple

THRUST_FLOOR = 0.25  # f ≥ THRUST_FLOOR·m·g: rotors that can still turn the vehicle when b3 points away from F



@jit(inline=True)
def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@jit(inline=True)
def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@jit(inline=True)
def _axpy(a, x, y):
    """a·x + y for 3-tuples."""
    return (a * x[0] + y[0], a * x[1] + y[1], a * x[2] + y[2])


@jit(inline=True)
def _body_drag(r, veh, u):
    """R·D·Rᵀ·u (W) for the attitude r (row-major 9-tuple), D = diag of the vehicle's drag [N·s/m]."""
    b = (r[0] * u[0] + r[3] * u[1] + r[6] * u[2], r[1] * u[0] + r[4] * u[1] + r[7] * u[2],
         r[2] * u[0] + r[5] * u[1] + r[8] * u[2])
    d = (veh[P_DX] * b[0], veh[P_DY] * b[1], veh[P_DZ] * b[2])
    return (r[0] * d[0] + r[1] * d[1] + r[2] * d[2], r[3] * d[0] + r[4] * d[1] + r[5] * d[2],
            r[6] * d[0] + r[7] * d[1] + r[8] * d[2])


@jit(inline=True)
def desired_attitude(F, dF, ddF, psi, dpsi, ddpsi):
    """The flatness map: from the desired force F (W) and its time derivatives dF, ddF, and the
    desired yaw ψ [rad] with its rate and acceleration, the desired attitude R_d (row-major
    9-tuple; columns b1d, b2d, b3d), body rate Ω_d (3-tuple) [rad/s] and body angular acceleration
    Ω̇_d [rad/s²].

    With F = f·z_B: ż_B = (Ḟ − z_B(z_B·Ḟ))/f = ω × z_B gives p = −ż_B·y_B, q = ż_B·x_B; the
    heading constraint x_C·y_B = 0 differentiated once gives r, twice the yaw acceleration:
    r = (ψ̇ y_C·y_B + p x_C·z_B)/(x_C·x_B). Body components of ω̇ are those of Ω̇.
    """
    f = math.sqrt(_dot(F, F))
    zb = (F[0] / f, F[1] / f, F[2] / f)
    cs, sn = math.cos(psi), math.sin(psi)
    xc = (cs, sn, 0.0)
    yc = (-sn, cs, 0.0)
    y_raw = _cross(zb, xc)
    n = math.sqrt(_dot(y_raw, y_raw))
    yb = (y_raw[0] / n, y_raw[1] / n, y_raw[2] / n)
    xb = _cross(yb, zb)
    rd = (xb[0], yb[0], zb[0], xb[1], yb[1], zb[1], xb[2], yb[2], zb[2])
    fd = _dot(zb, dF)
    zd = ((dF[0] - zb[0] * fd) / f, (dF[1] - zb[1] * fd) / f, (dF[2] - zb[2] * fd) / f)
    p = -_dot(zd, yb)
    q = _dot(zd, xb)
    xcxb = _dot(xc, xb)
    r = (dpsi * _dot(yc, yb) + p * _dot(xc, zb)) / xcxb
    w = _axpy(p, xb, _axpy(q, yb, (r * zb[0], r * zb[1], r * zb[2])))  # ω in W
    fdd = _dot(zb, ddF) + _dot(zd, dF)
    zdd = ((ddF[0] - zb[0] * fdd - 2.0 * fd * zd[0]) / f, (ddF[1] - zb[1] * fdd - 2.0 * fd * zd[1]) / f,
           (ddF[2] - zb[2] * fdd - 2.0 * fd * zd[2]) / f)
    wwz = _cross(w, _cross(w, zb))
    t = (zdd[0] - wwz[0], zdd[1] - wwz[1], zdd[2] - wwz[2])  # ω̇ × z_B
    ax = -_dot(t, yb)
    ay = _dot(t, xb)
    yd = _cross(w, yb)
    az = (ddpsi * _dot(yc, yb) + 2.0 * dpsi * _dot(yc, yd) + ax * _dot(xc, zb) + _dot(xc, _cross(w, yd))) / xcxb
    return rd, (p, q, r), (ax, ay, az)


@jit(inline=True)
def attitude_errors(r, rd, omega, omega_d):
    """(e_R, e_Ω, RᵀR_d Ω_d) for the attitude r and desired rd (row-major 9-tuples), the body rate
    omega and the desired body rate omega_d (3-tuples)."""
    # A = RᵀR_d: A[i][j] = column i of R · column j of R_d
    a = [0.0] * 9
    for i in range(3):
        for j in range(3):
            a[3 * i + j] = r[i] * rd[j] + r[3 + i] * rd[3 + j] + r[6 + i] * rd[6 + j]
    e_r = (0.5 * (a[5] - a[7]), 0.5 * (a[6] - a[2]), 0.5 * (a[1] - a[3]))
    aw = (a[0] * omega_d[0] + a[1] * omega_d[1] + a[2] * omega_d[2],
          a[3] * omega_d[0] + a[4] * omega_d[1] + a[5] * omega_d[2],
          a[6] * omega_d[0] + a[7] * omega_d[1] + a[8] * omega_d[2])
    e_w = (omega[0] - aw[0], omega[1] - aw[1], omega[2] - aw[2])
    return e_r, e_w, aw, a


@jit(inline=True)
def se3_law(ref, k, m, gains, veh):
    """The SE(3) tracking law at reference row k for the measurement m (13-tuple): the wrench
    (f [N], M1, M2, M3 [N·m])."""
    mass, g = veh[P_MASS], veh[P_G]
    jx, jy, jz = veh[P_IXX], veh[P_IYY], veh[P_IZZ]
    ex = (m[0] - ref[k, REF_POS], m[1] - ref[k, REF_POS + 1], m[2] - ref[k, REF_POS + 2])
    ev = (m[3] - ref[k, REF_VEL], m[4] - ref[k, REF_VEL + 1], m[5] - ref[k, REF_VEL + 2])
    kx = (gains[G_KX], gains[G_KX + 1], gains[G_KX + 2])
    kv = (gains[G_KV], gains[G_KV + 1], gains[G_KV + 2])
    acc = (-kx[0] * ex[0] - kv[0] * ev[0], -kx[1] * ex[1] - kv[1] * ev[1], -kx[2] * ex[2] - kv[2] * ev[2])
    F = (mass * (acc[0] + ref[k, REF_ACC]), mass * (acc[1] + ref[k, REF_ACC + 1]),
         mass * (g + acc[2] + ref[k, REF_ACC + 2]))
    r = quat_to_rot_tuple(m[6], m[7], m[8], m[9])
    drag = gains[G_DRAG] > 0.5
    if drag:  # the model's body drag at the reference velocity, R·D·Rᵀ·v_d, cancelled in the force
        F = _axpy(1.0, _body_drag(r, veh, (ref[k, REF_VEL], ref[k, REF_VEL + 1], ref[k, REF_VEL + 2])), F)
    f = max(F[0] * r[2] + F[1] * r[5] + F[2] * r[8], THRUST_FLOOR * mass * g)
    psi = ref[k, REF_YAW]
    if gains[G_FF] > 0.5:
        # Ḟ, F̈ of the reference: m·x⃛_d, m·x⃜_d (plus the drag term's, R held)
        dF = (mass * ref[k, REF_JERK], mass * ref[k, REF_JERK + 1], mass * ref[k, REF_JERK + 2])
        ddF = (mass * ref[k, REF_SNAP], mass * ref[k, REF_SNAP + 1], mass * ref[k, REF_SNAP + 2])
        if drag:
            dF = _axpy(1.0, _body_drag(r, veh, (ref[k, REF_ACC], ref[k, REF_ACC + 1], ref[k, REF_ACC + 2])), dF)
            ddF = _axpy(1.0, _body_drag(r, veh, (ref[k, REF_JERK], ref[k, REF_JERK + 1], ref[k, REF_JERK + 2])),
                        ddF)
        rd, wd, dwd = desired_attitude(F, dF, ddF, psi, ref[k, REF_YAW_RATE], ref[k, REF_YAW_ACC])
    else:
        z3 = (0.0, 0.0, 0.0)
        rd, _, _ = desired_attitude(F, z3, z3, psi, 0.0, 0.0)
        wd, dwd = z3, z3
    omega = (m[10], m[11], m[12])
    e_r, e_w, aw, a = attitude_errors(r, rd, omega, wd)
    adw = (a[0] * dwd[0] + a[1] * dwd[1] + a[2] * dwd[2], a[3] * dwd[0] + a[4] * dwd[1] + a[5] * dwd[2],
           a[6] * dwd[0] + a[7] * dwd[1] + a[8] * dwd[2])
    jw = (jx * omega[0], jy * omega[1], jz * omega[2])
    gyro = _cross(omega, jw)
    wa = _cross(omega, aw)
    return (
        f,
        jx * (-gains[G_KR] * e_r[0] - gains[G_KW] * e_w[0] - wa[0] + adw[0]) + gyro[0],
        jy * (-gains[G_KR + 1] * e_r[1] - gains[G_KW + 1] * e_w[1] - wa[1] + adw[1]) + gyro[1],
        jz * (-gains[G_KR + 2] * e_r[2] - gains[G_KW + 2] * e_w[2] - wa[2] + adw[2]) + gyro[2],
    )
