"""Which linear analysis a scenario's controller gets: the form its registry entry's `linearised`
gives (`Cascade`, `StateFeedback`, `FirmwareCascade`), each form's parts (`quadsim.analysis.linear`
for the continuous laws, `quadsim.analysis.firmware_pid` for the firmware PID); no controller is
named here."""

from __future__ import annotations

from collections.abc import Callable

from quadsim.analysis.firmware_pid import pid_parts
from quadsim.analysis.linear import _cascade_parts, _Ctx, _ctx_of, _Parts, _state_feedback_parts
from quadsim.model.controllers import REGISTRY, Cascade, FirmwareCascade, StateFeedback
from quadsim.model.scenario import Scenario
from quadsim.model.vehicle import Vehicle


def _firmware_parts(law: FirmwareCascade, model: Vehicle, plant: Vehicle, ctx: _Ctx) -> _Parts:
    return pid_parts(law.gains, model, plant, ctx)


_FORMS: dict[type, Callable[..., _Parts]] = {Cascade: _cascade_parts, StateFeedback: _state_feedback_parts,
                                             FirmwareCascade: _firmware_parts}


def _parts_of(scenario, plant: Vehicle | None, drag: bool) -> tuple[_Parts, _Ctx, str]:
    if not isinstance(scenario, Scenario):
        raise ValueError(f"scenario: expected a Scenario, got {type(scenario).__name__}")
    name = getattr(scenario.gains, "name", type(scenario.gains).__name__)
    spec = REGISTRY.get(name)
    if spec is None or spec.linearised is None:
        available = ", ".join(n for n, s in REGISTRY.items() if s.linearised is not None)
        raise ValueError(f"analysis: no linear analysis for controller {name!r}; available: {available}")
    law = spec.linearised(scenario.gains)
    ctx = _ctx_of(scenario, drag)
    plant = scenario.vehicle if plant is None else plant
    return _FORMS[type(law)](law, scenario.design_vehicle, plant, ctx), ctx, name
