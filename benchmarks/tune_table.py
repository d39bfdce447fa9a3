"""The tuned-gains table of the README (never asserted in tests): for PD and SE(3), on the report's
vehicle and on the Crazyflie 2.x `cf2x_L250`, in the indoor, outdoor-light and outdoor-moderate
worlds, the diamond flown by

    (a) the controller's default gains (the report's PD, the SE(3) 'crazyflie' preset),
    (b) the firmware's Mellinger defaults, on the vehicles it flies (the Crazyflie),
    (c) nominal-tuned: `tune` on the calm world, unconstrained (what the app's auto-tune did),
    (d) robust-constrained-tuned: `tune(objective="robust-mean", constraints=Constraints())` in
        that world, ROBUST_RUNS runs per candidate, a budget of ROBUST_BUDGET,

each then checked on FRESH_RUNS fresh runs (`quadsim.studies.tune.fresh_check`: plants and world
streams on a seed no tune uses), again with STRESS_S more latency on every sensor (what the
constraints ask the gains to survive: a radio link, a slower estimator), and by its margins
(`check_constraints` in that world).

    python benchmarks/tune_table.py                  # ~30-60 min on the 2-core machine
    python benchmarks/tune_table.py --markdown       # the README's table from the saved results
    python benchmarks/tune_table.py --structure      # (d)'s SE(3) and the Mellinger on cf2x_L250, indoors,
                                                     # on the nominal plant and with ±10 % mass

Results go to benchmarks/results/tune_table.json, one entry per case as it finishes; a rerun
skips the cases already there (delete the file to start over). `--robust-runs N --only CASE …`
tunes (d) with N runs per candidate for the cases named (e.g. se3/report/outdoor-moderate) into
benchmarks/results/tune_table_runsN.json.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import quadsim as q  # noqa: E402
from quadsim.model.controllers import spec_of  # noqa: E402
from quadsim.studies.tune import Constraints, check_constraints, fresh_check, tune  # noqa: E402

OUT = Path(__file__).with_name("results") / "tune_table.json"
CONTROLLERS = ("pd", "se3")
VEHICLES = ("report", "cf2x_L250")
WORLDS = ("indoor", "outdoor-light", "outdoor-moderate")
ROBUST_RUNS, ROBUST_BUDGET, NOMINAL_BUDGET, FRESH_RUNS = 16, 600, 2000, 400
STRESS_S = Constraints().latency_s  # 5 ms


def margins(sc: q.Scenario, rotor_share: float) -> dict:
    ok, viol, msgs, m = check_constraints(sc, Constraints(), rotor_limit_share=rotor_share)
    loops = {k: v for k, v in m.items() if isinstance(v, dict) and "disk_margin" in v}
    out: dict = {"feasible": ok, "violations": msgs}
    if loops:
        worst = min(loops, key=lambda k: loops[k]["disk_margin"])
        dm = min(loops, key=lambda k: loops[k]["dm_s"] / loops[k]["dm_required_s"])
        out.update(disk_margin=loops[worst]["disk_margin"], disk_loop=worst,
                   dm_ratio=loops[dm]["dm_s"] / loops[dm]["dm_required_s"], dm_loop=dm,
                   stable=m["closed_loop"]["stable"])
    return out


def entry(sc: q.Scenario, g, fresh, stressed) -> dict:
    return {"gains": g.to_dict(), "fresh": fresh.to_dict(), "stressed": stressed.to_dict(),
            "margins": margins(sc.with_(gains=g), fresh.rotor_limit_share)}


def stress(sc: q.Scenario) -> q.Scenario:
    d = sc.disturbance
    return sc.with_(disturbance=d.with_(latency_s=d.latency_s + STRESS_S, position_latency_s=d.position_delay_s
                                        + STRESS_S))


def check(sc: q.Scenario, gains: list) -> list:
    """fresh_check of every gain set in sc's world and in the stressed one: [(fresh, stressed), …]."""
    return list(zip(fresh_check(sc, gains, runs=FRESH_RUNS), fresh_check(stress(sc), gains, runs=FRESH_RUNS),
                    strict=True))


def run(done: dict, only: list[str] | None = None) -> None:
    for vname in VEHICLES:
        v = q.Vehicle.preset(vname)
        mel = spec_of("mellinger")
        for world in WORLDS:
            key = f"mellinger/{vname}/{world}"
            if key in done or not mel.flies(v) or only is not None:
                continue
            sc = q.Scenario(trajectory=q.DiamondHelix(), vehicle=v, disturbance=q.Disturbance.preset(world),
                            gains=mel.preset_for(v))
            ((f, s),) = check(sc, [sc.gains])
            done[key] = {"b_firmware": entry(sc, sc.gains, f, s)}
            save(done)
        for ctrl in CONTROLLERS:
            base = spec_of(ctrl).gains()
            calm = q.Scenario(trajectory=q.DiamondHelix(), vehicle=v, gains=base)
            nom = None
            for world in WORLDS:
                key = f"{ctrl}/{vname}/{world}"
                if key in done or (only is not None and key not in only):
                    continue
                if nom is None:
                    nom = tune(calm, budget=NOMINAL_BUDGET, seed=0, constraints=None)
                sc = calm.with_(disturbance=q.Disturbance.preset(world))
                rob = tune(sc, objective="robust-mean", runs=ROBUST_RUNS, budget=ROBUST_BUDGET, seed=0)
                t0 = time.perf_counter()
                fa, fc, fd = check(sc, [base, nom.best_gains, rob.best_gains])
                done[key] = {"a_default": entry(sc, base, *fa), "c_nominal": entry(sc, nom.best_gains, *fc),
                             "d_robust": entry(sc, rob.best_gains, *fd),
                             "tune": {"nominal_wall_s": nom.wall_s, "robust_wall_s": rob.wall_s,
                                      "robust_evaluations": rob.evaluations, "robust_message": rob.message,
                                      "robust_warm_start": rob.warm_start_evaluations,
                                      "robust_feasible": rob.feasible, "robust_at_bounds": list(rob.at_bounds),
                                      "fresh_wall_s": time.perf_counter() - t0}}
                save(done)
                print(key, json.dumps({k: done[key][k]["fresh"]["mean_mse_m2"] for k in
                                       ("a_default", "c_nominal", "d_robust")}), f"{rob.wall_s:.0f} s",
                      file=sys.stderr, flush=True)


def save(done: dict) -> None:
    OUT.parent.mkdir(exist_ok=True)
    OUT.write_text(json.dumps({"cores": os.cpu_count(), "robust_runs": ROBUST_RUNS, "robust_budget": ROBUST_BUDGET,
                               "nominal_budget": NOMINAL_BUDGET, "fresh_runs": FRESH_RUNS, "cases": done},
                              indent=1) + "\n")


def fmt(x) -> str:
    x = float(x)
    return "∞" if math.isinf(x) else ("—" if math.isnan(x) else f"{x:.3g}")


ROWS = (("a_default", "(a) default"), ("b_firmware", "(b) firmware Mellinger"), ("c_nominal", "(c) nominal-tuned"),
        ("d_robust", "(d) robust-constrained"))
NAMES = {"pd": "PD", "se3": "SE(3)", "mellinger": "Mellinger"}


def markdown(done: dict) -> str:
    lines = ["| vehicle | world | controller | gains | mean MSE [m²] | p95 MSE [m²] | flown mean [m²] | no crash | "
             f"+{1e3 * STRESS_S:g} ms: mean / no crash | worst disk α | delay margin / needed | feasible |",
             "|" + "---|" * 12]
    for vname in VEHICLES:
        for world in WORLDS:
            for ctrl in ("pd", "se3", "mellinger"):
                case = done.get(f"{ctrl}/{vname}/{world}")
                if case is None:
                    continue
                for key, label in ROWS:
                    if key not in case:
                        continue
                    f, m, st = case[key]["fresh"], case[key]["margins"], case[key]["stressed"]
                    disk = f"{m['disk_margin']:.2f} ({m['disk_loop']})" if "disk_margin" in m else "—"
                    dm = f"{m['dm_ratio']:.2f} ({m['dm_loop']})" if "dm_ratio" in m else "—"
                    lines.append(f"| {vname} | {world} | {NAMES[ctrl]} | {label} | {fmt(f['mean_mse_m2'])} | "
                                 f"{fmt(f['p95_mse_m2'])} | {fmt(f['mean_flown_mse_m2'])} | "
                                 f"{100 * f['success_share']:.1f} % | {fmt(st['mean_mse_m2'])} / "
                                 f"{100 * st['success_share']:.1f} % | {disk} | {dm} | "
                                 f"{'yes' if m['feasible'] else 'no'}{'' if 'disk_margin' in m else ' (rotors)'} |")
    return "\n".join(lines)


def cell(e: dict | None) -> str:
    if e is None:
        return "—"
    f = e["fresh"]
    return f"{fmt(f['mean_mse_m2'])} · {fmt(f['p95_mse_m2'])} · {100 * f['success_share']:.1f} %"


def summary(done: dict) -> str:
    """One row per vehicle, world and controller: each gain set's mean · p95 MSE [m²] · runs
    without a crash."""
    lines = ["| vehicle | world | controller | (a) default | (b) firmware Mellinger | (c) nominal-tuned | "
             "(d) robust-constrained |", "|" + "---|" * 7]
    for vname in VEHICLES:
        for world in WORLDS:
            mel = done.get(f"mellinger/{vname}/{world}", {}).get("b_firmware")
            for ctrl in CONTROLLERS:
                case = done.get(f"{ctrl}/{vname}/{world}")
                if case is None:
                    continue
                lines.append(f"| {vname} | {world} | {NAMES[ctrl]} | {cell(case['a_default'])} | {cell(mel)} | "
                             f"{cell(case['c_nominal'])} | **{cell(case['d_robust'])}** |")
    return "\n".join(lines)


def structure(done: dict) -> list[dict]:
    """(d)'s SE(3) gains and the firmware Mellinger on cf2x_L250 indoors (run 0), on the nominal
    plant and with a ±10 % mass error: the MSE per axis."""
    v = q.Vehicle.preset("cf2x_L250")
    d = done["se3/cf2x_L250/indoor"]["d_robust"]["gains"]
    se3 = q.SE3Gains(**{k: tuple(x) if isinstance(x, list) else x for k, x in d.items()})
    out = []
    for name, g in (("se3 (d)", se3), ("mellinger (b)", spec_of("mellinger").preset_for(v))):
        for mass in (0.0, 10.0, -10.0):
            sc = q.Scenario(trajectory=q.DiamondHelix(), vehicle=v.with_errors(mass_pct=mass), controller_vehicle=v,
                            gains=g, disturbance=q.Disturbance.preset("indoor"))
            m = q.simulate(sc).metrics
            out.append({"gains": name, "mass_error_pct": mass, "mse_m2": m.mse_m2, "mse_axis_m2": m.mse_axis_m2,
                        "status": m.status})
    return out


def main() -> None:
    global OUT, ROBUST_RUNS
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--markdown", action="store_true", help="print the tables of the saved results")
    ap.add_argument("--structure", action="store_true", help="(d)'s SE(3) against the Mellinger, per axis")
    ap.add_argument("--robust-runs", type=int, default=ROBUST_RUNS, help="(d)'s runs per candidate")
    ap.add_argument("--only", nargs="+", default=None, metavar="CASE", help="only these cases (ctrl/vehicle/world)")
    ns = ap.parse_args()
    if ns.robust_runs != ROBUST_RUNS:
        ROBUST_RUNS = ns.robust_runs
        OUT = OUT.with_name(f"tune_table_runs{ROBUST_RUNS}.json")
    done = json.loads(OUT.read_text())["cases"] if OUT.exists() else {}
    if ns.structure:
        for row in structure(done):
            print(json.dumps(row))
        return
    if not ns.markdown:
        run(done, ns.only)
    print(summary(done), markdown(done), sep="\n\n")


if __name__ == "__main__":
    main()
