"""Every pinned flight (tests/pinned.py) gives today exactly the bits recorded in
tests/data/pinned_results.json where the numerics fingerprint is the recorded one; elsewhere every
metric within a tolerance measured here from nudged re-runs of the same case (tests/numerics.py).
The session's summary says which mode ran and, in the tolerance mode, how close it came."""

from __future__ import annotations

import json

import numerics
import pytest
from pinned import MONTECARLO, PATH, SWEEP, compute, flight_cases, flight_record, montecarlo_case, sweep_case

import quadsim

RECORDED = json.loads(PATH.read_text(encoding="utf-8"))
MODE, DIFFER = numerics.pin_mode(RECORDED["environment"])


@pytest.fixture(scope="module")
def today():
    return json.loads(json.dumps(compute()))  # as the file holds it (tuples as lists)


def _floor(sc: quadsim.Scenario, record: dict) -> float:
    """The relative floor of a flight's tolerance: its physics steps x eps (sums over the run)."""
    steps = float.fromhex(record["metrics"]["flight_time_s"]) * sc.config.physics_rate_hz
    return max(1000.0, steps) * numerics.EPS


def _mode_detail() -> str:
    return "fingerprint as recorded" if MODE == "bit-exact" else f"fingerprint differs in {', '.join(DIFFER)}"


def test_flights_are_unchanged(today):
    assert set(today["flights"]) == set(RECORDED["flights"])
    if MODE == "bit-exact":
        changed = [n for n, f in today["flights"].items() if f != RECORDED["flights"][n]]
        numerics.report("pinned flights", MODE, f"{len(today['flights'])} flights, every bit ({_mode_detail()})")
        assert not changed, f"changed (bit-exact): {changed}"
        return
    worst, where, bad = 0.0, "", []
    for name, sc in flight_cases().items():
        want = {k: RECORDED["flights"][name][k] for k in ("metrics", "reason", "failure")}
        got, spread = numerics.spread_of(lambda s, sc=sc: flight_record(s or sc),
                                         lambda rng, sc=sc: numerics.nudge_scenario(sc, rng))
        c = numerics.compare(got, want, spread, floor_rel=_floor(sc, want))
        bad += [f"{name}{m}" for m in c.mismatches]
        if c.worst > worst:
            worst, where = c.worst, f"{name}{c.worst_at}"
    numerics.report("pinned flights", MODE, f"{len(today['flights'])} flights' metrics, worst |Δ|/tolerance "
                    f"{worst:.2g} at {where} ({_mode_detail()})")
    assert not bad, "changed beyond the measured tolerance:\n" + "\n".join(bad[:40])


def test_montecarlo_and_sweep_are_unchanged(today):
    if MODE == "bit-exact":
        numerics.report("pinned Monte-Carlo and sweep", MODE, "every bit")
        assert today["montecarlo"] == RECORDED["montecarlo"]
        assert today["sweep"] == RECORDED["sweep"]
        return
    bad, worst = [], 0.0
    for key, case, sc in (("montecarlo", montecarlo_case, MONTECARLO), ("sweep", sweep_case, SWEEP)):
        def compute_case(s, case=case, sc=sc):
            return json.loads(json.dumps({k: v for k, v in case(s or sc).items() if k in ("metrics", "mse_m2")}))

        got, spread = numerics.spread_of(compute_case, lambda rng, sc=sc: numerics.nudge_scenario(sc, rng))
        want = {k: v for k, v in RECORDED[key].items() if k in got}
        c = numerics.compare(got, want, spread, floor_rel=30000 * numerics.EPS)
        bad += [f"{key}{m}" for m in c.mismatches]
        worst = max(worst, c.worst)
    numerics.report("pinned Monte-Carlo and sweep", MODE, f"metrics, worst |Δ|/tolerance {worst:.2g}")
    assert not bad, "\n".join(bad[:40])
