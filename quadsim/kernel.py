"""The simulation loop: fixed-step RK4, zero-order-hold controller at its own rates, rotor limits,
termination and divergence checks, metric accumulation. numba-compiled (cached) unless
QUADSIM_NO_JIT=1; the same source runs in both modes.

Timeline (DESIGN §1): the run advances in iterations of `samples_per_iter` samples of
`steps_per_sample` RK4 steps. A sample (state, commands, rotor thrusts) is taken at the start of
each sample interval, so samples are t = 0, Δ, …, t_end - Δ. After every iteration the goal test
runs; the run times out after max_iter iterations. Divergence (non-finite state, or tracking error
beyond diverge_m) is checked at every sample and stops the run at once.
"""

from __future__ import annotations

import math

import numpy as np

from quadsim._jit import jit, prange
from quadsim.controllers.base import N_CMD, controller_inner, controller_outer
from quadsim.dynamics import N_STATE, mix, rk4_step, rotor_speed_command
from quadsim.params import P_G, P_KF, P_MASS, P_MOTOR_K
from quadsim.rotation import euler_zxy_from_quat

RUNNING, REACHED_GOAL, TIMEOUT, DIVERGED_NONFINITE, DIVERGED_ERROR = 0, 1, 2, 3, 4
STATUS_NAMES = {REACHED_GOAL: "reached_goal", TIMEOUT: "timeout",
                DIVERGED_NONFINITE: "diverged", DIVERGED_ERROR: "diverged"}

# accumulator layout (N_ACC,)
A_SSE, A_MAX_ERR, A_N_SAT, A_EFFORT, A_FINAL_ERR, A_T_END, A_N_SAMPLES, A_ITER, A_STATUS = 0, 3, 4, 5, 6, 7, 8, 9, 10
N_ACC = 11


@jit
def controller_view(x, s) -> None:
    """The controllers' 12-state s (12,) = (p, v, (φ, θ, ψ), ω_b) of the full state x."""
    for i in range(6):
        s[i] = x[i]
    phi, theta, psi = euler_zxy_from_quat(x[6], x[7], x[8], x[9])
    s[6], s[7], s[8] = phi, theta, psi
    s[9], s[10], s[11] = x[10], x[11], x[12]


@jit
def run_one(x, veh, ctrl_id, gains, ref, stop, steps_per_sample, samples_per_iter, steps_per_outer,
            steps_per_inner, max_iter, dt, pos_tol, vel_tol, diverge_m, store,
            out_x, out_s, out_wrench, out_thrust, out_sat, acc) -> None:
    """Simulate one flight in place on x (N_STATE,); accumulators into acc (N_ACC,).

    ref (n_steps + 1, REF_COLS): reference at every physics step t_k = k·dt.
    With store, the sample series go to out_x (N, N_STATE), out_s (N, 12) [controller view],
    out_wrench (N, 4) [applied F, M], out_thrust (N, 4) [N], out_sat (N,) [rotor at a limit].
    """
    s = np.zeros(12)
    s_rec = np.zeros(12)
    cmd = np.zeros(N_CMD)
    wrench_cmd = np.zeros(4)
    wrench = np.zeros(4)
    thrust = np.zeros(4)
    omega_des = np.zeros(4)
    k1 = np.empty(N_STATE)
    k2 = np.empty(N_STATE)
    k3 = np.empty(N_STATE)
    k4 = np.empty(N_STATE)
    xt = np.empty(N_STATE)
    for i in range(N_ACC):
        acc[i] = 0.0
    f_hover = veh[P_MASS] * veh[P_G] / 4.0
    lag = veh[P_MOTOR_K] > 0.0
    sample_dt = dt * steps_per_sample
    status = RUNNING
    n_samples = 0
    k = 0
    it = 0
    sat = False
    while status == RUNNING:
        for _ in range(samples_per_iter):
            for sub in range(steps_per_sample):
                new_inner = k % steps_per_inner == 0
                if new_inner:
                    controller_view(x, s)
                    if k % steps_per_outer == 0:
                        controller_outer(ctrl_id, ref[k], s, gains, veh, cmd)
                    controller_inner(ctrl_id, ref[k], cmd, s, gains, veh, wrench_cmd)
                    sat = mix(wrench_cmd, veh, thrust, wrench)
                    rotor_speed_command(thrust, veh, omega_des)
                    if not lag:
                        for i in range(4):
                            x[13 + i] = omega_des[i]
                if sub == 0:
                    # --- sample at t = n_samples·Δ ---
                    ex = x[0] - ref[k, 0]
                    ey = x[1] - ref[k, 1]
                    ez = x[2] - ref[k, 2]
                    err = math.sqrt(ex * ex + ey * ey + ez * ez)
                    finite = True
                    for i in range(N_STATE):
                        if not math.isfinite(x[i]):
                            finite = False
                    if not finite:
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
                    if lag:
                        kf = veh[P_KF]
                        eff = 0.0
                        for i in range(4):
                            f = kf * x[13 + i] * x[13 + i]
                            eff += (f - f_hover) ** 2
                    else:
                        eff = 0.0
                        for i in range(4):
                            eff += (thrust[i] - f_hover) ** 2
                    acc[A_EFFORT] += eff * sample_dt
                    if sat:
                        acc[A_N_SAT] += 1.0
                    if store:
                        for i in range(N_STATE):
                            out_x[n_samples, i] = x[i]
                        if new_inner:
                            for i in range(12):
                                out_s[n_samples, i] = s[i]
                        else:
                            controller_view(x, s_rec)
                            for i in range(12):
                                out_s[n_samples, i] = s_rec[i]
                        for i in range(4):
                            out_wrench[n_samples, i] = wrench[i]
                            out_thrust[n_samples, i] = (veh[P_KF] * x[13 + i] * x[13 + i]) if lag else thrust[i]
                        out_sat[n_samples] = sat
                    n_samples += 1
                rk4_step(x, wrench, omega_des, veh, dt, k1, k2, k3, k4, xt)
                k += 1
            if status != RUNNING:
                break
        if status != RUNNING:
            break
        it += 1
        dx, dy, dz = x[0] - stop[0], x[1] - stop[1], x[2] - stop[2]
        speed = math.sqrt(x[3] * x[3] + x[4] * x[4] + x[5] * x[5])
        if not math.isfinite(speed):
            status = DIVERGED_NONFINITE
        elif math.sqrt(dx * dx + dy * dy + dz * dz) < pos_tol and speed < vel_tol:
            status = REACHED_GOAL
        elif it >= max_iter:
            status = TIMEOUT
    acc[A_N_SAMPLES] = n_samples
    acc[A_ITER] = it
    acc[A_STATUS] = status
    acc[A_T_END] = k * dt
    fx, fy, fz = x[0] - ref[k, 0], x[1] - ref[k, 1], x[2] - ref[k, 2]
    acc[A_FINAL_ERR] = math.sqrt(fx * fx + fy * fy + fz * fz)


@jit(parallel=True)
def run_batch(x0s, veh, ctrl_id, gains_rows, ref, stops, steps_per_sample, samples_per_iter,
              steps_per_outer, steps_per_inner, max_iter, dt, pos_tol, vel_tol, diverge_m,
              x_final, accs) -> None:
    """run_one for each row i of x0s (B, N_STATE), gains_rows (B, N_GAINS), stops (B, 3), in
    parallel (numba prange), metrics only: accumulators into accs (B, N_ACC), end states x_final."""
    dummy2 = np.zeros((1, 1))
    dummy1 = np.zeros(1, dtype=np.bool_)
    for b in prange(x0s.shape[0]):
        x = x0s[b].copy()
        acc = np.zeros(N_ACC)
        run_one(x, veh, ctrl_id, gains_rows[b], ref, stops[b], steps_per_sample, samples_per_iter,
                steps_per_outer, steps_per_inner, max_iter, dt, pos_tol, vel_tol, diverge_m, False,
                dummy2, dummy2, dummy2, dummy2, dummy1, acc)
        accs[b] = acc
        x_final[b] = x
