"""Scenario in, Result out: `simulate`, the public entry point of the simulator, and its Result."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from quadsim import kernel
from quadsim.kernel.layout import (
    A_STATUS,
    DIVERGED_ERROR,
    DIVERGED_NONFINITE,
    N_ACC,
    N_STATE,
    Recorder,
)
from quadsim.model._validate import FieldError
from quadsim.model.scenario import Scenario
from quadsim.model.trajectories import FlatOutputs
from quadsim.simulation.metrics import (
    SATURATED_SHARE,
    SATURATED_WINDOW_S,
    Failure,
    Metrics,
    classify_failure,
    step_response,
)
from quadsim.simulation.packing import kernel_args, sample_reference
from quadsim.simulation.serialize import quadsim_version, scenario_to_dict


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


def _first_rows(ref: FlatOutputs, n: int) -> FlatOutputs:
    """A FlatOutputs of copies of the first n rows of ref."""
    return FlatOutputs(**{f.name: getattr(ref, f.name)[:n].copy() for f in dataclasses.fields(ref)})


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
