"""Pinned linear analyses: the outputs of `quadsim.analysis.analyze` (and of the tuner's margins,
`margins_under_errors`) for a fixed set of scenarios, recorded so that a change meant to make the
analysis faster can be shown to leave its numbers alone.

`python tests/analysis_pins.py --write` records them in tests/data/analysis_pinned.json;
tests/test_analysis.py recomputes them. The cases: the four of benchmarks/bench_analysis.py, the
CLI's `analyze --json` of PD and SE(3) at motor lags 13.9 and 7.36 1/s (tests/test_stability.py's
must-show cases: unstable by a hair, stable with a −87.5° PM at one of three crossovers), and a few
that reach the other paths (latencies and a slow position source: the lifted multirate model; an
identified vehicle; the LQR without drag; a plant with parameter errors)."""

from __future__ import annotations

import contextlib
import io
import json
import math
import sys
from pathlib import Path

import numpy as np

import quadsim as q
from quadsim import analysis as an
from quadsim.cli import main

PATH = Path(__file__).resolve().parent / "data" / "analysis_pinned.json"
SETS = ("poles", "poles_z", "crossovers", "phase_crossovers")  # compared order-free

CLI_CASES = {f"cli {c} motor-lag {lag}": ["--controller", c, "--motor-lag", lag]
             for c in ("pd", "se3") for lag in ("13.9", "7.36")}


def scenario_cases() -> dict[str, tuple[q.Scenario, bool]]:
    """name -> (scenario, drag)."""
    slow_pos = q.Disturbance(latency_s=0.01, position_latency_s=0.05, position_rate_hz=10.0)
    return {
        "pd_report": (q.Scenario(), True),
        "lqr_tuned": (q.Scenario(gains=q.LQRGains.preset("tuned")), True),
        "lqr_report": (q.Scenario(gains=q.LQRGains.preset("report")), True),
        "pd_report_motor_lag": (q.Scenario(vehicle=q.Vehicle(motor_lag_per_s=50.0)), True),
        "pd lifted slow position source": (q.Scenario(disturbance=slow_pos, config=q.SimConfig(
            outer_rate_hz=100.0, inner_rate_hz=500.0)), True),
        "pd latencies 50 Hz source": (q.Scenario(disturbance=q.Disturbance(
            latency_s=0.004, position_latency_s=0.02, position_rate_hz=50.0), config=q.SimConfig(outer_rate_hz=500.0)),
            True),
        "lqr tuned latency motor lag": (q.Scenario(gains=q.LQRGains.preset("tuned"), vehicle=q.Vehicle(
            motor_lag_per_s=30.0), disturbance=q.Disturbance(latency_s=0.003)), True),
        "lqr report no drag": (q.Scenario(gains=q.LQRGains.preset("report")), False),
        "se3 cf2x_L250": (q.Scenario(gains=q.SE3Gains(), vehicle=q.Vehicle.preset("cf2x_L250")), True),
        "se3 motor lag 30 course yaw": (q.Scenario(gains=q.SE3Gains(), vehicle=q.Vehicle(
            motor_lag_per_s=30.0, yaw_through_rotors=False)), True),
        "pd plant errors": (q.Scenario(vehicle=q.Vehicle().with_errors(mass_pct=8.0, inertia_pct=-6.0, k_f_pct=4.0,
                                                                       arm_pct=2.0), controller_vehicle=q.Vehicle()),
                            True),
        "lqr tuned plant errors yaw": (q.Scenario(gains=q.LQRGains.preset("tuned"), vehicle=q.Vehicle().with_errors(
            mass_pct=-7.0, inertia_pct=9.0, k_f_pct=-3.0), controller_vehicle=q.Vehicle(),
            trajectory=q.Hover(yaw_rad=0.7)), True),
    }


def _exact(x):
    """JSON-ready with the non-finite floats kept apart ("inf", "-inf", "nan"), complex as [re, im]."""
    if isinstance(x, dict):
        return {str(k): _exact(v) for k, v in x.items()}
    if isinstance(x, np.ndarray):
        return _exact(x.tolist())
    if isinstance(x, (list, tuple)):
        return [_exact(v) for v in x]
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (complex, np.complexfloating)):
        return [_exact(float(x.real)), _exact(float(x.imag))]
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(x) else repr(float(x))
    if isinstance(x, np.integer):
        return int(x)
    return x


def record_of(a: an.Analysis) -> dict:
    """What is pinned of one analysis: its to_dict(), every loop's margins and the simultaneous and
    sampled numbers with inf / nan apart, the sampled poles and the text table."""
    return {"to_dict": a.to_dict(), "loops": _exact({k: m.to_dict() for k, m in a.loops.items()}),
            "simultaneous": _exact(a.simultaneous), "sampled": _exact(a.sampled),
            "poles_z": _exact(a.poles_z), "format_table": a.format_table()}


def cli_json(args: list[str]) -> dict:
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main(["analyze", *args, "--json"]) == 0
    return json.loads(out.getvalue())


def cli_scenario(args: list[str]) -> q.Scenario:
    """The scenario `quadsim analyze ARGS` analyses (its JSON is analyze(that).to_dict())."""
    from quadsim.cli.main import _build_parser, _scenario

    return _scenario(_build_parser().parse_args(["analyze", *args]))


def _under_errors(sc: q.Scenario) -> dict:
    em = an.margins_under_errors(sc, n=3, seed=1)
    return _exact({**em.to_dict(), "pm_deg": em.pm_deg})


def _check_constraints(sc: q.Scenario) -> object:
    from quadsim.studies.tune import Constraints, check_constraints

    return _exact(check_constraints(sc, Constraints()))


def cases() -> dict[str, tuple[q.Scenario, object]]:
    """"section/name" -> (scenario, compute): compute(scenario) gives the pinned record (JSON-ready)."""
    from quadsim import files

    out: dict[str, tuple[q.Scenario, object]] = {}
    for name, (sc, drag) in scenario_cases().items():
        out[f"analyze/{name}"] = (sc, lambda s, drag=drag: record_of(an.analyze(s, drag=drag)))
    for name, args in CLI_CASES.items():
        out[f"cli/{name}"] = (cli_scenario(args), lambda s: json.loads(files.dumps_json(an.analyze(s).to_dict())))
    for name in ("pd_report", "lqr_tuned"):
        sc = scenario_cases()[name][0]
        out[f"under_errors/{name}"] = (sc, _under_errors)
        out[f"check_constraints/{name}"] = (sc, _check_constraints)
    return out


def compute() -> dict:
    doc: dict = {"analyze": {}, "cli": {}, "under_errors": {}, "check_constraints": {}}
    for key, (sc, fn) in cases().items():
        section, name = key.split("/", 1)
        doc[section][name] = fn(sc)
    doc["cli"] = {name: cli_json(args) for name, args in CLI_CASES.items()}  # through the CLI itself
    return json.loads(json.dumps(doc))  # as the file holds it (tuples as lists)


if __name__ == "__main__":
    if "--write" not in sys.argv:
        sys.exit("usage: python tests/analysis_pins.py --write")
    from numerics import fingerprint

    from quadsim.runtime import limit_blas_threads

    limit_blas_threads()
    PATH.write_text(json.dumps({"environment": fingerprint(), **compute()}, indent=1, ensure_ascii=False) + "\n")
    print(f"wrote {PATH}")
