"""The simulation loop: fixed-step RK4, zero-order-hold controller at its own rates, rotor limits,
termination and divergence checks, metric accumulation. numba-compiled (cached) unless
QUADSIM_NO_JIT=1; the same source runs in both modes.

Timeline (docs/architecture.md §2.2): the run advances in iterations of `samples_per_iter` samples of
`steps_per_sample` RK4 steps. A sample (state, commands, rotor thrusts) is taken at the start of
each sample interval, so samples are t = 0, Δ, …, t_end - Δ. After every iteration the goal test
runs; the run times out after max_iter iterations. Divergence (non-finite state, or tracking error
beyond diverge_m) is checked at every sample and stops the run at once.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from quadsim._jit import jit, prange
from quadsim.controllers.base import controller_inner, controller_outer
from quadsim.dynamics import N_STATE, actuate, as_tuple, rk4, rk4_rigid, rotor_speed, rotor_wrench, same_vehicle
from quadsim.params import P_G, P_KF, P_MASS, P_MOTOR_K
from quadsim.rotation import euler_zxy_from_quat

RUNNING, REACHED_GOAL, TIMEOUT, DIVERGED_NONFINITE, DIVERGED_ERROR = 0, 1, 2, 3, 4
STATUS_NAMES = {REACHED_GOAL: "reached_goal", TIMEOUT: "timeout",
                DIVERGED_NONFINITE: "diverged", DIVERGED_ERROR: "diverged"}

# accumulator layout (N_ACC,)
A_SSE, A_MAX_ERR, A_N_SAT, A_EFFORT, A_FINAL_ERR, A_T_END, A_N_SAMPLES, A_ITER, A_STATUS = 0, 3, 4, 5, 6, 7, 8, 9, 10
N_ACC = 11


class Loop(NamedTuple):
    """A run's timing and termination settings (`simulate.loop_of` builds it from SimConfig and the
    trajectory): physics steps per 0.01 s sample, samples per 0.05 s iteration, physics steps per
    outer (position) and inner (attitude) controller update, the iteration limit, the first
    iteration after which the goal test runs, the physics step dt [s], the goal tolerances
    [m, m/s] and the divergence bound [m]."""

    steps_per_sample: int
    samples_per_iter: int
    steps_per_outer: int
    steps_per_inner: int
    max_iter: int
    goal_from_iter: int
    dt: float
    pos_tol: float
    vel_tol: float
    diverge_m: float


class Recorder(NamedTuple):
    """Where a run writes its samples (store=False: nowhere; the arrays are then 1-row dummies):
    x (N, N_STATE) state, s (N, 12) controller view, wrench (N, 4) applied (F, M), thrust (N, 4)
    rotor thrusts [N], sat (N,) a rotor at a limit."""

    store: bool
    x: np.ndarray
    s: np.ndarray
    wrench: np.ndarray
    thrust: np.ndarray
    sat: np.ndarray


def no_recorder() -> Recorder:
    """A Recorder that stores nothing (metrics-only runs)."""
    d2 = np.zeros((1, 1))
    return Recorder(False, d2, d2, d2, d2, np.zeros(1, dtype=np.bool_))


@jit(inline=True)
def goal_reached(x, stop, pos_tol, vel_tol) -> bool:
    """The goal test (after an iteration): ‖p − stop‖ < pos_tol [m] and ‖v‖ < vel_tol [m/s], for a
    state x (array or tuple). Shared by the kernel and quadsim.reference."""
    dx, dy, dz = x[0] - stop[0], x[1] - stop[1], x[2] - stop[2]
    speed = math.sqrt(x[3] * x[3] + x[4] * x[4] + x[5] * x[5])
    return math.sqrt(dx * dx + dy * dy + dz * dz) < pos_tol and speed < vel_tol


@jit(inline=True)
def controller_view(x):
    """The controllers' 12-state (p, v, (φ, θ, ψ), ω_b) as a tuple, of the full state x (array or tuple)."""
    phi, theta, psi = euler_zxy_from_quat(x[6], x[7], x[8], x[9])
    return (x[0], x[1], x[2], x[3], x[4], x[5], phi, theta, psi, x[10], x[11], x[12])


@jit
def run_one(x, veh, veh_model, ctrl_id, gains, ref, stop, loop, rec, acc) -> None:
    """Simulate one flight in place on x (N_STATE,); accumulators into acc (N_ACC,).

    veh: the plant (packed Vehicle: the physics); veh_model: the vehicle the controller believes in
    (its laws, mixer allocation and limits; the same array, or an equal one, for a perfect model).

    ref (n_steps + 1, REF_COLS): reference at every physics step t_k = k·dt. loop (Loop): rates and
    termination; the goal test runs after each iteration from iteration loop.goal_from_iter on, the
    run times out after loop.max_iter iterations. rec (Recorder): where the samples go, if stored.
    """
    steps_per_sample, samples_per_iter = loop.steps_per_sample, loop.samples_per_iter
    steps_per_outer, steps_per_inner = loop.steps_per_outer, loop.steps_per_inner
    max_iter, goal_from_iter, dt, diverge_m = loop.max_iter, loop.goal_from_iter, loop.dt, loop.diverge_m
    store = rec.store
    for i in range(N_ACC):
        acc[i] = 0.0
    f_hover = veh[P_MASS] * veh[P_G] / 4.0
    kf = veh[P_KF]
    lag = veh[P_MOTOR_K] > 0.0
    same = same_vehicle(veh, veh_model)
    sample_dt = dt * steps_per_sample
    y = as_tuple(x)  # the state, as a tuple in the hot loop
    s = controller_view(y)
    cmd = (0.0, 0.0, 0.0, 0.0, 0.0)
    thrust = (0.0, 0.0, 0.0, 0.0)
    wrench = (0.0, 0.0, 0.0, 0.0)
    omega_des = (y[13], y[14], y[15], y[16])
    sat = False
    to_inner = 0  # physics steps until the next inner / outer controller update (no modulo in the loop)
    inner_per_outer = steps_per_outer // steps_per_inner
    to_outer = 0
    status = RUNNING
    n_samples = 0
    k = 0
    it = 0
    while status == RUNNING:
        for _ in range(samples_per_iter):
            for sub in range(steps_per_sample):
                if to_inner == 0:
                    to_inner = steps_per_inner
                    s = controller_view(y)
                    if to_outer == 0:
                        to_outer = inner_per_outer
                        cmd = controller_outer(ctrl_id, ref, k, s, gains, veh_model, cmd)
                    to_outer -= 1
                    wrench_cmd = controller_inner(ctrl_id, ref, k, cmd, s, gains, veh_model)
                    thrust, wrench, sat = actuate(wrench_cmd, veh, veh_model, same)
                    if lag:
                        omega_des = rotor_speed(thrust, veh)
                if sub == 0:
                    # --- sample at t = n_samples·Δ ---
                    if not lag:  # ideal motors: the rotor states are the commanded speeds
                        w = rotor_speed(thrust, veh)
                        y = (y[0], y[1], y[2], y[3], y[4], y[5], y[6], y[7], y[8], y[9], y[10], y[11], y[12],
                             w[0], w[1], w[2], w[3])
                    ex = y[0] - ref[k, 0]
                    ey = y[1] - ref[k, 1]
                    ez = y[2] - ref[k, 2]
                    err = math.sqrt(ex * ex + ey * ey + ez * ez)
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
                    if err > acc[A_MAX_ERR]:
                        acc[A_MAX_ERR] = err
                    if lag:  # thrust and wrench of the rotor states (the command lags behind)
                        f = (kf * y[13] * y[13], kf * y[14] * y[14], kf * y[15] * y[15], kf * y[16] * y[16])
                        w_applied = rotor_wrench(f, wrench[3], veh)
                    else:
                        f = thrust
                        w_applied = wrench
                    acc[A_EFFORT] += ((f[0] - f_hover) ** 2 + (f[1] - f_hover) ** 2 + (f[2] - f_hover) ** 2
                                      + (f[3] - f_hover) ** 2) * sample_dt
                    if sat:
                        acc[A_N_SAT] += 1.0
                    if store:
                        for i in range(N_STATE):
                            rec.x[n_samples, i] = y[i]
                        sv = controller_view(y)
                        for i in range(12):
                            rec.s[n_samples, i] = sv[i]
                        for i in range(4):
                            rec.wrench[n_samples, i] = w_applied[i]
                            rec.thrust[n_samples, i] = f[i]
                        rec.sat[n_samples] = sat
                    n_samples += 1
                if lag:
                    y = rk4(y, wrench, omega_des, veh, dt)
                else:
                    y = rk4_rigid(y, wrench, veh, dt) + (y[13], y[14], y[15], y[16])
                k += 1
                to_inner -= 1
            if status != RUNNING:
                break
        if status != RUNNING:
            break
        it += 1
        if not math.isfinite(y[3] * y[3] + y[4] * y[4] + y[5] * y[5]):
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


@jit(parallel=True)
def run_batch(x0s, veh, veh_model, ctrl_id, gains_rows, ref, stops, loop, rec, x_final, accs) -> None:
    """run_one for each row i of x0s (B, N_STATE), gains_rows (B, N_GAINS), stops (B, 3), in
    parallel (numba prange), metrics only (rec: a `no_recorder()`): accumulators into accs
    (B, N_ACC), end states x_final."""
    for b in prange(x0s.shape[0]):
        x = x0s[b].copy()
        acc = np.zeros(N_ACC)
        run_one(x, veh, veh_model, ctrl_id, gains_rows[b], ref, stops[b], loop, rec, acc)
        accs[b] = acc
        x_final[b] = x
