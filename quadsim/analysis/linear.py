"""The linear closed loop of a scenario at hover: the plant and its actuator chain (model vs
plant, drag, motor lag, delays), the PD cascade's and the LQR's loop gains broken at each loop,
the sampled closed loop (zero-order hold, latencies, multirate lifting), and the parts an analysis
is made of (`quadsim.analysis` describes the model)."""

from __future__ import annotations

import cmath
import collections
import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from quadsim.model.controllers import Cascade, StateFeedback
from quadsim.model.controllers.lqr import hover_linearization
from quadsim.model.vehicle import Vehicle
from quadsim.model.vehicles import rotor_rates_at_hover

PD_LOOPS = ("x", "y", "z", "roll", "pitch", "yaw")
"""The loops of a cascade (PD, SE(3)), as `Analysis.loops` names them."""


LQR_LOOPS = ("thrust", "M1", "M2", "M3")
"""The loops of a state-feedback law (LQR): one per plant input, the others closed."""


INPUTS = ("F", "M1", "M2", "M3")
"""The plant inputs where the MIMO loop is broken (thrust [N], moments [N·m])."""


@dataclass(frozen=True)
class _Pair:
    """Small-signal numbers of a (model, plant) pair, ψ the linearisation yaw."""

    m_ratio: float  # m_model / m_plant
    i_ratio: np.ndarray  # (3,) I_model / I_plant
    g_ratio: float  # g_plant / g_model
    act: np.ndarray  # (4,) applied / commanded wrench (F, M1, M2, M3)
    tau: np.ndarray  # (4,) motor lag time constants [s], 0 = none
    A: np.ndarray  # (12, 12) plant (drag included if asked)
    B: np.ndarray  # (12, 4) plant input matrix (physical inputs, before the actuator gains)
    drag: np.ndarray  # (3,) D/m_plant [1/s] per body axis (0 without drag)


def _pair(model: Vehicle, plant: Vehicle, yaw_rad: float, drag: bool) -> _Pair:
    r = plant.k_f / model.k_f
    arm = plant.arm_length_m / model.arm_length_m
    if plant.yaw_through_rotors:
        yaw = r * (plant.k_m / plant.k_f) / (model.k_m / model.k_f) if model.yaw_through_rotors else 0.0
    else:
        yaw = 1.0
    tau = motor_tau_s(plant)
    if plant.identified:  # the yaw moment of the torque curve's slope
        yaw = r * _torque_per_thrust(plant) / model.thrust_to_torque_m
    taus = np.array([tau, tau, tau, tau if plant.yaw_through_rotors else 0.0])
    A, B = hover_linearization(plant, yaw_rad)
    A = A.copy()
    d = np.asarray(plant.drag_Nspm, dtype=float) / plant.mass_kg if drag else np.zeros(3)
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    Rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    A[3:6, 3:6] = -Rz @ np.diag(d) @ Rz.T
    return _Pair(m_ratio=model.mass_kg / plant.mass_kg,
                 i_ratio=np.asarray(model.inertia_kgm2, dtype=float) / np.asarray(plant.inertia_kgm2, dtype=float),
                 g_ratio=plant.gravity_mps2 / model.gravity_mps2 if model.gravity_mps2 > 0 else math.nan,
                 act=np.array([r, r * arm, r * arm, yaw]), tau=taus, A=A, B=B, drag=d)


def motor_tau_s(plant: Vehicle) -> float:
    """The motors' time constant in the linear analysis [s]: 1/`motor_lag_per_s` (0: ideal), or for
    identified rotors 2/(λ_up + λ_down) of their dynamics linearised at hover."""
    rates = rotor_rates_at_hover(plant) if plant.identified else None
    if rates is not None:
        return 2.0 / sum(rates)
    return 0.0 if plant.motor_lag_per_s is None else 1.0 / plant.motor_lag_per_s


def _torque_per_thrust(v: Vehicle) -> float:
    """dτ/df of an identified rotor at hover speed [m]: the yaw moment a thrust change brings."""
    w = float(v.rotor_speed_rpm(v.hover_thrust_N / 4.0))
    (_, a1, a2), (_, b1, b2) = v.thrust_poly, v.torque_poly
    return (b1 + 2.0 * b2 * w) / (a1 + 2.0 * a2 * w)


def _closed_loop(p: _Pair, K: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(A_cl, B_ref) of the delay-free closed loop under u = K·(q_des − q): states (q (12), the
    applied wrench of each lagged channel), input q_des (12)."""
    lagged = np.nonzero(p.tau > 0.0)[0]
    free = np.nonzero(p.tau <= 0.0)[0]
    n = 12 + len(lagged)
    Acl = np.zeros((n, n))
    Bref = np.zeros((n, 12))
    GK = p.act[:, None] * K  # applied wrench per error
    Acl[:12, :12] = p.A - p.B[:, free] @ GK[free]
    Bref[:12] = p.B[:, free] @ GK[free]
    for j, c in enumerate(lagged):
        Acl[:12, 12 + j] = p.B[:, c]
        Acl[12 + j, :12] = -GK[c] / p.tau[c]
        Acl[12 + j, 12 + j] = -1.0 / p.tau[c]
        Bref[12 + j] = GK[c] / p.tau[c]
    return Acl, Bref


def _plant_ss(p: _Pair) -> tuple[np.ndarray, np.ndarray]:
    """(A_p, B_p) of the continuous plant from the commanded wrench u (4): states (q (12), the applied
    wrench of each lagged channel), the actuator gains and motor lags of `_closed_loop` (whose
    A_cl = A_p − B_p·K·[I 0])."""
    lagged = np.nonzero(p.tau > 0.0)[0]
    free = np.nonzero(p.tau <= 0.0)[0]
    n = 12 + len(lagged)
    A = np.zeros((n, n))
    B = np.zeros((n, 4))
    A[:12, :12] = p.A
    B[:12, free] = p.B[:, free] * p.act[free]
    for j, c in enumerate(lagged):
        A[:12, 12 + j] = p.B[:, c]
        A[12 + j, 12 + j] = -1.0 / p.tau[c]
        B[12 + j, c] = p.act[c] / p.tau[c]
    return A, B


def zoh(A: np.ndarray, B: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """(Φ, Γ) of ẋ = A·x + B·u with u held over h: exp([[A, B], [0, 0]]·h) = [[Φ, Γ], [0, I]]."""
    from scipy.linalg import expm

    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A, B
    E = expm(M * h)
    return E[:n, :n], E[:n, n:]


def sampled_closed_loop(p: _Pair, K: np.ndarray, ctx: _Ctx) -> dict:
    """The closed loop as the kernel flies it, sampled: its monodromy over one period and its poles.

    The continuous plant (`_plant_ss`: the hover linearisation with drag, actuator gains and motor
    lags) is discretised exactly (zero-order hold) over the base step h = dt·g, g the greatest
    common divisor of the physics steps per inner update and of the two latencies in physics steps
    (h = the inner period when the latencies are whole inner periods, as at the defaults). The
    latencies are chains of unit delays of h on the measured attitude and rates (IMU: 6 states per
    step of delay) and on the measured position and velocity (the position source). At every inner
    update u = v_o − K_att·(φ, θ, ψ, p, q, r)_meas, where v_o = −K_pos·(r, ṙ)_held is refreshed at
    every outer update (PD: every inner_per_outer inner updates; single-loop laws: every inner
    update) from the position source's measurement, itself refreshed every pos_every inner updates
    (its hold). The model is periodic; it is lifted exactly over its period P = n_in·lcm(
    inner_per_outer, pos_every) steps of h (n_in = steps of h per inner update; P = n_in at the
    default rates): the monodromy Φ_P maps the extended state at the start of one period to the
    next, and the closed loop is stable iff its spectral radius ρ_P < 1.

    Returns {"stable", "max_abs_pole_z" (ρ per inner period: ρ_P^(n_in/P)), "re_per_s"
    (ln ρ_P/(P·h): the equivalent continuous real part), "sample_s" (the inner period),
    "step_s" (h), "period_s" (P·h), "states" (of the extended state), "latency_steps",
    "latency_pos_steps" (in steps of h), "lifted" (P > n_in), "poles_z" (the monodromy's
    eigenvalues per inner period, the nonzero ones, |z| descending)}.
    """
    Ap, Bp = _plant_ss(p)
    n = Ap.shape[0]
    g = math.gcd(math.gcd(ctx.steps_per_inner, ctx.latency_steps), ctx.latency_pos_steps)
    h = ctx.dt_s * g
    n_in, da, dp = ctx.steps_per_inner // g, ctx.latency_steps // g, ctx.latency_pos_steps // g
    n_out, pos_every = max(1, ctx.inner_per_outer), max(1, ctx.pos_every)
    inner_per_period = math.lcm(n_out, pos_every)
    P = n_in * inner_per_period
    Phi, Gam = zoh(Ap, Bp, h)
    Kp, Ka = K[:, :6], K[:, 6:]
    N = n + 6 * da + 6 * dp + 14
    eye = np.eye(N)
    o = n  # the rows of the extended state at the start of the period, as row blocks of X
    X = eye[:n].copy()
    ha = collections.deque(eye[o + 6 * j:o + 6 * j + 6] for j in range(da))  # attitude at k−1 … k−da
    o += 6 * da
    hp = collections.deque(eye[o + 6 * j:o + 6 * j + 6] for j in range(dp))  # position at k−1 … k−dp
    o += 6 * dp
    U, PS, VO = eye[o:o + 4], eye[o + 4:o + 10], eye[o + 10:o + 14]
    for j in range(P):
        if j % n_in == 0:
            i = j // n_in
            if i % pos_every == 0:
                PS = (X[0:6] if dp == 0 else hp[dp - 1]).copy()
            if i % n_out == 0:
                VO = -Kp @ PS
            U = VO - Ka @ (X[6:12] if da == 0 else ha[da - 1])
        if da:
            ha.appendleft(X[6:12].copy())
            ha.pop()
        if dp:
            hp.appendleft(X[0:6].copy())
            hp.pop()
        X = Phi @ X + Gam @ U
    M = np.vstack([X, *ha, *hp, U, PS, VO])
    ev = np.linalg.eigvals(M)
    rho = float(np.max(np.abs(ev))) if ev.size else 0.0
    per_inner = 1.0 / inner_per_period
    z = ev[np.abs(ev) > 1e-12]
    z = z[np.argsort(-np.abs(z))]
    with np.errstate(divide="ignore"):
        zi = np.abs(z) ** per_inner * np.exp(1j * np.angle(z) * per_inner)
        re = math.log(rho) / (P * h) if rho > 0.0 else -math.inf
    return {"stable": bool(rho < 1.0), "max_abs_pole_z": rho ** per_inner, "re_per_s": re,
            "sample_s": n_in * h, "step_s": h, "period_s": P * h, "states": int(N),
            "latency_steps": int(da), "latency_pos_steps": int(dp), "lifted": bool(P > n_in), "poles_z": zi}


def mimo_loop_at_input(p: _Pair, K: np.ndarray, ctx: _Ctx, w: np.ndarray, delay: bool = True) -> np.ndarray:
    """L(jω) (N, 4, 4) of the loop broken at the plant input (the commanded wrench u, all four
    channels at once): L = K·D(s)·(sI − A)⁻¹·B·E(s), E the channels' actuator gain and motor lag,
    D the delays on the measured states (position and velocity: `outer_delay_s`, the outer hold
    and the position source's latency and hold; attitude and rates: `inner_delay_s`), exact; by the
    hover model's closed form (`_hover_terms`), else by a batched solve."""
    s = 1j * np.asarray(w, dtype=float)
    E = p.act / (p.tau * s[:, None] + 1.0)  # (N, 4)
    terms = _hover_terms(p.A, p.B, K)
    if terms is not None:  # the closed form: the delays scale the position and the attitude terms
        coefficients, S, _ = terms
        c = coefficients(s)  # (14, N)
        if delay:
            c[:12] *= _delay(s, ctx.outer_delay_s, True)
            c[12:] *= _delay(s, ctx.inner_delay_s, True)
        G = (c.T @ S).reshape(-1, 4, 4)
        G *= E[:, None, :]
        return G
    G = np.linalg.solve(s[:, None, None] * np.eye(12) - p.A, np.broadcast_to(p.B, (len(s), 12, 4)))
    Kd = np.broadcast_to(K, (len(s), 4, 12)).astype(complex)
    if delay:
        Kd = Kd.copy()
        Kd[:, :, :6] *= np.asarray(_delay(s, ctx.outer_delay_s, True)).reshape(-1, 1, 1)
        Kd[:, :, 6:] *= np.asarray(_delay(s, ctx.inner_delay_s, True)).reshape(-1, 1, 1)
    return (Kd @ G) * E[:, None, :]


def _delay(s, tau_s: float, on: bool):
    return np.exp(-s * tau_s) if on and tau_s > 0.0 else 1.0


@dataclass(frozen=True)
class _Ctx:
    """Rates and options of one analysis."""

    inner_delay_s: float  # T_inner/2 + the IMU's latency
    outer_delay_s: float  # T_outer/2 + the position source's latency and half its period
    yaw_rad: float
    drag: bool
    latency_s: float = 0.0
    position_extra_s: float = 0.0  # the position source's latency and half its period [s]
    # the kernel's timing (the sampled closed loop): physics step [s], physics steps per inner
    # update, inner updates per outer update, the two latencies [physics steps], inner updates
    # per update of the position source
    dt_s: float = 1e-3
    steps_per_inner: int = 1
    inner_per_outer: int = 1
    latency_steps: int = 0
    latency_pos_steps: int = 0
    pos_every: int = 1


@dataclass(frozen=True)
class _Parts:
    """What a controller's analysis provides: loop functions L(s, delay) by name, the
    linear gain K (4, 12) (u = K·(q_des − q)), the closed loop, and LQR's K (None for PD). A
    discrete law (the firmware PID) has no static gain or continuous closed loop (None): it gives
    its margins (`margins_of(delay) -> {name: margins}`), its sampled closed loop (`sampled()`)
    and each loop's top frequency (`w_max`, its Nyquist frequency [rad/s])."""

    loops: dict
    descriptions: dict
    K_law: np.ndarray | None
    A_cl: np.ndarray | None
    B_ref: np.ndarray | None
    K: np.ndarray | None
    delays: dict  # name -> the hold and latency delay on the loop's path [s]
    grid_values: Callable | None = None  # (w, delay) -> {name: L(jw)} (shared work), or None
    own_grids: bool = False  # each loop's margins on its own grid (else all on the longest)
    scalars: dict | None = None  # name -> f(ω [rad/s], delay) = L(jω), fast, for the root finder
    pair: _Pair | None = None  # the plant's small-signal numbers (the sampled closed loop, the MIMO loop)
    ctx: _Ctx | None = None  # the rates, delays and timing (with the law's outer rate)
    margins_of: Callable | None = None  # delay -> {name: margins dict}, a discrete law's own
    sampled: Callable | None = None  # () -> the sampled closed loop's dict, a discrete law's own
    w_max: dict | None = None  # name -> the top of the loop's frequency axis [rad/s] (discrete loops)


def pd_gain_matrix(gains, model: Vehicle) -> np.ndarray:
    """K (4, 12) of the PD cascade linearised at hover (ψ = 0), u = K·(q_des − q), u = (F − m·g,
    M1, M2, M3), q = (r, ṙ, (φ, θ, ψ), (p, q, r)): F = m(kp_z·e_z + kd_z·e_ż),
    M1 = Ixx(kp_φ(−(kp_y·e_y + kd_y·e_ẏ)/g + e_φ) + kd_φ·e_p), M2 = Iyy(kp_θ((kp_x·e_x + kd_x·e_ẋ)/g + e_θ)
    + kd_θ·e_q), M3 = Izz(kp_ψ·e_ψ + kd_ψ·e_r) (the model's m, I, g)."""
    kp, kd = np.asarray(gains.kp_pos, float), np.asarray(gains.kd_pos, float)
    ka, kr = np.asarray(gains.kp_att, float), np.asarray(gains.kd_att, float)
    m, g = model.mass_kg, model.gravity_mps2
    Ixx, Iyy, Izz = model.inertia_kgm2
    K = np.zeros((4, 12))
    K[0, 2], K[0, 5] = m * kp[2], m * kd[2]
    K[1, 1], K[1, 4] = -Ixx * ka[0] * kp[1] / g, -Ixx * ka[0] * kd[1] / g
    K[1, 6], K[1, 9] = Ixx * ka[0], Ixx * kr[0]
    K[2, 0], K[2, 3] = Iyy * ka[1] * kp[0] / g, Iyy * ka[1] * kd[0] / g
    K[2, 7], K[2, 10] = Iyy * ka[1], Iyy * kr[1]
    K[3, 8], K[3, 11] = Izz * ka[2], Izz * kr[2]
    return K


def _pd_parts(gains, model: Vehicle, plant: Vehicle, ctx: _Ctx) -> _Parts:
    p = _pair(model, plant, 0.0, ctx.drag)
    kp, kd = np.asarray(gains.kp_pos, float), np.asarray(gains.kd_pos, float)
    ka, kr = np.asarray(gains.kp_att, float), np.asarray(gains.kd_att, float)
    di, do = ctx.inner_delay_s, ctx.outer_delay_s

    def act(c, s):
        return p.act[c] / (p.tau[c] * s + 1.0)

    def attitude(axis, s, delay):  # the attitude loop's L: a·E·(kd s + kp)·D_in / s²
        return p.i_ratio[axis] * act(axis + 1, s) * (kr[axis] * s + ka[axis]) * _delay(s, di, delay) / s**2

    def position(axis, att, s, delay):  # (kd s + kp)·T_att·g_p/g_m / (s (s + d)), T_att held at the outer rate
        a = p.i_ratio[att] * act(att + 1, s)
        t_att = a * ka[att] * _delay(s, do, delay) / (s**2 + a * _delay(s, di, delay) * (kr[att] * s + ka[att]))
        return p.g_ratio * (kd[axis] * s + kp[axis]) * t_att / (s * (s + p.drag[axis]))

    loops = {
        "x": lambda s, delay=True: position(0, 1, s, delay),
        "y": lambda s, delay=True: position(1, 0, s, delay),
        "z": lambda s, delay=True: (p.m_ratio * act(0, s) * (kd[2] * s + kp[2]) * _delay(s, do, delay)
                                    / (s * (s + p.drag[2]))),
        "roll": lambda s, delay=True: attitude(0, s, delay),
        "pitch": lambda s, delay=True: attitude(1, s, delay),
        "yaw": lambda s, delay=True: attitude(2, s, delay),
    }
    def grid_values(w, delay=True):  # the loops above on one grid, their common factors formed once
        s = 1j * np.asarray(w, dtype=float)
        d_in, d_out = _delay(s, di, delay), _delay(s, do, delay)
        e = [act(c, s) for c in range(4)]
        ia = [p.i_ratio[ax] * e[ax + 1] for ax in range(3)]  # a·E of each attitude axis
        pd_ = [kr[ax] * s + ka[ax] for ax in range(3)]
        s2 = s**2
        att = {name: ia[ax] * pd_[ax] * d_in / s2 for ax, name in enumerate(("roll", "pitch", "yaw"))}

        def pos(axis, a_):
            t_att = ia[a_] * ka[a_] * d_out / (s2 + ia[a_] * d_in * pd_[a_])
            return p.g_ratio * (kd[axis] * s + kp[axis]) * t_att / (s * (s + p.drag[axis]))

        z = p.m_ratio * e[0] * (kd[2] * s + kp[2]) * d_out / (s * (s + p.drag[2]))
        return {"x": pos(0, 1), "y": pos(1, 0), "z": z, **att}

    # the same loops at one frequency ω, in Python complex arithmetic (the root finder's: ~10×
    # faster than a one-element array)
    f_act, f_tau, f_ir, f_drag = ([float(v) for v in a] for a in (p.act, p.tau, p.i_ratio, p.drag))
    f_kp, f_kd, f_ka, f_kr = ([float(v) for v in a] for a in (kp, kd, ka, kr))
    f_m, f_g = float(p.m_ratio), float(p.g_ratio)

    def dl(x: complex, tau: float, on: bool) -> complex:
        return cmath.exp(-x * tau) if on and tau > 0.0 else 1.0

    def attitude_at(axis: int, w: float, delay: bool) -> complex:
        x = 1j * w
        return (f_ir[axis] * (f_act[axis + 1] / (f_tau[axis + 1] * x + 1.0)) * (f_kr[axis] * x + f_ka[axis])
                * dl(x, di, delay) / x**2)

    def position_at(axis: int, att: int, w: float, delay: bool) -> complex:
        x = 1j * w
        a = f_ir[att] * (f_act[att + 1] / (f_tau[att + 1] * x + 1.0))
        t_att = a * f_ka[att] * dl(x, do, delay) / (x**2 + a * dl(x, di, delay) * (f_kr[att] * x + f_ka[att]))
        return f_g * (f_kd[axis] * x + f_kp[axis]) * t_att / (x * (x + f_drag[axis]))

    def z_at(w: float, delay: bool = True) -> complex:
        x = 1j * w
        return (f_m * (f_act[0] / (f_tau[0] * x + 1.0)) * (f_kd[2] * x + f_kp[2]) * dl(x, do, delay)
                / (x * (x + f_drag[2])))

    scalars = {
        "x": lambda w, delay=True: position_at(0, 1, w, delay),
        "y": lambda w, delay=True: position_at(1, 0, w, delay),
        "z": z_at,
        "roll": lambda w, delay=True: attitude_at(0, w, delay),
        "pitch": lambda w, delay=True: attitude_at(1, w, delay),
        "yaw": lambda w, delay=True: attitude_at(2, w, delay),
    }
    desc = {
        "x": "x position through pitch, broken at θ_des (attitude loop closed)",
        "y": "y position through roll, broken at φ_des (attitude loop closed)",
        "z": "altitude, broken at the thrust input",
        "roll": "roll attitude, broken at the M1 input (position loop open)",
        "pitch": "pitch attitude, broken at the M2 input (position loop open)",
        "yaw": "yaw, broken at the M3 input",
    }
    K = pd_gain_matrix(gains, model)
    A_cl, B_ref = _closed_loop(p, K)
    delays = {k: do if k in ("x", "y", "z") else di for k in loops}
    return _Parts(loops=loops, descriptions=desc, K_law=K, A_cl=A_cl, B_ref=B_ref, K=None, delays=delays,
                  scalars=scalars, grid_values=grid_values, own_grids=True, pair=p, ctx=ctx)


def _hover_terms(A: np.ndarray, B: np.ndarray, K: np.ndarray) -> tuple[Callable[[np.ndarray], np.ndarray],
                                                                         np.ndarray, np.ndarray] | None:
    """K·(sI − A)⁻¹·B of the hover model in closed form (`_loop_gain_fn`), as (coefficients, S, λ):
    s (N,) -> coefficients(s) (14, N) and S (14, 16), K·(sI − A)⁻¹·B = (coefficients(s).T @ S)
    reshaped (N, 4, 4), λ (3,) the eigenvalues of A_vv (the drag's poles); None when A, B are not
    of the hover model's form. The first 12 terms are the position and velocity feedback's (K_p,
    K_v), the last 2 the attitude and rate feedback's (K_a, K_ω): a delay on either group of
    measured states scales its coefficients."""
    Z = np.zeros((12, 12), dtype=bool)
    Z[0:3, 3:6] = Z[3:6, 3:9] = Z[6:9, 9:12] = True
    Avv = A[3:6, 3:6]
    hover = (not np.any(A[~Z]) and np.array_equal(A[0:3, 3:6], np.eye(3)) and np.array_equal(A[6:9, 9:12], np.eye(3))
             and np.allclose(Avv, Avv.T, rtol=0.0, atol=1e-12 * (1.0 + np.abs(Avv).max()))
             and not np.any(B[0:3]) and not np.any(B[6:9]))
    if not hover:
        return None
    lam, U = np.linalg.eigh(0.5 * (Avv + Avv.T))
    Bw = B[9:12]
    P1, P2 = K[:, 0:3] @ U, K[:, 3:6] @ U
    Q1, Q2 = U.T @ A[3:6, 6:9] @ Bw, U.T @ B[3:6]
    # G0(s) = Σ_k [P1_k Q1_k/s³ + P2_k Q1_k/s² + P1_k Q2_k/s + P2_k Q2_k]/(s − λ_k) + R1/s² + R2/s
    terms = [np.outer(P[:, k], Q[k]) for k in range(3) for P, Q in ((P1, Q1), (P2, Q1), (P1, Q2), (P2, Q2))]
    S = np.array([*terms, K[:, 6:9] @ Bw, K[:, 9:12] @ Bw]).reshape(14, 16)

    def coefficients(s: np.ndarray) -> np.ndarray:  # (14, N): each term's weights contiguous
        pw = (s**-3, s**-2, s**-1)
        out = np.empty((14, len(s)), dtype=complex)
        for k in range(3):  # [s⁻³, s⁻², s⁻¹, 1]·d_k, d_k = 1/(s − λ_k)
            dk = 1.0 / (s - lam[k])
            for j in range(3):
                np.multiply(pw[j], dk, out=out[4 * k + j])
            out[4 * k + 3] = dk
        out[12], out[13] = pw[1], pw[2]
        return out

    return coefficients, S, lam


def _loop_gain_fn(A: np.ndarray, B: np.ndarray, K: np.ndarray):
    """(s (N,) -> K·(sI − A)⁻¹·B (N, 4, 4) (with out: written into out (16, N), its entries row by
    row), the same for one complex s -> its 16 entries, row by row (a list of complex)). For the hover
    model's chains of integrators (ṗ = v, v̇ = A_vv·v + A_va·(φ, θ, ψ) + B_v·u, (φ̇, θ̇, ψ̇) = ω,
    ω̇ = B_ω·u; A_vv symmetric: the drag) in closed form, with A_vv = U·diag(λ)·Uᵀ:
    (K_p/s + K_v)·U·diag(1/(s − λ))·Uᵀ·(A_va·B_ω/s² + B_v) + K_a·B_ω/s² + K_ω·B_ω/s, i.e. a weighted
    sum of 14 fixed 4×4 matrices (~20× a batched solve; `_hover_terms`); any other A by a batched
    solve."""
    terms = _hover_terms(A, B, K)
    if terms is None:
        eye = np.eye(12)

        def solve(s, out=None):
            G = K @ np.linalg.solve(s[:, None, None] * eye - A, np.broadcast_to(B, (len(s), 12, 4)))
            if out is None:
                return G
            out[...] = G.reshape(-1, 16).T
            return out

        return solve, lambda x: solve(np.array([complex(x)]))[0].reshape(16).tolist()
    coefficients, S, lam = terms
    lam_l = [float(v) for v in lam]
    Sc = S.astype(complex)  # what a complex product would convert S to at every call

    def G0(s, out=None):  # out: a (16, N) array to hold the entries, row-major, each contiguous
        if out is None:
            return (coefficients(s).T @ S).reshape(-1, 4, 4)
        np.matmul(coefficients(s).T, S, out=out.T)
        return out

    def G0_scalar(x):
        i1 = 1.0 / x
        i2 = i1 * i1
        pw = (i2 * i1, i2, i1, 1.0)
        c = [pw[j] / (x - lk) for lk in lam_l for j in range(4)]
        return (np.array([*c, i2, i1]) @ Sc).tolist()

    return G0, G0_scalar


def _schur_at(i: int) -> Callable[[list, list], complex]:
    """`_schur(G, i)` for one frequency, G_rc = g[4r + c]·e[c] (g: 16 complex numbers row by row, e:
    the 4 channels' factors): the same operations in the same order, without the nested lists (the
    root finder's)."""
    o0, o1, o2 = (j for j in range(4) if j != i)

    def schur(g: list, e: list) -> complex:
        ei, e0, e1, e2 = e[i], e[o0], e[o1], e[o2]
        r0, r1, r2, ri = 4 * o0, 4 * o1, 4 * o2, 4 * i
        a, b, c = g[r0 + o0] * e0 + 1.0, g[r0 + o1] * e1, g[r0 + o2] * e2
        d, e_, f = g[r1 + o0] * e0, g[r1 + o1] * e1 + 1.0, g[r1 + o2] * e2
        g_, h, k = g[r2 + o0] * e0, g[r2 + o1] * e1, g[r2 + o2] * e2 + 1.0
        y0, y1, y2 = g[r0 + i] * ei, g[r1 + i] * ei, g[r2 + i] * ei
        c0, c1, c2 = e_ * k - f * h, f * g_ - d * k, d * h - e_ * g_
        det = a * c0 + b * c1 + c * c2
        u, v, t = f * y2 - y1 * k, y1 * h - e_ * y2, d * y2 - y1 * g_
        x0 = (y0 * c0 + b * u + c * v) / det
        x1 = (y0 * c1 - a * u + c * t) / det
        x2 = (y0 * c2 - (a * v + b * t)) / det
        return g[ri + i] * ei - (g[ri + o0] * e0 * x0 + g[ri + o1] * e1 * x1 + g[ri + o2] * e2 * x2)

    return schur


def _schur(G, i: int):
    """G_ii − G_io·(I + G_oo)⁻¹·G_oi of a 4×4 nested list G[r][c] of complex numbers or of equal
    arrays (elementwise; Cramer's rule on the 3×3 block, each cofactor difference formed once: the
    written-out rule's values, as a − b = −(b − a) and a·(−b) = −(a·b) exactly)."""
    o = [j for j in range(4) if j != i]
    (a, b, c), (d, e, f), (g, h, k) = ([G[r][q] + 1.0 if r == q else G[r][q] for q in o] for r in o)
    y0, y1, y2 = (G[r][i] for r in o)
    c0, c1, c2 = e * k - f * h, f * g - d * k, d * h - e * g
    det = a * c0 + b * c1 + c * c2
    u, v, t = f * y2 - y1 * k, y1 * h - e * y2, d * y2 - y1 * g  # each cofactor difference once (±)
    x0 = (y0 * c0 + b * u + c * v) / det
    x1 = (y0 * c1 - a * u + c * t) / det
    x2 = (y0 * c2 - (a * v + b * t)) / det
    return G[i][i] - (G[i][o[0]] * x0 + G[i][o[1]] * x1 + G[i][o[2]] * x2)


def _state_feedback_parts(law: StateFeedback, model: Vehicle, plant: Vehicle, ctx: _Ctx) -> _Parts:
    K = law.gain_matrix(model, ctx.yaw_rad)
    p = _pair(model, plant, ctx.yaw_rad, ctx.drag)
    G0, G0_scalar = _loop_gain_fn(p.A, p.B, K)
    act, tau, td = [float(v) for v in p.act], [float(v) for v in p.tau], ctx.inner_delay_s
    last: dict[str, np.ndarray] = {}  # the grid's K(sI − A)⁻¹B, shared by the margins with and without delays

    def entries(s, delay):
        """The 16 entries G_rc(s) (N,) of G(s) = K (sI − A)⁻¹ B E(s), s (N,), as rows[r][c]
        (contiguous vectors: faster arithmetic than strided ones)."""
        s = np.asarray(s, dtype=complex).reshape(-1)
        E = p.act / (p.tau * s[:, None] + 1.0) * np.asarray(_delay(s, td, delay)).reshape(-1, 1)
        if s.size < 16:
            G = G0(s) * E[:, None, :]
            return [[G[:, r, c] for c in range(4)] for r in range(4)]
        if last.get("s") is None or last["s"].shape != s.shape or not np.array_equal(last["s"], s):
            last["s"] = s
            last["G0t"] = G0(s, np.empty((16, s.size), dtype=complex))  # (16, N)
        G0t = last["G0t"]
        Et = [np.ascontiguousarray(E[:, c]) for c in range(4)]
        return [[G0t[4 * r + c] * Et[c] for c in range(4)] for r in range(4)]

    def make(i):
        def L(s, delay=True):
            s = np.asarray(s)
            return _schur(entries(s, delay), i).reshape(s.shape)
        return L

    def make_scalar(i):
        schur = _schur_at(i)

        def f(w: float, delay: bool = True) -> complex:
            x = 1j * w
            dl = cmath.exp(-x * td) if delay and td > 0.0 else 1.0
            e = [act[c] * dl / (tau[c] * x + 1.0) for c in range(4)]
            return schur(G0_scalar(x), e)
        return f

    loops = {name: make(i) for i, name in enumerate(LQR_LOOPS)}
    scalars = {name: make_scalar(i) for i, name in enumerate(LQR_LOOPS)}
    desc = {name: f"{name} input, loop at a time (the other channels closed)" for name in LQR_LOOPS}

    def grid_values(w, delay=True):
        rows = entries(1j * np.asarray(w, dtype=float), delay)
        return {name: _schur(rows, i) for i, name in enumerate(LQR_LOOPS)}

    A_cl, B_ref = _closed_loop(p, K)
    return _Parts(loops=loops, descriptions=desc, K_law=K, A_cl=A_cl, B_ref=B_ref, K=K.copy(),
                  delays={k: ctx.inner_delay_s for k in loops}, grid_values=grid_values, scalars=scalars,
                  pair=p, ctx=dataclasses.replace(ctx, inner_per_outer=1))


def _cascade_parts(law: Cascade, model: Vehicle, plant: Vehicle, ctx: _Ctx) -> _Parts:
    if law.outer_at_inner_rate:  # a single-loop law: the position path is held by the inner period
        ctx = dataclasses.replace(ctx, outer_delay_s=ctx.inner_delay_s - ctx.latency_s + ctx.position_extra_s,
                                  inner_per_outer=1)
    return _pd_parts(law, model, plant, ctx)


def _ctx_of(scenario, drag: bool) -> _Ctx:
    cfg = scenario.config
    d = getattr(scenario, "disturbance", None)
    lat = float(getattr(d, "latency_s", 0.0) or 0.0)
    pos_lat = getattr(d, "position_latency_s", None)
    pos_lat = lat if pos_lat is None else float(pos_lat)
    rate = getattr(d, "position_rate_hz", None)
    pos_hold = 0.0 if rate is None else 0.5 / float(rate)  # the source's hold: its mean delay
    yaw = float(getattr(scenario.trajectory, "initial_yaw_rad", 0.0) or 0.0)
    dt = cfg.dt_s  # the kernel's timing, rounded as quadsim.simulation.simulate rounds it
    pos_every = 1 if rate is None else max(1, int(round(cfg.inner_rate_hz / float(rate))))
    return _Ctx(inner_delay_s=0.5 / cfg.inner_rate_hz + lat, outer_delay_s=0.5 / cfg.outer_rate_hz + pos_lat + pos_hold,
                yaw_rad=yaw, drag=bool(drag), latency_s=lat, position_extra_s=pos_lat + pos_hold, dt_s=dt,
                steps_per_inner=int(cfg.steps_per_inner),
                inner_per_outer=int(cfg.steps_per_outer // cfg.steps_per_inner),
                latency_steps=int(round(lat / dt)), latency_pos_steps=int(round(pos_lat / dt)), pos_every=pos_every)
