"""Independent reference integrator: the course simulator's scheme, with scipy's `solve_ivp`
(DOP853, tight tolerances) and the controller evaluated continuously inside the ODE right-hand
side (no zero-order hold), one 0.05 s iteration per call as the course's ode45 loop did.

It reuses the kernel's dynamics, mixing and controller functions, so it checks the integration
and the zero-order hold, not the physics (the closed-form and report tests do that).
Used by the tests and the benchmark to bound the error of the fixed-step kernel. It is slow
(pure-Python right-hand side) and meant for smooth runs: a loop whose rotors saturate makes the
right-hand side discontinuous and the adaptive steps tiny.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

from quadsim.kernel.dynamics import actuate, derivative, rotor_speed, same_vehicle
from quadsim.kernel.laws import controller_inner, controller_outer
from quadsim.kernel.layout import N_STATE
from quadsim.kernel.loop import goal_reached, measurement
from quadsim.model.scenario import Scenario


@dataclass(frozen=True)
class ReferenceRun:
    """Samples t_s (N,) [s], pos_m (N, 3) [m], pos_des_m (N, 3); status, iterations, mse_m2, nfev."""

    t_s: np.ndarray
    pos_m: np.ndarray
    pos_des_m: np.ndarray
    status: str
    iterations: int
    mse_m2: float
    nfev: int


def _check(scenario: Scenario) -> None:
    """The reference flies the report's rotor model only (so never the Mellinger, which flies
    identified vehicles only, its integrators being state the right-hand side does not carry)."""
    for name, v in (("vehicle", scenario.vehicle), ("controller_vehicle", scenario.design_vehicle)):
        if v.rotor_model != "report":
            raise ValueError(f"{name}: the reference integrator flies the report's rotor model (kF·ω², kM·ω²), "
                             f"not an identified vehicle's ({v.rotor_model!r})")


def continuous_rhs(scenario: Scenario) -> Callable[[float, np.ndarray], np.ndarray]:
    """f(t, x) -> ẋ (N_STATE,) with the controller of `scenario` evaluated at (t, x) (ValueError for
    an identified vehicle or the Mellinger: `simulate_reference`)."""
    _check(scenario)
    veh = scenario.vehicle.packed()
    veh_model = scenario.design_vehicle.packed()
    same = same_vehicle(veh, veh_model)  # the kernel's test
    psi0 = scenario.trajectory.initial_yaw_rad
    gains = scenario.gains.packed(scenario.design_vehicle, design_yaw_rad=psi0)
    ctrl = scenario.gains.ctrl_id
    traj = scenario.trajectory
    lag = scenario.vehicle.motor_lag_per_s is not None
    out = np.empty(N_STATE)
    no_wind = np.zeros(3)  # the reference integrator flies calm scenarios
    cmd0 = (0.0,) * 5

    def f(t: float, x: np.ndarray) -> np.ndarray:
        ref = traj.evaluate(t).packed()
        s = measurement(x)
        cmd = controller_outer(ctrl, ref, 0, s, gains, veh_model, cmd0)
        wrench_cmd = controller_inner(ctrl, ref, 0, cmd, s, gains, veh_model)
        thrust, wrench, _ = actuate(wrench_cmd, veh, veh_model, same)
        omega_des = np.asarray(rotor_speed(thrust, veh)) if lag else np.zeros(4)
        derivative(x, np.asarray(wrench), omega_des, veh, no_wind, out)
        return out.copy()

    return f


def simulate_reference(scenario: Scenario, *, rtol: float = 1e-10, atol: float = 1e-12,
                       method: str = "DOP853") -> ReferenceRun:
    """Fly a scenario with scipy's solve_ivp and the controller evaluated continuously.

    Same termination as the kernel (goal test after each iteration, timeout); a failed or
    non-finite integration step ends the run as diverged. Slow (a pure-Python right-hand side):
    meant for short, smooth, calm runs (module docstring).

    Parameters
    ----------
    scenario : Scenario
        The flight (its disturbance is not flown: the reference integrator flies calm scenarios).
    rtol, atol : float, default 1e-10, 1e-12
        solve_ivp's relative and absolute tolerances.
    method : str, default "DOP853"
        solve_ivp's integration method.

    Returns
    -------
    ReferenceRun
        Samples t_s (N,) [s], pos_m (N, 3) [m], pos_des_m (N, 3) [m]; status, iterations, mse_m2
        [m²] and nfev (right-hand-side evaluations).

    Raises
    ------
    ValueError
        For an identified vehicle (naming `vehicle` or `controller_vehicle`; the Mellinger flies
        only those): the reference flies the report's rotor model.

    Examples
    --------
    The reference and the fixed-step kernel (`simulate`) on a short hover:

    >>> from quadsim import Hover, Scenario, SimConfig, simulate
    >>> from quadsim.simulation.reference import simulate_reference
    >>> sc = Scenario(trajectory=Hover(duration_s=0.5), start_m=(0.1, 0.0, 1.0), config=SimConfig(max_time_s=0.5))
    >>> ref = simulate_reference(sc)
    >>> ref.status, ref.iterations, round(ref.mse_m2, 6)
    ('timeout', 10, 0.008321)
    >>> round(simulate(sc).metrics.mse_m2, 6)
    0.008317
    """
    cfg = scenario.config
    f = continuous_rhs(scenario)
    x = scenario.initial_state()
    stop = np.asarray(scenario.stop)
    n = cfg.samples_per_iteration
    goal_from_s = scenario.trajectory.goal_check_from_s
    t_all, p_all, nfev, status, it = [], [], 0, "timeout", 0
    for it in range(1, cfg.max_iterations + 1):
        t0 = (it - 1) * cfg.iteration_s
        t_eval = t0 + np.arange(n + 1) * cfg.sample_s
        sol = solve_ivp(f, (t0, t_eval[-1]), x, method=method, t_eval=t_eval, rtol=rtol, atol=atol)
        nfev += sol.nfev
        if not sol.success or not np.all(np.isfinite(sol.y)):
            status = "diverged"
            break
        t_all.append(sol.t[:-1])
        p_all.append(sol.y[0:3, :-1].T)
        x = sol.y[:, -1].copy()
        reached = goal_reached(x, stop, cfg.goal_pos_tol_m, cfg.goal_vel_tol_mps)
        if reached and it * cfg.iteration_s >= goal_from_s - 1e-9:
            status = "reached_goal"
            break
    t = np.concatenate(t_all) if t_all else np.zeros(0)
    p = np.concatenate(p_all) if p_all else np.zeros((0, 3))
    p_des = scenario.trajectory.evaluate(t).pos_m
    mse = float(np.mean(np.sum((p - p_des) ** 2, axis=1))) if len(t) else float("nan")
    return ReferenceRun(t_s=t, pos_m=p, pos_des_m=p_des, status=status, iterations=it, mse_m2=mse, nfev=nfev)
