"""One scenario flown by several controllers, side by side (`quadsim compare`, the app's
comparison): the same trajectory, vehicle, world, start and random streams; only the control law
and its gains differ.

    >>> import quadsim
    >>> from quadsim.studies.compare import compare
    >>> c = compare(quadsim.Scenario(trajectory=quadsim.DiamondHelix()))
    >>> print(c.markdown())
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

from quadsim.model.controllers import REGISTRY, label_of, spec_of
from quadsim.simulation.serialize import scenario_to_dict
from quadsim.simulation.simulate import Gains, Result, Scenario, simulate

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
    """controller name → the scenario flown by it: `scenario` with its controller replaced by
    gains[name] (default: the scenario's own gains for its controller, the best tuned preset
    (ControllerSpec.presets[-1]) for the others). controllers: names (default: every registered controller)."""
    names = list(REGISTRY) if controllers is None else list(controllers)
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
            g = scenario.gains if scenario.gains.name == name else spec.preset(spec.presets[-1])
        elif not isinstance(g, spec.gains):
            raise ValueError(f"gains.{name}: expected {spec.gains.__name__}, got {type(g).__name__}")
        out[name] = scenario.with_(gains=g)
    return out


def compare(scenario: Scenario, controllers: Iterable[str] | None = None,
            gains: dict[str, Gains] | None = None) -> Comparison:
    """Fly `scenario` with each controller (see `scenarios`) and return the Comparison."""
    return Comparison({name: simulate(sc) for name, sc in scenarios(scenario, controllers, gains).items()})
