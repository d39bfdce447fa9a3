"""The floor: a minimal hand-specialised kernel for one case only, the report's PD controller in a
calm world with ideal motors, plant = model, physics and both control loops at the same rate.

It runs the same arithmetic as quadsim's general kernel for that case, in the same order (13-state
RK4 with body drag, the Z-X-Y Euler extraction in the attitude loop, the mixer with clamping and
the wrench recomputed from the clamped thrusts, the squared error at every 0.01 s sample, the goal
test after every 0.05 s iteration), built from the same inlined functions, and nothing else: no
disturbance paths, no latency ring, no noise draws, no controller dispatch, no finite checks, no
saturation flags, rotor speeds, effort or max-error accumulators, no recorder. benchmarks/bench_sim.py
checks that it gives the general kernel's trajectory bit for bit, and times both in one run."""

from __future__ import annotations

import math

import numba
import numpy as np

from quadsim.kernel.dynamics import _axpy13, _combine13, mix, rigid_body_dot
from quadsim.kernel.laws import pd_inner, pd_outer
from quadsim.kernel.layout import N_MEM


@numba.njit(inline="always", error_model="numpy")
def rk4_unrolled(x, wrench, veh, dt, wind):
    """The classical RK4 step of the rigid body written out stage by stage (four call sites of the
    derivative): the kernel's rk4_rigid loops over stages 2-4 to compile faster, with the same
    arithmetic in the same order."""
    F, M1, M2, M3 = wrench[0], wrench[1], wrench[2], wrench[3]
    k1 = rigid_body_dot(x, F, M1, M2, M3, veh, wind)
    k2 = rigid_body_dot(_axpy13(x, 0.5 * dt, k1), F, M1, M2, M3, veh, wind)
    k3 = rigid_body_dot(_axpy13(x, 0.5 * dt, k2), F, M1, M2, M3, veh, wind)
    k4 = rigid_body_dot(_axpy13(x, dt, k3), F, M1, M2, M3, veh, wind)
    return _combine13(x, dt / 6.0, k1, k2, k3, k4)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def floor_run(x0, veh, gains, ref, steps_per_sample, samples_per_iter, max_iter, goal_from_iter, dt, stop,
              pos_tol, vel_tol, pos_out):
    """Fly from x0 (>= 13,) with packed vehicle veh and packed PD gains on the reference table ref;
    the sampled positions go to pos_out (N, 3). Returns (sums of squared errors x, y, z, samples,
    physics steps)."""
    y = (x0[0], x0[1], x0[2], x0[3], x0[4], x0[5], x0[6], x0[7], x0[8], x0[9], x0[10], x0[11], x0[12])
    calm = (0.0, 0.0, 0.0)
    wrench = (0.0, 0.0, 0.0, 0.0)
    cmd = (0.0, 0.0, 0.0, 0.0, 0.0)
    mem = np.zeros(N_MEM)  # unread by PD
    sx = sy = sz = 0.0
    n = 0
    k = 0
    it = 0
    while True:
        for _ in range(samples_per_iter):
            for sub in range(steps_per_sample):
                cmd = pd_outer(ref, k, y, gains, veh, cmd, mem, dt)
                wrench = mix(pd_inner(ref, k, cmd, y, gains, veh, mem, dt), veh)[1]
                if sub == 0:
                    ex, ey, ez = y[0] - ref[k, 0], y[1] - ref[k, 1], y[2] - ref[k, 2]
                    sx += ex * ex
                    sy += ey * ey
                    sz += ez * ez
                    pos_out[n, 0], pos_out[n, 1], pos_out[n, 2] = y[0], y[1], y[2]
                    n += 1
                y = rk4_unrolled(y, wrench, veh, dt, calm)
                k += 1
        it += 1
        if it >= goal_from_iter:
            dx, dy, dz = y[0] - stop[0], y[1] - stop[1], y[2] - stop[2]
            speed = math.sqrt(y[3] * y[3] + y[4] * y[4] + y[5] * y[5])
            if math.sqrt(dx * dx + dy * dy + dz * dz) < pos_tol and speed < vel_tol:
                break
        if it >= max_iter:
            break
    return sx, sy, sz, n, k


def floor_case(scenario):
    """The floor's arguments for `scenario` (which must be the floor's case), built with quadsim's
    own packing: (args tuple, samples capacity)."""
    from quadsim.simulation.packing import kernel_args

    a = kernel_args(scenario)
    loop = a["loop"]
    cap = loop.max_iter * loop.samples_per_iter
    args = (scenario.initial_state(), a["veh"], a["gains"], a["ref"], loop.steps_per_sample, loop.samples_per_iter,
            loop.max_iter, loop.goal_from_iter, loop.dt, a["stop"], loop.pos_tol, loop.vel_tol)
    return args, cap


def fly(args, cap: int):
    """(MSE [m²] as quadsim computes it, samples, physics steps, sampled positions (n, 3))."""
    pos = np.empty((cap, 3))
    sx, sy, sz, n, k = floor_run(*args, pos)
    return sx / n + sy / n + sz / n, n, k, pos[:n]
