"""The simulation loop: fixed-step RK4, zero-order-hold controller at its own rates, rotor limits,
termination and divergence checks, metric accumulation. numba-compiled (cached) unless
QUADSIM_NO_JIT=1; the same source runs in both modes.

Timeline (docs/internals.md §2.2): the run advances in iterations of `samples_per_iter` samples of
`steps_per_sample` RK4 steps. A sample (state, commands, rotor thrusts) is taken at the start of
each sample interval, so samples are t = 0, Δ, …, t_end - Δ. After every iteration the goal test
runs; the run times out after max_iter iterations. Divergence (non-finite state, or tracking error
beyond diverge_m) is checked at every sample and stops the run at once.

Variants (docs/internals.md §3.3): `_run_one` is a template, compiled per feature set
(`Variant`: the controller; ideal motors, motor dynamics or identified rotors) with those features
as compile-time constants, so that a variant's loop holds only the law and the rotor model its runs
use: one source, each variant compiled on its first use and cached on disk under its own name.
What buys less than a few percent when specialised is decided at run time: the world's paths (each
tested: a calm world costs ~1 % of a step in them) and recording (`rec.store`, one branch per
sample). `run_one` and `run_batch` choose the variant of their arguments; `run_batch` flies many
runs of it in a compiled parallel loop (`_run_batch`, numba prange).
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import numpy as np

from quadsim.kernel.dynamics import (
    actuate,
    as_tuple,
    identified_wrench,
    mix_identified,
    rk4,
    rk4_identified,
    rk4_rigid,
    rotor_speed,
    rotor_wrench,
    same_vehicle,
)
from quadsim.kernel.jit import jit, prange, specialise
from quadsim.kernel.laws import LAWS
from quadsim.kernel.layout import (
    A_EFFORT,
    A_FINAL_ERR,
    A_ITER,
    A_MAX_ERR,
    A_N_SAMPLES,
    A_N_SAT,
    A_SSE,
    A_STATUS,
    A_T_END,
    CTRL_PD,
    DIVERGED_ERROR,
    DIVERGED_NONFINITE,
    N_ACC,
    N_MEM,
    N_STATE,
    P_G,
    P_IDENTIFIED,
    P_KF,
    P_MASS,
    P_MOTOR_K,
    REACHED_GOAL,
    RUNNING,
    TIMEOUT,
)
from quadsim.kernel.rng import normal
from quadsim.kernel.rotation import euler_zxy_from_quat


@jit(inline=True)
def _draw(buf, n, state, inc):
    """Fill buf[:n] with the stream's next n standard normals (in order); the new stream state.
    One loop: the ziggurat's fast path is compiled in once per caller (`rng.normal`)."""
    for i in range(n):
        state, buf[i] = normal(state, inc)
    return state


@jit(inline=True)
def _turbulence_step(z, world, state, inc, buf):
    """z ← ad·z + ld·n in place (n: 5 standard normals of the stream, then one more drawn and
    unused: the stream advances in pairs); returns the stream state."""
    state = _draw(buf, 6, state, inc)
    z0 = (z[0], z[1], z[2], z[3], z[4])
    for i in range(5):
        acc_i = 0.0
        for j in range(5):
            acc_i += world.turb_ad[i, j] * z0[j] + world.turb_ld[i, j] * buf[j]
        z[i] = acc_i
    return state


@jit(inline=True)
def _gust(world, t):
    """The 1−cos gust's wind (3-tuple) at time t [s]."""
    length = world.gust[4]
    t0 = world.gust[3]
    if length <= 0.0 or t < t0 or t > t0 + length:
        return 0.0, 0.0, 0.0
    a = 0.5 * (1.0 - math.cos(2.0 * math.pi * (t - t0) / length))
    return a * world.gust[0], a * world.gust[1], a * world.gust[2]


@jit(inline=True)
def _noisy(m, noise, state, inc, buf):
    """The measurement m (13-tuple: p, v, q_wb, ω_b) with Gaussian noise of σ noise (pos, vel, att,
    rate); the attitude noise is a body-frame rotation δ ~ N(0, σ²I), q ← q ⊗ exp(δ/2). New stream
    state. Draws 12 normals (buf: scratch of ≥ 12), in the order position, velocity, attitude, rate."""
    state = _draw(buf, 12, state, inc)
    sp, sv, sa, sr = noise[0], noise[1], noise[2], noise[3]
    qw, qx, qy, qz = m[6], m[7], m[8], m[9]
    if sa > 0.0:
        dx, dy, dz = sa * buf[6], sa * buf[7], sa * buf[8]
        ang = math.sqrt(dx * dx + dy * dy + dz * dz)
        c = math.cos(0.5 * ang)
        s = 0.5 if ang == 0.0 else math.sin(0.5 * ang) / ang
        ew, ex, ey, ez = c, s * dx, s * dy, s * dz
        qw, qx, qy, qz = (qw * ew - qx * ex - qy * ey - qz * ez, qw * ex + qx * ew + qy * ez - qz * ey,
                          qw * ey - qx * ez + qy * ew + qz * ex, qw * ez + qx * ey - qy * ex + qz * ew)
    return state, (m[0] + sp * buf[0], m[1] + sp * buf[1], m[2] + sp * buf[2], m[3] + sv * buf[3],
                   m[4] + sv * buf[4], m[5] + sv * buf[5], qw, qx, qy, qz, m[10] + sr * buf[9],
                   m[11] + sr * buf[10], m[12] + sr * buf[11])


@jit(inline=True)
def goal_reached(x, stop, pos_tol, vel_tol) -> bool:
    """The goal test (after an iteration): ‖p − stop‖ < pos_tol [m] and ‖v‖ < vel_tol [m/s], for a
    state x (array or tuple). Shared by the kernel and quadsim.simulation.reference."""
    dx, dy, dz = x[0] - stop[0], x[1] - stop[1], x[2] - stop[2]
    speed = math.sqrt(x[3] * x[3] + x[4] * x[4] + x[5] * x[5])
    return math.sqrt(dx * dx + dy * dy + dz * dz) < pos_tol and speed < vel_tol


@jit(inline=True)
def controller_view(x):
    """The report's 12-state (p, v, (φ, θ, ψ), ω_b) as a tuple, of a state x (array or tuple; the
    first 13 entries: p, v, q_wb, ω_b): what the recorder stores."""
    phi, theta, psi = euler_zxy_from_quat(x[6], x[7], x[8], x[9])
    return (x[0], x[1], x[2], x[3], x[4], x[5], phi, theta, psi, x[10], x[11], x[12])


@jit(inline=True)
def measurement(x):
    """What the controllers read: the rigid-body state (p, v, q_wb, ω_b) as a 13-tuple, of a state
    x (array or tuple)."""
    return (x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7], x[8], x[9], x[10], x[11], x[12])


@jit(inline=True)
def _two_sources(xp, xa):
    """What the controllers read when the two sources have different latencies: position and
    velocity of the state xp, attitude and rates of the state xa (13-tuple p, v, q_wb, ω_b)."""
    return (xp[0], xp[1], xp[2], xp[3], xp[4], xp[5], xa[6], xa[7], xa[8], xa[9], xa[10], xa[11], xa[12])


def _run_one(x, veh, veh_model, ctrl_id, gains, ref, stop, loop, world, stream, rec, acc) -> None:
    """Simulate one flight in place on x (N_STATE,); accumulators into acc (N_ACC,).

    veh: the plant (packed Vehicle: the physics); veh_model: the vehicle the controller believes in
    (its laws, mixer allocation and limits; the same array, or an equal one, for a perfect model).
    world (World): wind, gust, turbulence, sensor noise, the two sources' latencies, the position
    source's rate; stream (2,) int64: the run's
    PCG32 (state, increment).

    ref (n_steps + 1, REF_COLS): reference at every physics step t_k = k·dt. loop (Loop): rates and
    termination; the goal test runs after each iteration from iteration loop.goal_from_iter on, the
    run times out after loop.max_iter iterations. rec (Recorder): where the samples go, if stored.
    """
    state, inc = stream[0], stream[1]
    steps_per_sample, samples_per_iter = loop.steps_per_sample, loop.samples_per_iter
    steps_per_outer, steps_per_inner = loop.steps_per_outer, loop.steps_per_inner
    max_iter, goal_from_iter, dt, diverge_m = loop.max_iter, loop.goal_from_iter, loop.dt, loop.diverge_m
    for i in range(N_ACC):
        acc[i] = 0.0
    f_hover = veh[P_MASS] * veh[P_G] / 4.0
    kf = veh[P_KF]
    same = same_vehicle(veh, veh_model)
    sample_dt = dt * steps_per_sample
    y = as_tuple(x)  # the state, as a tuple in the hot loop
    wind = (0.0, 0.0, 0.0)
    if WORLD:  # the world: wind (constant + gust + turbulence, held over each physics step), noise, latency
        w0, w1, w2 = world.wind[0], world.wind[1], world.wind[2]
        gusty = world.gust[4] > 0.0
        turb = world.turb_on
        windy = gusty or turb or w0 != 0.0 or w1 != 0.0 or w2 != 0.0
        wind = (w0, w1, w2)
        z = np.zeros(5)  # turbulence filter state, drawn from its stationary distribution
        tw = (0.0, 0.0, 0.0)
        buf = np.empty(12)  # the normal numbers of one draw
        if turb:
            state = _draw(buf, 6, state, inc)
            for i in range(5):
                for j in range(5):
                    z[i] += world.turb_p_chol[i, j] * buf[j]
        to_turb = 0
        if windy and not gusty and not turb:  # a constant wind: the sum the loop would form at every step
            wind = ((w0 + 0.0) + 0.0, (w1 + 0.0) + 0.0, (w2 + 0.0) + 0.0)
        noisy = world.noise[0] > 0.0 or world.noise[1] > 0.0 or world.noise[2] > 0.0 or world.noise[3] > 0.0
        delay = world.latency_steps  # the attitude and rates' (IMU) latency [physics steps]
        delay_pos = world.latency_pos_steps  # the position and velocity's (the position source's)
        depth = max(delay, delay_pos)
        hist = np.empty((depth + 1, 13))  # ring buffer of the last depth + 1 rigid-body states
        for j in range(depth + 1):
            for i in range(13):
                hist[j, i] = y[i]
        slot = depth  # k mod (depth + 1) at step k, counted (no division in the loop): -1 mod (depth + 1) before step 0
        pos_every = world.pos_every  # inner updates per update of the position source
        to_pos = 0  # inner updates until the position source's next update (no modulo in the loop)
        held = (y[0], y[1], y[2], y[3], y[4], y[5])  # the position source's last measurement (p, v)
    s = measurement(y)
    meas = s
    cmd = (0.0, 0.0, 0.0, 0.0, 0.0)
    thrust = (0.0, 0.0, 0.0, 0.0)
    wrench = (0.0, 0.0, 0.0, 0.0)
    omega_des = (y[13], y[14], y[15], y[16])
    sat = False
    to_inner = 0  # physics steps until the next inner / outer controller update (no modulo in the loop)
    inner_per_outer = steps_per_outer // steps_per_inner
    mem = np.zeros(N_MEM)  # the controller's memory (integrators, the last rates), zero at the start
    dt_outer, dt_inner = steps_per_outer * dt, steps_per_inner * dt  # its stages' periods
    to_outer = 0
    status = RUNNING
    n_samples = 0
    k = 0
    it = 0
    while status == RUNNING:
        for _ in range(samples_per_iter):
            for sub in range(steps_per_sample):
                if WORLD:
                    if turb:
                        if to_turb == 0:
                            to_turb = world.turb_every
                            state = _turbulence_step(z, world, state, inc, buf)
                            tw = (world.turb_c[0, 0] * z[0],
                                  world.turb_c[1, 1] * z[1] + world.turb_c[1, 2] * z[2],
                                  world.turb_c[2, 3] * z[3] + world.turb_c[2, 4] * z[4])
                            if not gusty:  # the wind changes only here: w + gust (0) + turbulence
                                wind = ((w0 + 0.0) + tw[0], (w1 + 0.0) + tw[1], (w2 + 0.0) + tw[2])
                        to_turb -= 1
                    if gusty:
                        g = _gust(world, k * dt)
                        wind = ((w0 + g[0]) + tw[0], (w1 + g[1]) + tw[1], (w2 + g[2]) + tw[2])
                    if depth > 0:
                        slot = 0 if slot == depth else slot + 1  # k mod (depth + 1)
                        for i in range(13):
                            hist[slot, i] = y[i]
                if to_inner == 0:
                    to_inner = steps_per_inner
                    if WORLD:
                        if depth > 0:  # the state of step k − d: slot (k − d) mod (depth + 1)
                            ia = slot - delay
                            if ia < 0:
                                ia += depth + 1
                            if delay_pos == delay:
                                s = measurement(hist[ia])
                            else:
                                ip = slot - delay_pos
                                if ip < 0:
                                    ip += depth + 1
                                s = _two_sources(hist[ip], hist[ia])
                        else:
                            s = measurement(y)
                        if noisy:  # 12 normals at every inner update, whatever the position source's rate
                            state, s = _noisy(s, world.noise, state, inc, buf)
                        if pos_every > 1:  # the position source's measurement, held between its updates
                            if to_pos == 0:
                                to_pos = pos_every
                                held = (s[0], s[1], s[2], s[3], s[4], s[5])
                            to_pos -= 1
                            s = (held[0], held[1], held[2], held[3], held[4], held[5], s[6], s[7], s[8], s[9],
                                 s[10], s[11], s[12])
                    else:
                        s = measurement(y)
                    meas = s
                    if to_outer == 0:
                        to_outer = inner_per_outer
                        cmd = OUTER(ref, k, s, gains, veh_model, cmd, mem, dt_outer)
                    to_outer -= 1
                    wrench_cmd = INNER(ref, k, cmd, s, gains, veh_model, mem, dt_inner)
                    if ROTORS:  # identified rotors: the model's mixer commands rotor speeds
                        thrust, omega_des, sat = mix_identified(wrench_cmd, veh_model)
                    else:
                        thrust, wrench, sat = actuate(wrench_cmd, veh, veh_model, same)
                        if LAG:
                            omega_des = rotor_speed(thrust, veh)
                if sub == 0:
                    # --- sample at t = n_samples·Δ ---
                    if EXTRAS and not LAG:  # ideal motors: the rotor states are the commanded speeds
                        w = rotor_speed(thrust, veh)
                        y = (y[0], y[1], y[2], y[3], y[4], y[5], y[6], y[7], y[8], y[9], y[10], y[11], y[12],
                             w[0], w[1], w[2], w[3])
                    ex = y[0] - ref[k, 0]
                    ey = y[1] - ref[k, 1]
                    ez = y[2] - ref[k, 2]
                    err = math.sqrt(ex * ex + ey * ey + ez * ez)
                    if CHECKS:
                        total = 0.0  # NaN or inf anywhere makes the sum non-finite
                        for i in range(N_STATE):
                            total += y[i]
                        if not math.isfinite(total):
                            status = DIVERGED_NONFINITE
                            break
                        if err > diverge_m:
                            status = DIVERGED_ERROR
                            break
                    acc[A_SSE] += ex * ex
                    acc[A_SSE + 1] += ey * ey
                    acc[A_SSE + 2] += ez * ez
                    if ROTORS:  # thrust and wrench of the rotor states (gyroscopic torques aside)
                        f, w_applied = identified_wrench((y[13], y[14], y[15], y[16]), veh)
                    elif LAG:  # thrust and wrench of the rotor states (the command lags behind)
                        f = (kf * y[13] * y[13], kf * y[14] * y[14], kf * y[15] * y[15], kf * y[16] * y[16])
                        w_applied = rotor_wrench(f, wrench[3], veh)
                    else:
                        f = thrust
                        w_applied = wrench
                    if EXTRAS:
                        if err > acc[A_MAX_ERR]:
                            acc[A_MAX_ERR] = err
                        acc[A_EFFORT] += ((f[0] - f_hover) ** 2 + (f[1] - f_hover) ** 2 + (f[2] - f_hover) ** 2
                                          + (f[3] - f_hover) ** 2) * sample_dt
                        if sat:
                            acc[A_N_SAT] += 1.0
                    if rec.store:
                        for i in range(N_STATE):
                            rec.x[n_samples, i] = y[i]
                        sv = controller_view(y)
                        for i in range(12):
                            rec.s[n_samples, i] = sv[i]
                        for i in range(4):
                            rec.wrench[n_samples, i] = w_applied[i]
                            rec.thrust[n_samples, i] = f[i]
                        rec.sat[n_samples] = sat
                        for i in range(3):
                            rec.wind[n_samples, i] = wind[i]
                        mv = controller_view(meas)
                        for i in range(12):
                            rec.meas[n_samples, i] = mv[i]
                    n_samples += 1
                if ROTORS:
                    y = rk4_identified(y, omega_des, veh, dt, wind)
                elif LAG:
                    y = rk4(y, wrench, omega_des, veh, dt, wind)
                else:
                    y = rk4_rigid(y, wrench, veh, dt, wind) + (y[13], y[14], y[15], y[16])
                k += 1
                to_inner -= 1
            if status != RUNNING:
                break
        if status != RUNNING:
            break
        it += 1
        if CHECKS and not math.isfinite(y[3] * y[3] + y[4] * y[4] + y[5] * y[5]):
            status = DIVERGED_NONFINITE
        elif it >= goal_from_iter and goal_reached(y, stop, loop.pos_tol, loop.vel_tol):
            status = REACHED_GOAL
        elif it >= max_iter:
            status = TIMEOUT
    for i in range(N_STATE):
        x[i] = y[i]
    acc[A_N_SAMPLES] = n_samples
    acc[A_ITER] = it
    acc[A_STATUS] = status
    acc[A_T_END] = k * dt
    fx, fy, fz = x[0] - ref[k, 0], x[1] - ref[k, 1], x[2] - ref[k, 2]
    acc[A_FINAL_ERR] = math.sqrt(fx * fx + fy * fy + fz * fz)


# ---- the variants ---------------------------------------------------------------------------------
# The template above reads these module globals as compile-time constants; `one_run` binds them per
# feature set (jit.specialise), so a variant's compiled loop holds only the paths its runs take.
OUTER, INNER = LAWS[CTRL_PD].outer, LAWS[CTRL_PD].inner  # the law's two stages: it alone is compiled in
LAG = True  # motor dynamics: the 17-state RK4 and the rotor-speed states (else ideal motors, 13 states)
ROTORS = False  # identified rotors (with LAG): their mixer, thrust and torque curves, rotor dynamics
# Pricing only (benchmarks/bench_sim.py turns them off to measure what they cost; every run keeps them):
WORLD = True  # the world's paths (wind, gust, turbulence, noise, latency, held position), each tested at run
#               time: a calm world flies them at ~1 % of a step's cost (measured: bench_sim's price table)
CHECKS = True  # the divergence checks: a non-finite state, the tracking-error bound
EXTRAS = True  # the accumulators beyond the squared error (max error, effort, saturated samples) and,
#                with ideal motors, the rotor speeds of each sample


class Variant(NamedTuple):
    """A compiled variant's features: the controller id, motor dynamics (else ideal motors),
    identified rotors (with motor dynamics; else the report's kF·ω² rotors). The world is not one:
    every variant flies calm and disturbed worlds alike (a calm world's bits are the same either
    way, and specialising on it bought ~1 % of a step: benchmarks/bench_sim.py's price table)."""

    ctrl: int
    lag: bool
    rotors: bool = False

    @property
    def name(self) -> str:
        """The variant's name, as in its compiled function's name: e.g. 'pd_ideal' ('rotors' in
        place of 'lag' / 'ideal' for identified rotors)."""
        motors = "rotors" if self.rotors else "lag" if self.lag else "ideal"
        return f"{LAWS[self.ctrl].name}_{motors}"


def features(ctrl_id, veh, veh_model=None) -> Variant:
    """The variant that flies these arguments of `run_one`."""
    ctrl = int(ctrl_id)
    if ctrl not in LAWS:
        raise ValueError(f"ctrl_id: unknown controller id {ctrl_id!r}; choose from {sorted(LAWS)}")
    rotors = bool(veh[P_IDENTIFIED] > 0.5)
    if veh_model is not None and rotors != bool(veh_model[P_IDENTIFIED] > 0.5):
        raise ValueError("veh_model: the controller's model and the plant must have the same rotor model "
                         "(both identified or both the report's)")
    return Variant(ctrl, rotors or bool(veh[P_MOTOR_K] > 0.0), rotors)


@functools.cache
def one_run(v: Variant, *, world: bool = True, checks: bool = True, extras: bool = True):
    """The compiled one-run loop of variant v (compiled, or loaded from the disk cache, on its first
    call). world=False, checks=False or extras=False leave out those parts (world=False: calm air
    whatever the World says): for pricing them only."""
    name = v.name + ("" if world else "_noworld") + ("" if checks else "_nochecks") + ("" if extras else "_noextras")
    outer, inner = LAWS[v.ctrl].outer, LAWS[v.ctrl].inner
    return specialise(_run_one, name, OUTER=outer, INNER=inner, LAG=v.lag or v.rotors, ROTORS=v.rotors, WORLD=world,
                      CHECKS=checks, EXTRAS=extras)


def is_built(fn) -> bool:
    """True when a variant's function (of `one_run` / `batch_run`) holds compiled code in this
    process: its next call starts at once (plain Python: always)."""
    return bool(getattr(fn, "signatures", True))


def run_one(x, veh, veh_model, ctrl_id, gains, ref, stop, loop, world, stream, rec, acc) -> None:
    """Simulate one flight in place on x (N_STATE,); accumulators into acc (N_ACC,): the variant of
    these arguments' features (`features`) runs `_run_one`, whose docstring describes the arguments."""
    one_run(features(ctrl_id, veh, veh_model))(x, veh, veh_model, ctrl_id, gains, ref, stop, loop, world,
                                                      stream, rec, acc)


def _run_batch(x0s, veh, veh_model, ctrl_id, gains_rows, ref, stops, loop, world, streams, rec, x_final,
               accs) -> None:
    """RUN_ONE for each row b of x0s (B, N_STATE), gains_rows (B, N_GAINS), stops (B, 3), streams
    (B, 2) in parallel (numba prange), metrics only (rec: a `no_recorder()`): accumulators into accs
    (B, N_ACC), end states x_final. A run's result depends on its own rows only. Compiled with
    parallel=True, numba marks the loop body's arrays as not aliased, which makes the flights ~5 %
    faster than the same variant called once per run (benchmarks/bench_sim.py: batch vs kernel)."""
    for b in prange(x0s.shape[0]):
        x = x0s[b].copy()
        acc = np.zeros(N_ACC)
        RUN_ONE(x, veh, veh_model, ctrl_id, gains_rows[b], ref, stops[b], loop, world, streams[b], rec, acc)
        accs[b] = acc
        x_final[b] = x


RUN_ONE = None  # in a batch variant: the one-run variant it calls


@functools.cache
def batch_run(v: Variant):
    """The compiled parallel batch loop of variant v (metrics only; it calls `one_run(v)`)."""
    return specialise(_run_batch, v.name, parallel=True, RUN_ONE=one_run(v))


def run_batch(x0s, veh, veh_model, ctrl_id, gains_rows, ref, stops, loop, world, streams, rec, x_final,
              accs) -> None:
    """`run_one` for each row of x0s in parallel, metrics only (see `_run_batch`; the threads:
    `jit.worker_threads`)."""
    if rec.store:
        raise ValueError("rec: a batch records nothing; pass layout.no_recorder()")
    batch_run(features(ctrl_id, veh, veh_model))(x0s, veh, veh_model, ctrl_id, gains_rows, ref, stops, loop, world,
                                                 streams, rec, x_final, accs)
