"""A Scenario packed into the compiled kernel's arrays: the reference table (cached per trajectory
and settings), the loop's timing and the world's paths (`loop_of`, `world_of`), and every argument
of a run (`kernel_args`), shared by `simulate` and the batch API."""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import TYPE_CHECKING, Any

import numpy as np

from quadsim import kernel
from quadsim.kernel.layout import (
    Loop,
    World,
    calm_world,
)
from quadsim.model.config import SimConfig
from quadsim.model.disturbance import Disturbance, dryden_filters, frozen_airspeed, psd_cholesky, rng_stream
from quadsim.model.scenario import Scenario
from quadsim.model.trajectories import FlatOutputs, Trajectory

if TYPE_CHECKING:
    from quadsim.kernel.loop import Variant  # numba-compiled: loaded by kernel.load() when used


@functools.lru_cache(maxsize=32)
def reference_table(trajectory: Trajectory, config: SimConfig) -> np.ndarray:
    """(n_steps + 1, REF_COLS) reference at every physics step t_k = k·dt of the longest run."""
    n_steps = config.max_iterations * config.samples_per_iteration * config.steps_per_sample
    table = trajectory.evaluate(np.arange(n_steps + 1) * config.dt_s).packed()
    table.setflags(write=False)
    return table


@functools.lru_cache(maxsize=32)
def sample_reference(trajectory: Trajectory, config: SimConfig) -> FlatOutputs:
    """The reference at every sample time t = n·Δ of the longest run (read-only arrays): a Result's
    `ref` is a copy of its first rows, the same numbers as evaluating the trajectory at the run's
    own sample times (the evaluation is elementwise), without paying that evaluation per run."""
    ref = trajectory.evaluate(np.arange(config.max_iterations * config.samples_per_iteration) * config.sample_s)
    for f in dataclasses.fields(ref):
        getattr(ref, f.name).setflags(write=False)
    return ref


def loop_of(scenario: Scenario) -> Loop:
    """The kernel's Loop record (rates, limits, termination) of a scenario."""
    cfg = scenario.config
    return Loop(
        steps_per_sample=cfg.steps_per_sample, samples_per_iter=cfg.samples_per_iteration,
        steps_per_outer=cfg.steps_per_outer, steps_per_inner=cfg.steps_per_inner, max_iter=cfg.max_iterations,
        goal_from_iter=int(math.ceil(scenario.trajectory.goal_check_from_s / cfg.iteration_s - 1e-9)),
        dt=cfg.dt_s, pos_tol=cfg.goal_pos_tol_m, vel_tol=cfg.goal_vel_tol_mps, diverge_m=cfg.diverge_error_m,
    )


def world_of(scenario: Scenario) -> World:
    """The kernel's World record of a scenario's disturbance (turbulence filters designed here),
    cached on what it depends on: a gains change does not redesign the filters."""
    return _world(scenario.disturbance, scenario.config, scenario.trajectory, scenario.start)


@functools.lru_cache(maxsize=64)
def _world(d: Disturbance, cfg: SimConfig, trajectory: Trajectory, start: tuple[float, float, float]) -> World:
    if d.calm:
        return calm_world()
    gust = np.zeros(5)
    if d.gust is not None:
        gust[:] = (*d.gust.amplitude_mps, d.gust.start_s, d.gust.length_s)
    z5 = np.zeros((5, 5))
    ad, ld, c, pc, every = z5, z5, np.zeros((3, 5)), z5, 1
    if d.turbulence is not None:
        t = d.turbulence
        sigma, length = t.sigma_and_scale(start[2])
        ad, ld, c, p = dryden_filters(sigma, length, frozen_airspeed(d, trajectory), t.update_s)
        pc = psd_cholesky(p)
        every = int(round(t.update_s / cfg.dt_s))
    noise = np.array([d.noise_pos_m, d.noise_vel_mps, d.noise_att_rad, d.noise_rate_rps])
    pos_every = 1 if d.position_rate_hz is None else int(round(cfg.inner_rate_hz / d.position_rate_hz))
    return World(np.asarray(d.wind_mps, dtype=float), gust, d.turbulence is not None, every, ad, ld, c, pc, noise,
                 int(round(d.latency_s / cfg.dt_s)), int(round(d.position_delay_s / cfg.dt_s)), pos_every)


def kernel_args(scenario: Scenario, run_index: int = 0) -> dict[str, Any]:
    """The compiled loop's arguments for a scenario but the state, recorder and accumulators
    (shared by simulate and the batch API); run_index picks the random stream."""
    sc = scenario
    psi0 = sc.trajectory.initial_yaw_rad
    veh, veh_model = _vehicles(sc)
    return dict(
        veh=veh, veh_model=veh_model,
        ctrl_id=sc.gains.ctrl_id,
        gains=sc.gains.packed(sc.design_vehicle, design_yaw_rad=psi0),
        ref=reference_table(sc.trajectory, sc.config), stop=np.asarray(sc.stop, dtype=float), loop=loop_of(sc),
        world=world_of(sc), stream=np.array(rng_stream(sc.disturbance.seed, run_index), dtype=np.int64),
    )


def kernel_ready(scenario: Scenario) -> bool:
    """True when the compiled kernel variant that `simulate(scenario)` runs is loaded in this
    process, so the run starts at once; False when that simulate will first compile the variant
    (~10 s on a 2-core machine, once per machine) or load it from the disk cache (a fraction of a
    second). The same variant flies `simulate_batch(scenario, …)`. Loads numba (not the variant)."""
    loop = kernel.load()
    return loop.is_built(loop.one_run(variant_of(scenario)))


def _vehicles(scenario: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """(the plant's packed vehicle, the controller's model of it: the same array when it has none)."""
    veh = scenario.vehicle.packed()
    return veh, veh if scenario.controller_vehicle is None else scenario.controller_vehicle.packed()


def variant_of(scenario: Scenario) -> Variant:
    """The kernel variant (`quadsim.kernel.loop.Variant`) that flies `scenario`: read from its law and
    vehicles only, not the whole packing (`kernel_args`). Loads numba (not the variant)."""
    return kernel.load().features(scenario.gains.ctrl_id, *_vehicles(scenario))
