"""Fixed-step simulation settings: rates, the report's iteration, sampling, timeout, goal and
divergence tests."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from quadsim.model import _validate as v
from quadsim.model._validate import FieldError
from quadsim.model.fields import declare

MAX_TIME_LIMIT_S = 3600.0  # a longer run would need gigabytes for its reference table and samples


@dataclass(frozen=True)
class SimConfig:
    """Fixed-step simulation settings (defaults: docs/internals.md §2.1).

    Immutable; every field is checked on construction, and the whole step counts it implies
    (`steps_per_sample`, `samples_per_iteration`, `steps_per_outer`, `steps_per_inner`,
    `max_iterations`) are derived once.

    Attributes
    ----------
    physics_rate_hz : float, default 1000.0
        RK4 step rate [Hz]; must give a whole number of steps per sample.
    outer_rate_hz : float, default 1000.0
        Position-loop rate (PD outer loop) [Hz]; must divide physics_rate_hz, and be a whole
        fraction of inner_rate_hz.
    inner_rate_hz : float, default 1000.0
        Attitude-loop rate (PD inner loop; LQR and other single-loop controllers run here) [Hz];
        must divide physics_rate_hz.
    iteration_s : float, default 0.05
        The report's "iteration" (termination is checked after each) [s]; a whole number of samples.
    sample_s : float, default 0.01
        Time-series sampling interval [s]; a whole number of physics steps.
    max_time_s : float, default 30.0
        Timeout [s] (at most 3600 s).
    goal_pos_tol_m, goal_vel_tol_mps : float, default 0.05 and 0.05
        Reached goal when ‖p - stop‖ < goal_pos_tol_m [m] and ‖v‖ < goal_vel_tol_mps [m/s].
    diverge_error_m : float, default 10.0
        The run is stopped as diverged when ‖p - p_des‖ exceeds this [m].

    Raises
    ------
    ValueError
        A `FieldError` naming the field (config.<field>): a value that is not a finite number
        > 0, a rate or interval that is not a whole multiple of the one below it, or a
        max_time_s above 3600 s.

    Examples
    --------
    >>> from quadsim.model.config import SimConfig
    >>> c = SimConfig()
    >>> c.dt_s, c.steps_per_sample, c.samples_per_iteration, c.max_iterations
    (0.001, 10, 5, 600)
    >>> SimConfig(outer_rate_hz=500).steps_per_outer
    2
    >>> SimConfig(sample_s=0.0015)
    Traceback (most recent call last):
    ...
    quadsim.model._validate.FieldError: config.sample_s: 0.0015/0.001 = 1.5 is not a whole number >= 1
    """

    physics_rate_hz: float = declare(1000.0, unit="Hz", doc="RK4 step rate")
    outer_rate_hz: float = declare(1000.0, unit="Hz", doc="position-loop rate (must divide the physics rate)")
    inner_rate_hz: float = declare(1000.0, unit="Hz", doc="attitude-loop rate (single-loop laws run here)")
    iteration_s: float = declare(0.05, unit="s", doc="the report's iteration: termination is checked after each")
    sample_s: float = declare(0.01, unit="s", doc="time-series sampling interval")
    max_time_s: float = declare(30.0, unit="s", doc=f"timeout (at most {MAX_TIME_LIMIT_S:g} s)")
    goal_pos_tol_m: float = declare(0.05, unit="m", doc="goal reached when ‖p - stop‖ is below this …")
    goal_vel_tol_mps: float = declare(0.05, unit="m/s", doc="… and ‖v‖ below this")
    diverge_error_m: float = declare(10.0, unit="m", doc="stopped as diverged when ‖p - p_des‖ exceeds this")
    _derived: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        for name in ("physics_rate_hz", "outer_rate_hz", "inner_rate_hz", "iteration_s", "sample_s",
                     "max_time_s", "goal_pos_tol_m", "goal_vel_tol_mps", "diverge_error_m"):
            object.__setattr__(self, name, v.positive(f"config.{name}", getattr(self, name)))
        dt = 1.0 / self.physics_rate_hz
        d = self._derived
        d["steps_per_sample"] = v.integer_multiple("config.sample_s", self.sample_s, dt)
        d["samples_per_iteration"] = v.integer_multiple("config.iteration_s", self.iteration_s, self.sample_s)
        d["steps_per_outer"] = v.integer_multiple("config.outer_rate_hz", self.physics_rate_hz, self.outer_rate_hz)
        d["steps_per_inner"] = v.integer_multiple("config.inner_rate_hz", self.physics_rate_hz, self.inner_rate_hz)
        if d["steps_per_outer"] % d["steps_per_inner"]:
            raise FieldError("config.outer_rate_hz", "must be a whole fraction of {0}",
                             related=("config.inner_rate_hz",))
        if self.max_time_s > MAX_TIME_LIMIT_S:
            raise FieldError("config.max_time_s", f"must be <= {MAX_TIME_LIMIT_S:g} s, got {self.max_time_s:g}")
        # the run times out after the iteration that reaches max_time_s (30 s: after 600 iterations,
        # as the course simulator's loop of max_time/0.05 iterations)
        d["max_iterations"] = max(1, int(np.ceil(self.max_time_s / self.iteration_s - 1e-9)))

    @property
    def dt_s(self) -> float:
        return 1.0 / self.physics_rate_hz

    @property
    def steps_per_sample(self) -> int:
        return self._derived["steps_per_sample"]

    @property
    def samples_per_iteration(self) -> int:
        return self._derived["samples_per_iteration"]

    @property
    def steps_per_outer(self) -> int:
        return self._derived["steps_per_outer"]

    @property
    def steps_per_inner(self) -> int:
        return self._derived["steps_per_inner"]

    @property
    def max_iterations(self) -> int:
        return self._derived["max_iterations"]
