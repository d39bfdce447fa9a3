"""One scenario flown by several controllers, side by side (`quadsim compare`, the app's
comparison): the same trajectory, vehicle, world, start and random streams; only the control law
and its gains differ.

    >>> import quadsim
    >>> from quadsim.studies.compare import compare
    >>> c = compare(quadsim.Scenario(trajectory=quadsim.DiamondHelix()), ["pd", "lqr", "se3"])
    >>> print(c.markdown())
    | controller | status | MSE [m²] | max error [m] | rotor at limit [%] | flight time [s] | effort [N²·s] |
    |---|---|---|---|---|---|---|
    | PD | reached goal | 1.264e-02 | 0.216 | 0 | 9 | 0.00393 |
    | LQR | reached goal | 3.419e-03 | 0.112 | 0 | 8.45 | 0.00398 |
    | SE(3) | reached goal | 1.070e-05 | 0.00667 | 0 | 7.95 | 0.00401 |
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

from quadsim.model.controllers import REGISTRY, label_of, spec_of
from quadsim.model.scenario import Gains, Scenario
from quadsim.simulation.serialize import scenario_to_dict
from quadsim.simulation.simulate import Result, simulate

COLUMNS = (("controller", "controller", ""), ("status", "status", ""), ("mse_m2", "MSE", "m²"),
           ("max_error_m", "max error", "m"), ("rotor_limit_pct", "rotor at limit", "%"),
           ("flight_time_s", "flight time", "s"), ("control_effort_N2s", "effort", "N²·s"))


def _row(name: str, r: Result) -> dict[str, Any]:
    m = r.metrics
    return {"controller": name, "status": m.status, "mse_m2": m.mse_m2, "max_error_m": m.max_error_m,
            "rotor_limit_pct": 100.0 * m.rotor_limit_fraction, "flight_time_s": m.flight_time_s,
            "control_effort_N2s": m.control_effort_N2s, "reason": r.reason}


@dataclass(frozen=True)
class Comparison:
    """results: controller name → Result, in the order flown."""

    results: dict[str, Result]

    def rows(self) -> list[dict[str, Any]]:
        """One dict per controller: status, mse_m2, max_error_m, rotor_limit_pct, flight_time_s,
        control_effort_N2s, reason."""
        return [_row(name, r) for name, r in self.results.items()]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: the rows and the shared scenario (with the first controller's gains)."""
        first = next(iter(self.results.values()))
        return {"rows": self.rows(), "scenario": scenario_to_dict(first.scenario),
                "gains": {name: r.scenario.gains.to_dict() for name, r in self.results.items()}}

    def markdown(self) -> str:
        """The metrics table as Markdown (the CLI and the app print it)."""
        head = "| " + " | ".join(f"{label} [{unit}]" if unit else label for _, label, unit in COLUMNS) + " |"
        lines = [head, "|" + "---|" * len(COLUMNS)]
        for row in self.rows():
            cells = []
            for key, _, _ in COLUMNS:
                val = row[key] if key != "controller" else label_of(row[key])
                if isinstance(val, float):
                    cells.append("n/a" if not math.isfinite(val) else f"{val:.3g}" if key != "mse_m2" else f"{val:.3e}")
                else:
                    cells.append(str(val).replace("_", " "))
            lines.append("| " + " | ".join(cells) + " |")
        return "\n".join(lines)


def scenarios(scenario: Scenario, controllers: Iterable[str] | None = None,
              gains: dict[str, Gains] | None = None) -> dict[str, Scenario]:
    """The scenario each controller flies in a comparison.

    Each is `scenario` with its controller replaced by gains[name]: the same trajectory, vehicle,
    world, start and random streams.

    Parameters
    ----------
    scenario : Scenario
        The shared scenario.
    controllers : iterable of str, optional
        Controller names (default: every registered controller that can fly the scenario's
        vehicle, REGISTRY's order).
    gains : dict of str to gains record, optional
        gains[name] for controller name (default: the scenario's own gains for its controller,
        for the others `ControllerSpec.preset_for` the vehicle: its own firmware preset, else the
        best tuned one).

    Returns
    -------
    dict of str to Scenario
        Controller name → the scenario flown by it, in the order of `controllers`.

    Raises
    ------
    ValueError
        If no controller is given, a name is unknown or given twice, or gains[name] is not that
        controller's gains record.

    Examples
    --------
    >>> from quadsim import LQRGains, Scenario, Vehicle
    >>> from quadsim.studies.compare import scenarios
    >>> flown = scenarios(Scenario())
    >>> list(flown), list(scenarios(Scenario(vehicle=Vehicle.preset("cf2x_P250"))))
    (['pd', 'lqr', 'se3'], ['pd', 'lqr', 'se3', 'mellinger', 'pid'])
    >>> flown["pd"] == Scenario(), flown["lqr"].gains == LQRGains.preset("tuned")
    (True, True)
    >>> scenarios(Scenario(), ["pd", "pd"])
    Traceback (most recent call last):
    ...
    ValueError: controllers: 'pd' is given twice
    """
    if controllers is None:  # every controller that can fly the vehicle
        names = [n for n, spec in REGISTRY.items() if spec.flies(scenario.design_vehicle)]
    else:
        names = list(controllers)
    if not names:
        raise ValueError("controllers: give at least one")
    gains = dict(gains or {})
    out: dict[str, Scenario] = {}
    for name in names:
        spec = spec_of(name)
        if name in out:
            raise ValueError(f"controllers: {name!r} is given twice")
        g = gains.get(name)
        if g is None:
            g = scenario.gains if scenario.gains.name == name else spec.preset_for(scenario.design_vehicle)
        elif not isinstance(g, spec.gains):
            raise ValueError(f"gains.{name}: expected {spec.gains.__name__}, got {type(g).__name__}")
        out[name] = scenario.with_(gains=g)
    return out


def compare(scenario: Scenario, controllers: Iterable[str] | None = None,
            gains: dict[str, Gains] | None = None) -> Comparison:
    """Fly one scenario with several controllers, side by side.

    Parameters
    ----------
    scenario : Scenario
        The shared scenario.
    controllers : iterable of str, optional
        Controller names (default: every registered controller).
    gains : dict of str to gains record, optional
        The gains per controller (default: see `scenarios`).

    Returns
    -------
    Comparison
        Controller name → Result (``.results``, in the order flown), with ``rows()``,
        ``to_dict()`` and ``markdown()``.

    Raises
    ------
    ValueError
        As `scenarios`.

    Examples
    --------
    >>> from quadsim import Hover, Scenario
    >>> from quadsim.studies.compare import compare
    >>> c = compare(Scenario(trajectory=Hover(duration_s=0.5), start_m=(0.1, 0.0, 1.0)), ["pd", "se3"])
    >>> [(row["controller"], row["status"], round(row["mse_m2"], 6)) for row in c.rows()]
    [('pd', 'reached_goal', 0.005918), ('se3', 'reached_goal', 0.004818)]
    """
    return Comparison({name: simulate(sc) for name, sc in scenarios(scenario, controllers, gains).items()})
