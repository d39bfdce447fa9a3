"""Records as plain, JSON-ready dicts: the writing half of the scenario files (`quadsim.files` reads
them back, checking every field). Below `simulate` in the import graph, so that a Result can
describe itself (`Result.summary`) without the file layer."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from quadsim._version import __version__
from quadsim.model.fields import fields_dict

if TYPE_CHECKING:
    from quadsim.model.disturbance import Disturbance


def quadsim_version() -> str:
    """quadsim.__version__."""
    return __version__


SCENARIO_KEYS = ("quadsim_version", "trajectory", "controller", "vehicle", "config", "start_m", "stop_m", "model",
                 "disturbance", "initial_euler_rad", "initial_velocity_mps")


def scenario_to_dict(sc: Any) -> dict[str, Any]:  # a Scenario (simulate.py imports this module)
    """Everything a Scenario holds, as a JSON-ready dict (SCENARIO_KEYS; quadsim.files documents the format);
    `quadsim.files.scenario_from_dict` of it gives an equal Scenario."""
    return {
        "quadsim_version": quadsim_version(),
        "trajectory": {"name": sc.trajectory.name, **fields_dict(sc.trajectory)},
        "controller": {"name": sc.gains.name, **sc.gains.to_dict()},
        "vehicle": fields_dict(sc.vehicle),
        "config": fields_dict(sc.config),
        "start_m": None if sc.start_m is None else list(sc.start_m),
        "stop_m": None if sc.stop_m is None else list(sc.stop_m),
        "model": None if sc.controller_vehicle is None else fields_dict(sc.controller_vehicle),
        "disturbance": disturbance_to_dict(sc.disturbance),
        "initial_euler_rad": None if sc.initial_euler_rad is None else list(sc.initial_euler_rad),
        "initial_velocity_mps": None if sc.initial_velocity_mps is None else list(sc.initial_velocity_mps),
    }


def disturbance_to_dict(d: Disturbance) -> dict[str, Any]:
    """A Disturbance as a JSON/TOML-ready dict (gust and turbulence as nested tables or null)."""
    out = fields_dict(d)
    out["gust"] = None if d.gust is None else fields_dict(d.gust)
    out["turbulence"] = None if d.turbulence is None else fields_dict(d.turbulence)
    return out
