"""Scenario in, Result out: the public entry point of the simulator."""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import numpy.typing as npt

from quadsim import kernel
from quadsim.kernel.layout import (
    A_STATUS,
    DIVERGED_ERROR,
    DIVERGED_NONFINITE,
    N_ACC,
    N_STATE,
    Loop,
    Recorder,
    World,
    calm_world,
)
from quadsim.model import _validate as v
from quadsim.model._validate import FieldError
from quadsim.model.config import SimConfig
from quadsim.model.controllers import REGISTRY, GainsRecord, PDGains, gains_types
from quadsim.model.disturbance import Disturbance, dryden_filters, frozen_airspeed, psd_cholesky, rng_stream
from quadsim.model.trajectories import DiamondHelix, FlatOutputs, Trajectory
from quadsim.model.vehicle import Vehicle
from quadsim.simulation.metrics import (
    SATURATED_SHARE,
    SATURATED_WINDOW_S,
    Failure,
    Metrics,
    classify_failure,
    step_response,
)
from quadsim.simulation.serialize import quadsim_version, scenario_to_dict

Gains = GainsRecord  # any registered controller's gains
# The gains records declare name and ctrl_id without ClassVar, so mypy does not match them to
# GainsRecord's ClassVar members: the few places that pass a record class as Gains ignore that
# ("not a GainsRecord to mypy"), until the records' declarations say ClassVar.


def check_start(name: str, start_m: npt.ArrayLike, trajectory: Trajectory, config: SimConfig) -> None:
    """ValueError naming `name` if the start point start_m (3,) [m] is config.diverge_error_m or more
    from the trajectory's position at t = 0: such a run would stop as diverged at its first sample."""
    p = np.asarray(start_m, dtype=float)
    d = float(np.linalg.norm(p - np.asarray(trajectory.start_m)))
    if d >= config.diverge_error_m:
        pt = ", ".join(f"{c:g}" for c in p)
        raise FieldError(name, f"({pt}) is {d:.4g} m from the reference at t = 0, beyond "
                         f"config.diverge_error_m = {config.diverge_error_m:g} m (the run would end at once)")


def scenario_rule_errors(trajectory: Trajectory, config: SimConfig, disturbance: Disturbance,
                         start_m: npt.ArrayLike | None) -> list[FieldError]:
    """The rules that tie a scenario's records together, one error per broken rule (each naming
    its field): a start within the divergence bound, the latencies and the turbulence update step
    whole numbers of physics steps, the inner-loop rate a whole multiple of the position source's
    rate. Scenario raises the first; a scenario file lists them all."""
    out = []
    if start_m is not None:
        try:
            check_start("start_m", start_m, trajectory, config)
        except FieldError as exc:
            out.append(exc)
    for name in ("latency_s", "position_latency_s"):
        value = getattr(disturbance, name)
        lat = (value or 0.0) / config.dt_s
        if abs(lat - round(lat)) > 1e-6:
            out.append(FieldError(f"disturbance.{name}", f"must be a whole number of physics steps of "
                                  f"{config.dt_s:g} s, got {value:g}"))
    rate = disturbance.position_rate_hz
    if rate is not None:
        n = config.inner_rate_hz / rate
        if round(n) < 1 or abs(n - round(n)) > 1e-9 * max(1.0, n):
            out.append(FieldError("disturbance.position_rate_hz", f"the inner-loop rate "
                                  f"(config.inner_rate_hz = {config.inner_rate_hz:g} Hz) must be a whole multiple "
                                  f"of it, got {rate:g} Hz"))
    t = disturbance.turbulence
    if t is not None:
        n = t.update_s / config.dt_s
        if abs(n - round(n)) > 1e-6 or round(n) < 1:
            out.append(FieldError("disturbance.turbulence.update_s", f"must be a whole number (≥ 1) of physics "
                                  f"steps of {config.dt_s:g} s, got {t.update_s:g}"))
    return out


def initial_state(
    vehicle: Vehicle, position_m: npt.ArrayLike, *, velocity_mps: npt.ArrayLike = (0.0, 0.0, 0.0),
    quat_wb: npt.ArrayLike = (1.0, 0.0, 0.0, 0.0), omega_b: npt.ArrayLike = (0.0, 0.0, 0.0)
) -> np.ndarray:
    """(N_STATE,) state at position_m (3,) [m]; at rest and level by default, rotors at hover speed."""
    x = np.zeros(N_STATE)
    # v.vector converts any array-like (np.asarray), though its hint says Sequence[float]
    x[0:3] = v.vector("start", position_m, 3)  # type: ignore[arg-type, unused-ignore]  # see above
    x[3:6] = v.vector("velocity_mps", velocity_mps, 3)  # type: ignore[arg-type, unused-ignore]  # see above
    q: np.ndarray = np.asarray(v.vector("quat_wb", quat_wb, 4))  # type: ignore[arg-type, unused-ignore]  # see above
    nq = float(np.linalg.norm(q))
    if nq == 0.0:
        raise ValueError("quat_wb: must be non-zero")
    x[6:10] = q / nq
    x[10:13] = v.vector("omega_b", omega_b, 3)  # type: ignore[arg-type, unused-ignore]  # see above
    x[13:17] = vehicle.rotor_speed_rpm(np.asarray(vehicle.hover_thrust_N / 4.0))
    return x


@dataclass(frozen=True)
class Scenario:
    """One flight: what is flown, by which controller, on which vehicle, in which world.

    Immutable and hashable; every field is checked on construction. `with_` gives a copy with
    fields replaced.

    Parameters
    ----------
    trajectory : Trajectory, default DiamondHelix()
        The reference to track (quadsim.model.trajectories).
    gains : PDGains, LQRGains or SE3Gains, default PDGains()
        The controller's gains; their type picks the controller.
    vehicle : Vehicle, default Vehicle()
        The plant: the physics.
    config : SimConfig, default SimConfig()
        Rates, sampling, timeout, goal and divergence tests.
    start_m, stop_m : (3,) float or None, default None
        Start and stop points [m] in W (None: the trajectory's own start / end point; `start` and
        `stop` resolve them). Stored as tuples of floats.
    controller_vehicle : Vehicle or None, default None
        The vehicle the controller believes in (None: the plant; `design_vehicle` resolves it).
    disturbance : Disturbance, default Disturbance()
        The world: wind, turbulence, sensor noise, latency (quadsim.model.disturbance).
    initial_euler_rad : (3,) float or None, default None
        The initial attitude as Z-X-Y Euler angles (φ, θ, ψ) [rad] (None: level).
    initial_velocity_mps : (3,) float or None, default None
        The initial velocity [m/s] in W (None: at rest).

    Raises
    ------
    ValueError
        Naming the field (a `FieldError`, with its path), for a field of the wrong type or a
        point that is not 3 finite numbers, and for the first broken rule that ties the records
        together (`scenario_rule_errors`): a start config.diverge_error_m or more from the
        reference at t = 0, a latency or turbulence update step that is not a whole number of
        physics steps.

    Examples
    --------
    >>> from quadsim import Hover, LQRGains, Scenario
    >>> sc = Scenario(trajectory=Hover(duration_s=0.5), gains=LQRGains.preset("tuned"), start_m=(0.1, 0, 1))
    >>> sc.gains.name, sc.start, sc.stop
    ('lqr', (0.1, 0.0, 1.0), (0.0, 0.0, 1.0))
    >>> sc.with_(start_m=None).start
    (0.0, 0.0, 1.0)
    >>> sc == sc.with_() and hash(sc) == hash(sc.with_())
    True
    >>> try:
    ...     Scenario(start_m=(0, 0, 20))
    ... except ValueError as e:
    ...     print(e.path, "|", e)
    start_m | start_m: (0, 0, 20) is 20 m from the reference at t = 0, beyond config.diverge_error_m = 10 m ...
    """

    trajectory: Trajectory = field(default_factory=DiamondHelix)
    gains: Gains = field(default_factory=PDGains)
    vehicle: Vehicle = field(default_factory=Vehicle)
    config: SimConfig = field(default_factory=SimConfig)
    start_m: tuple[float, float, float] | None = None
    stop_m: tuple[float, float, float] | None = None
    controller_vehicle: Vehicle | None = None
    disturbance: Disturbance = field(default_factory=Disturbance)
    initial_euler_rad: tuple[float, float, float] | None = None
    initial_velocity_mps: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.trajectory, Trajectory):
            raise FieldError("trajectory", f"expected a Trajectory, got {type(self.trajectory).__name__}")
        if not isinstance(self.gains, gains_types()):
            names = " or ".join(spec.gains.__name__ for spec in REGISTRY.values())
            raise FieldError("gains", f"expected {names}, got {type(self.gains).__name__}")
        if not isinstance(self.vehicle, Vehicle):
            raise FieldError("vehicle", f"expected a Vehicle, got {type(self.vehicle).__name__}")
        if self.controller_vehicle is not None and not isinstance(self.controller_vehicle, Vehicle):
            got = type(self.controller_vehicle).__name__
            raise FieldError("controller_vehicle", f"expected a Vehicle or None, got {got}")
        if not isinstance(self.disturbance, Disturbance):
            raise FieldError("disturbance", f"expected a Disturbance, got {type(self.disturbance).__name__}")
        if not isinstance(self.config, SimConfig):
            raise FieldError("config", f"expected a SimConfig, got {type(self.config).__name__}")
        for name in ("start_m", "stop_m"):
            val = getattr(self, name)
            if val is not None:
                object.__setattr__(self, name, v.vector(name.removesuffix("_m"), val, 3))
        for name in ("initial_euler_rad", "initial_velocity_mps"):
            val = getattr(self, name)
            if val is not None:
                object.__setattr__(self, name, v.vector(name, val, 3))
        if self.controller_vehicle is not None and self.controller_vehicle.identified != self.vehicle.identified:
            raise FieldError("controller_vehicle", "the controller's model and the plant must have the same rotor "
                             "model (both identified or both the report's)")
        check = getattr(self.gains, "check_vehicle", None)  # a law that flies some vehicles only
        if check is not None:
            check(self.design_vehicle)
        problems = scenario_rule_errors(self.trajectory, self.config, self.disturbance, self.start_m)
        if problems:
            raise problems[0]

    @property
    def design_vehicle(self) -> Vehicle:
        """The vehicle the controller believes in (`controller_vehicle`; None: the plant itself). The
        control laws, the mixer's allocation and limits and the LQR design use it; the physics
        uses `vehicle`."""
        return self.vehicle if self.controller_vehicle is None else self.controller_vehicle

    @property
    def start(self) -> tuple[float, float, float]:
        """The start point [m]: `start_m`, or the trajectory's position at t = 0 when it is None."""
        return self.start_m if self.start_m is not None else self.trajectory.start_m

    @property
    def stop(self) -> tuple[float, float, float]:
        """The stop point (the goal) [m]: `stop_m`, or the trajectory's end point when it is None."""
        return self.stop_m if self.stop_m is not None else self.trajectory.end_m

    def initial_state(self, start_m: npt.ArrayLike | None = None) -> np.ndarray:
        """(N_STATE,) state at t = 0: at start_m (default: `start`) with the initial attitude and
        velocity, body rates 0, rotors at hover speed."""
        quat = (1.0, 0.0, 0.0, 0.0)
        if self.initial_euler_rad is not None:
            from quadsim.kernel.rotation import euler_zxy_to_rot, rot_to_quat  # compiled: loaded when used

            quat = tuple(rot_to_quat(euler_zxy_to_rot(*self.initial_euler_rad)))
        vel = self.initial_velocity_mps if self.initial_velocity_mps is not None else (0.0, 0.0, 0.0)
        return initial_state(self.vehicle, self.start if start_m is None else start_m, velocity_mps=vel, quat_wb=quat)

    def with_(self, **changes: Any) -> Scenario:
        """A copy with fields replaced."""
        return replace(self, **changes)


@dataclass(frozen=True)
class Result:
    """A simulated flight: its metrics and its time series, as `simulate` returns it.

    The time series are sampled at the sample times t_s (N,) [s], every config.sample_s from
    t = 0 to the end of the run.

    Attributes
    ----------
    scenario : Scenario
        The scenario flown.
    metrics : Metrics
        The tracking metrics of the flight.
    t_s : (N,) ndarray
        The sample times [s].
    pos_m, vel_mps : (N, 3) ndarray
        Position [m] and velocity [m/s] in W.
    quat_wb : (N, 4) ndarray
        Attitude quaternion (w, x, y, z).
    euler_rad : (N, 3) ndarray
        Attitude as Z-X-Y Euler angles (φ, θ, ψ) [rad].
    omega_b : (N, 3) ndarray
        Body rates [rad/s].
    ref : FlatOutputs
        The reference at t_s.
    wrench : (N, 4) ndarray
        The wrench applied: F [N], M [N·m] (3).
    rotor_thrust_N, rotor_speed_rpm : (N, 4) ndarray
        Rotor thrusts [N] and speeds [rpm].
    rotor_saturated : (N,) bool ndarray
        True where a rotor was at a thrust limit.
    final_state : (N_STATE,) ndarray
        The state at t_end.
    reason : str
        Why the run stopped, in words.
    failure : str or None
        None unless the run diverged, then how: 'non-finite', 'saturated', 'oscillation' or
        'drift' (`metrics.classify_failure`, docs/internals.md §2.4).
    wind_mps : (N, 3) ndarray or None
        The wind [m/s].
    measured : (N, 12) ndarray or None
        What the controller last measured (p, v, Z-X-Y angles, rates; noise and latency included).
    run_index : int
        The random stream's index.

    Examples
    --------
    >>> from quadsim import Hover, Scenario, simulate
    >>> r = simulate(Scenario(trajectory=Hover(duration_s=0.5), start_m=(0.1, 0.0, 1.0)))
    >>> r.status, r.reason, r.failure
    ('reached_goal', 'reached goal after 21 iterations (1.05 s)', None)
    >>> r.t_s.shape, r.pos_m.shape, r.rotor_speed_rpm.shape
    ((105,), (105, 3), (105, 4))
    >>> round(float(abs(r.error_m).max()), 3)
    0.1
    >>> r.summary()["status"], r.summary()["scenario"]["start_m"]
    ('reached_goal', [0.1, 0.0, 1.0])
    """

    scenario: Scenario
    metrics: Metrics
    t_s: np.ndarray
    pos_m: np.ndarray
    vel_mps: np.ndarray
    quat_wb: np.ndarray
    euler_rad: np.ndarray
    omega_b: np.ndarray
    ref: FlatOutputs
    wrench: np.ndarray
    rotor_thrust_N: np.ndarray
    rotor_speed_rpm: np.ndarray
    rotor_saturated: np.ndarray
    final_state: np.ndarray
    reason: str
    failure: str | None = None
    wind_mps: np.ndarray | None = None
    measured: np.ndarray | None = None
    run_index: int = 0

    @property
    def status(self) -> str:
        """How the run ended: 'reached_goal', 'timeout' or 'diverged' (`metrics.status`)."""
        return self.metrics.status

    @property
    def error_m(self) -> np.ndarray:
        """(N, 3) position error p - p_des [m]."""
        return self.pos_m - self.ref.pos_m

    def summary(self) -> dict[str, Any]:
        """Metrics plus identity of the run, JSON-ready; "scenario" (`serialize.scenario_to_dict`) is the
        whole scenario, so `io.load_scenario` of this summary flies the same run again. A one-axis
        step test adds "step": rise, overshoot, settling, steady-state error (`metrics.step_response`)."""
        sc = self.scenario
        d: dict[str, Any] = {"controller": sc.gains.name, "trajectory": sc.trajectory.name,
             "start_m": list(sc.start), "stop_m": list(sc.stop), "reason": self.reason, "failure": self.failure}
        d.update(self.metrics.to_dict())
        step = step_response(self)
        if step is not None:
            d["step"] = step
        d["quadsim_version"] = quadsim_version()
        d["scenario"] = scenario_to_dict(sc)
        return d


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


def _first_rows(ref: FlatOutputs, n: int) -> FlatOutputs:
    """A FlatOutputs of copies of the first n rows of ref."""
    return FlatOutputs(**{f.name: getattr(ref, f.name)[:n].copy() for f in dataclasses.fields(ref)})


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
        sigma, length = t.spec(start[2])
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
    veh = sc.vehicle.packed()
    return dict(
        veh=veh, veh_model=veh if sc.controller_vehicle is None else sc.controller_vehicle.packed(),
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
    args = kernel_args(scenario)
    loop = kernel.load()
    return loop.is_built(loop.one_run(loop.features(args["ctrl_id"], args["veh"], args["veh_model"])))


def _reason(metrics: Metrics, failure: Failure | None, scenario: Scenario) -> str:
    cfg = scenario.config
    if failure is not None:
        t = metrics.n_samples * cfg.sample_s
        head = f"diverged at t = {t:.2f} s: "
        bound = f"the tracking error then passed the {cfg.diverge_error_m:g} m bound"
        if failure.kind == "non-finite":
            return head + "non-finite state (numerical blow-up)"
        n = failure.window_samples
        window = "the last second's samples" if n * cfg.sample_s >= SATURATED_WINDOW_S - 1e-9 else f"all {n} samples"
        if failure.kind == "saturated":
            return (head + f"rotors saturated (at a limit in {100 * failure.saturated_share:.0f} % of {window}): "
                    f"the gains ask for more than the rotors can give; {bound}")
        share = f"rotors at a limit in {100 * failure.saturated_share:.0f} % of {window}"
        osc = failure.oscillation
        if osc is not None:
            sat = f", {share}" if failure.saturated_share >= SATURATED_SHARE else ""
            return (head + f"growing oscillation ({osc.signal} peaks {osc.first_peak:.3g} → "
                    f"{osc.last_peak:.3g} {osc.unit}, period ≈ {osc.period_s:.2g} s){sat}; {bound}")
        rotors = share if failure.saturated_share > 0.0 else "rotors within their limits"
        return head + (f"left the {cfg.diverge_error_m:g} m bound around the reference (no growing oscillation; "
                       f"{rotors})")
    if metrics.status == "reached_goal":
        return f"reached goal after {metrics.iterations} iterations ({metrics.flight_time_s:.2f} s)"
    return f"timeout at {metrics.flight_time_s:.2f} s ({metrics.iterations} iterations)"


def simulate(scenario: Scenario | None = None, *, run_index: int = 0) -> Result:
    """Fly a scenario and return its Result.

    Parameters
    ----------
    scenario : Scenario, optional
        The flight (default: ``Scenario()``, PD on the diamond helix).
    run_index : int, default 0
        Selects the random stream (with the disturbance's seed): run i of `montecarlo` is
        ``simulate(sc, run_index=i)``. A calm scenario flies the same for every index.

    Returns
    -------
    Result
        The metrics and the time series of the flight.

    Raises
    ------
    ValueError
        If `scenario` is not a Scenario (a `FieldError`), or `run_index` is not an integer ≥ 0.

    Examples
    --------
    >>> from quadsim import DiamondHelix, Hover, Scenario, SimConfig, simulate
    >>> r = simulate(Scenario(trajectory=Hover(duration_s=0.5), start_m=(0.1, 0.0, 1.0)))
    >>> r.metrics.iterations, r.status
    (21, 'reached_goal')
    >>> round(r.metrics.mse_m2, 5)
    0.00592

    The first second of the report's diamond helix (PD), cut short by the timeout:

    >>> r = simulate(Scenario(trajectory=DiamondHelix(), config=SimConfig(max_time_s=1.0)))
    >>> r.metrics.iterations, r.status, round(r.metrics.mse_m2, 6)
    (20, 'timeout', 0.000592)
    """
    sc = Scenario() if scenario is None else scenario
    if not isinstance(sc, Scenario):
        raise FieldError("scenario", f"expected a Scenario, got {type(sc).__name__}")
    if isinstance(run_index, bool) or not isinstance(run_index, int | np.integer) or run_index < 0:
        raise ValueError(f"run_index: expected an integer ≥ 0, got {run_index!r}")
    cfg = sc.config
    args = kernel_args(sc, int(run_index))
    n_max = cfg.max_iterations * cfg.samples_per_iteration
    rec = Recorder(True, np.empty((n_max, N_STATE)), np.empty((n_max, 12)), np.empty((n_max, 4)),
                   np.empty((n_max, 4)), np.zeros(n_max, dtype=np.bool_), np.zeros((n_max, 3)), np.zeros((n_max, 12)))
    out_x, out_s, out_w, out_f, out_sat = rec.x, rec.s, rec.wrench, rec.thrust, rec.sat
    acc = np.zeros(N_ACC)
    x = sc.initial_state()
    kernel.load().run_one(x, **args, rec=rec, acc=acc)
    metrics = Metrics.from_accumulators(acc, final_pos_m=x[0:3], stop_m=args["stop"])
    n = metrics.n_samples
    t = np.arange(n) * cfg.sample_s
    ref = _first_rows(sample_reference(sc.trajectory, cfg), n)
    pos, euler, sat = out_x[:n, 0:3].copy(), out_s[:n, 6:9].copy(), out_sat[:n].copy()
    code = int(acc[A_STATUS])
    failure = None
    if code in (DIVERGED_NONFINITE, DIVERGED_ERROR):
        failure = classify_failure(code == DIVERGED_NONFINITE, t_s=t, error_m=pos - ref.pos_m, euler_rad=euler,
                                   rotor_saturated=sat, sample_s=cfg.sample_s, diverge_error_m=cfg.diverge_error_m)
    return Result(
        scenario=sc, metrics=metrics, t_s=t, pos_m=pos, vel_mps=out_x[:n, 3:6].copy(),
        quat_wb=out_x[:n, 6:10].copy(), euler_rad=euler, omega_b=out_x[:n, 10:13].copy(),
        ref=ref, wrench=out_w[:n].copy(), rotor_thrust_N=out_f[:n].copy(),
        rotor_speed_rpm=out_x[:n, 13:17].copy(), rotor_saturated=sat, final_state=x,
        reason=_reason(metrics, failure, sc), failure=None if failure is None else failure.kind,
        wind_mps=rec.wind[:n].copy(), measured=rec.meas[:n].copy(), run_index=int(run_index),
    )
