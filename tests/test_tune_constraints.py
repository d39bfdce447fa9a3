"""Constrained auto-tuning (quadsim.studies.tune): margins on the scenario's vehicle, a graded
penalty, robust plant draws on common random numbers, linked roll = pitch, an honest 'improved'."""

import json
import math
from pathlib import Path

import numerics
import numpy as np
import pytest

import quadsim as q
from quadsim.analysis import analyze
from quadsim.cli import main
from quadsim.simulation.batch import simulate_batch
from quadsim.studies.tune import (
    INFEASIBLE_COST,
    Constraints,
    check_constraints,
    costs,
    fresh_check,
    fresh_scenarios,
    penalised,
    plant_draws,
    robust_scenarios,
    search_space,
    tune,
)

SHORT = q.SimConfig(max_time_s=12.0)
HOVER = q.Scenario(trajectory=q.Hover(duration_s=0.5), start_m=(0.1, 0.0, 1.0))


def _feasible_by_analyze(sc: q.Scenario, c: Constraints) -> bool:
    a = analyze(sc)
    return a.stable and all(m.disk_margin >= c.disk_margin and m.dm_s >= c.delay_factor * (m.delay_s + c.latency_s)
                            for m in a.loops.values())


def test_constrained_best_satisfies_every_constraint_and_a_bad_start_is_moved_in():
    c = Constraints()
    bad = q.PDGains(kp_att=(3000.0, 3000.0, 900.0), kd_att=(40.0, 40.0, 40.0))  # too little damping for 5 ms more
    sc = HOVER.with_(gains=bad)
    ok, viol, msgs, _ = check_constraints(sc, c)
    assert not ok and viol > 0 and any(m.startswith(("roll", "pitch")) for m in msgs)
    res = tune(sc, budget=40, popsize=8, seed=1)
    assert res.start_cost >= INFEASIBLE_COST and res.best_cost < INFEASIBLE_COST
    assert res.feasible and res.violations == () and res.improved
    assert _feasible_by_analyze(sc.with_(gains=res.best_gains), c)  # re-checked with the full analysis
    assert set(res.margins) >= {"x", "roll", "pitch", "closed_loop"} and res.margins["closed_loop"]["stable"]
    a = analyze(sc.with_(gains=res.best_gains))
    assert res.margins["pitch"]["disk_margin"] == a.loops["pitch"].disk_margin
    assert res.margins["pitch"]["dm_s"] == a.loops["pitch"].dm_s


def test_graded_penalty_orders_infeasible_candidates_by_violation():
    c = Constraints()
    mild = HOVER.with_(gains=q.PDGains(kp_att=(3000.0, 3000.0, 900.0), kd_att=(40.0, 40.0, 40.0)))
    worse = HOVER.with_(gains=q.PDGains(kp_att=(3000.0, 3000.0, 900.0), kd_att=(20.0, 20.0, 40.0)))
    _, v1, _, _ = check_constraints(mild, c)
    _, v2, _, _ = check_constraints(worse, c)
    assert 0 < v1 < v2
    assert penalised(0.5, 0.0) == 0.5 < penalised(9e3, v1) < penalised(0.001, v2)  # any feasible beats any infeasible
    _, v3, msgs, _ = check_constraints(HOVER, c, rotor_limit_share=0.10)
    assert v3 == pytest.approx(1.0) and msgs == ["rotors: 10 % of samples at a limit > 5 %"]


TUNE_PINS = Path(__file__).resolve().parent / "data" / "tune_pinned.json"


def _unconstrained_searches() -> dict:
    """CMA-ES and the random search, unconstrained and unlinked: what the tuner gave before
    constraints, plant draws and links existed (recorded in tests/data/tune_pinned.json)."""
    cma = tune(HOVER, budget=30, popsize=4, seed=5, constraints=None, link=False)
    rnd = tune(HOVER, budget=30, seed=5, method="random", constraints=None, link=False)
    return {"cma": cma, "random": rnd}


def _record(r) -> dict:
    return {"best_cost": r.best_cost, "best_mse_m2": r.best_mse_m2, "history0": list(r.history[0]),
            "evaluations": r.evaluations, "kp_att": list(r.best_gains.kp_att)}


def test_constraints_none_is_the_unconstrained_search_bit_for_bit():
    """Where the numerics fingerprint is the recording's, the recorded values bit for bit. Elsewhere
    an optimiser follows another path from the first differing bit, so what holds by construction:
    the same result for the same seed, the start's cost first, a history that never rises, a best
    cost no worse than the start and equal to the best gains' own cost flown again."""
    rec = json.loads(TUNE_PINS.read_text(encoding="utf-8"))
    mode, differ = numerics.pin_mode(rec["environment"])
    got = _unconstrained_searches()
    for r in got.values():
        assert r.margins == {} and r.feasible and not r.constrained
    if mode == "bit-exact":
        numerics.report("pinned unconstrained tunes", mode, "CMA-ES and random search, every bit")
        assert {k: _record(r) for k, r in got.items()} == rec["searches"]
        return
    again = _unconstrained_searches()
    for name, r in got.items():
        assert _record(again[name]) == _record(r), name  # deterministic for its seed on this machine
        assert r.history[0] == (1, r.start_cost) and r.best_cost <= r.start_cost
        assert all(b[1] <= a[1] for a, b in zip(r.history, r.history[1:], strict=False))
        assert costs(HOVER, [r.best_gains])[0] == r.best_cost
        assert r.evaluations == rec["searches"][name]["evaluations"]  # the budget's use is not numerics
    numerics.report("pinned unconstrained tunes", mode, "outcomes that hold by construction (the path is the "
                    f"machine's; fingerprint differs in {', '.join(differ)})")


def test_robust_draws_are_common_random_numbers_fixed_by_the_tune_seed():
    v = q.Vehicle(motor_lag_per_s=40.0)
    a, b, other = plant_draws(v, 6, seed=3), plant_draws(v, 6, seed=3), plant_draws(v, 6, seed=4)
    assert a == b and a != other and len(set(a)) == 6
    masses = np.array([p.mass_kg for p in a]) / v.mass_kg
    assert np.all(np.abs(masses - 1) <= 0.1) and all(0.7 * 40 <= p.motor_lag_per_s <= 1.3 * 40 for p in a)
    assert all(p.inertia_kgm2[0] == p.inertia_kgm2[1] for p in a)  # a symmetric vehicle stays symmetric
    ident = q.Vehicle.preset("cf2x_L250")
    d = plant_draws(ident, 3, seed=0)
    assert all(p.rotor_dynamics != ident.rotor_dynamics for p in d)
    sc = q.Scenario(config=SHORT, vehicle=v, disturbance=q.Disturbance.preset("indoor"))
    assert all(s.design_vehicle == v for s in robust_scenarios(sc, 3))  # the controller keeps its model
    g = q.PDGains()
    c = costs(sc, [g, q.PDGains(kp_pos=(5.0, 9.0, 18.5)), g], objective="robust-mean", runs=3, seed=7)
    assert c[0] == c[2] != c[1]  # every candidate flies the same plants and streams
    assert costs(sc, [g], objective="robust-mean", runs=3, seed=8)[0] != c[0]  # another tune seed, other plants


def test_link_keeps_roll_equal_pitch_and_bounds_are_named():
    dims = search_space(q.PDGains(), link=True)
    assert len(dims) == 8
    assert [d.names for d in dims if d.field == "kp_att"] == [("kp_att[0]", "kp_att[1]"), ("kp_att[2]",)]
    res = tune(HOVER, budget=30, popsize=6, seed=2)
    g = res.best_gains
    assert g.kp_att[0] == g.kp_att[1] and g.kd_att[0] == g.kd_att[1] and g.kp_pos[0] == g.kp_pos[1]
    free = tune(HOVER, budget=30, popsize=6, seed=2, link=False, constraints=None)
    assert free.best_gains.kp_att[0] != free.best_gains.kp_att[1]
    # a start at the top of kp_pos[2]'s box that nothing beats: named as at a bound
    top = HOVER.with_(gains=q.PDGains(kp_pos=(6.19, 6.19, 60.0)))
    res = tune(top, budget=3, method="random", seed=0)
    assert res.best_gains == top.gains  # the start wins this seed's two random points
    at = tuple(n for d in search_space(top.gains, link=True) for n in d.names
               if getattr(top.gains, d.field)[d.index] in (d.lo, d.hi))  # from the field metadata
    assert res.at_bounds == at == ("kp_pos[2]",) and "at a search bound: kp_pos[2]" in res.message
    inner = tune(HOVER, budget=3, method="random", seed=0)  # the report's gains are inside the box
    assert inner.best_gains == HOVER.gains and inner.at_bounds == () and "search bound" not in inner.message


def test_fresh_check_is_the_robust_flights_on_fresh_seeds_and_counts_a_crash_as_infinite():
    sc = q.Scenario(config=SHORT, disturbance=q.Disturbance.preset("outdoor-light").with_(seed=5))
    g = [q.PDGains(), q.PDGains(kp_pos=(5.0, 5.0, 18.5))]
    a, b = fresh_check(sc, g, runs=5, seed=31)
    world = sc.with_(disturbance=sc.disturbance.with_(seed=36))  # run r on plant r of seed 31, streams of 5 + 31
    assert [s.vehicle for s in fresh_scenarios(sc, 5, seed=31)] == list(plant_draws(sc.vehicle, 5, seed=31))
    for got, gains in ((a, g[0]), (b, g[1])):
        ms = [simulate_batch(s.with_(gains=gains), run_indices=[r]).metrics[0]
              for r, s in enumerate(robust_scenarios(world, 5, seed=31))]
        mse = [m.mse_m2 for m in ms]
        assert got.mean_mse_m2 == np.mean(mse) == got.mean_flown_mse_m2 and got.p95_mse_m2 == max(mse)
        assert got.success_share == 1.0 and got.reached_goal_share == np.mean([m.status == "reached_goal" for m in ms])
        assert got.rotor_limit_share == np.mean([m.rotor_limit_fraction for m in ms])
    assert fresh_check(sc, g[:1], runs=5, seed=32)[0] != a  # another seed, other plants and streams
    # the report's PD on a Crazyflie 2.x with 136 ms motors: every run diverges
    cf = q.Scenario(config=SHORT, vehicle=q.Vehicle.preset("cf2x_L250"))
    (c,) = fresh_check(cf, [q.PDGains()], runs=3)
    assert c.success_share == 0.0 and math.isinf(c.mean_mse_m2) and math.isinf(c.p95_mse_m2)
    assert math.isnan(c.mean_flown_mse_m2) and c.to_dict()["mean_mse_m2"] == "inf"
    with pytest.raises(ValueError, match="runs"):
        fresh_check(sc, g, runs=0)


def test_a_robust_tune_warm_starts_from_a_nominal_one():
    sc = q.Scenario(config=SHORT)  # a calm world: the robust runs differ by their drawn plants
    pre = tune(sc, budget=81, popsize=8, seed=4)  # the pre-stage, as it runs inside
    res = tune(sc, objective="robust-mean", runs=3, budget=9, popsize=8, seed=4, warm_start=81)
    assert res.warm_start_evaluations == pre.evaluations == 81 and res.runs_flown == 3 * res.evaluations + 81
    assert pre.improved and pre.best_gains != sc.gains
    start, warm = costs(sc, [sc.gains, pre.best_gains], objective="robust-mean", runs=3, seed=4)
    assert res.start_cost == start  # the user's gains, not the pre-stage's, are the start
    assert res.history[0] == (2, min(start, warm)) and res.best_cost <= min(start, warm)
    cold = tune(sc, objective="robust-mean", runs=3, budget=9, popsize=8, seed=4, warm_start=0)
    assert cold.warm_start_evaluations == 0 and cold.history[0] == (1, start)
    assert tune(sc, budget=9, popsize=8, seed=4, warm_start=81).warm_start_evaluations == 0  # nominal: none
    with pytest.raises(ValueError, match="warm_start"):
        tune(sc, objective="robust-mean", warm_start=1)


def test_a_tune_that_cannot_improve_says_so():
    """By construction, on any machine: the random search's points depend on its seed and the search
    bounds, not on the start, so a start that is already the best of one search's points cannot be
    beaten by the same search again."""
    first = tune(HOVER, budget=3, method="random", seed=0, constraints=None)
    sc = HOVER.with_(gains=first.best_gains)
    res = tune(sc, budget=3, method="random", seed=0, constraints=None)
    assert res.start_cost == res.best_cost == first.best_cost and not res.improved
    assert res.message.startswith("no improvement") and res.best_gains == first.best_gains
    assert res.evaluations == 3  # the start and the two points that lost to it


def test_cli_tune_json_fields_and_bad_constraints(capsys):
    args = ["tune", "--trajectory", "hover", "--traj-param", "duration_s=0.5", "--start", "0.1,0,1", "--budget", "12",
            "--json"]
    assert main(args) == 0
    d = json.loads(capsys.readouterr().out)
    assert {"margins", "feasible", "violations", "at_bounds", "improved", "message"} <= set(d)
    assert d["constrained"] and isinstance(d["feasible"], bool) and "roll" in d["margins"]
    assert math.isfinite(d["margins"]["roll"]["disk_margin"])
    assert main([*args, "--constraints", "none"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert not d["constrained"] and d["margins"] == {}
    assert main([*args, "--constraints", "loose"]) == 2
    assert "--constraints" in capsys.readouterr().err


if __name__ == "__main__":  # python tests/test_tune_constraints.py --write: record tests/data/tune_pinned.json
    import sys

    if sys.argv[1:] != ["--write"]:
        sys.exit("usage: python tests/test_tune_constraints.py --write")
    from quadsim.runtime import limit_blas_threads

    limit_blas_threads()
    searches = {k: _record(r) for k, r in _unconstrained_searches().items()}
    doc = {"environment": numerics.fingerprint(), "searches": searches}
    TUNE_PINS.write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")
    print(f"wrote {TUNE_PINS}")
