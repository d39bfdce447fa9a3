"""The Scenario record: one flight's trajectory, controller gains, vehicle, world and settings,
checked on construction (the rules that tie its records together: `scenario_rule_errors`), and
the kernel state it starts from. `quadsim.simulation.packing` turns it into the kernel's arrays,
`quadsim.simulation.simulate.simulate` flies it."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import numpy.typing as npt

from quadsim.kernel.layout import (
    N_STATE,
)
from quadsim.model import _validate as v
from quadsim.model._validate import FieldError
from quadsim.model.config import SimConfig
from quadsim.model.controllers import REGISTRY, GainsRecord, PDGains, gains_types
from quadsim.model.disturbance import Disturbance
from quadsim.model.trajectories import DiamondHelix, Trajectory
from quadsim.model.vehicle import Vehicle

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
