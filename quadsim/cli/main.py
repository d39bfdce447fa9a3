"""`quadsim` command line: run a scenario, write gains files, reproduce the report's table.

Bad input exits with code 2 and one line naming the field (no traceback).
"""

from __future__ import annotations

import argparse
import json
import sys

from quadsim.extras import MissingExtra, available, require
from quadsim.runtime import limit_blas_threads


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2
        raise _UsageError(message)


class _UsageError(Exception):
    pass


def _point(text: str):
    parts = text.split(",")
    if len(parts) != 3:
        raise argparse.ArgumentTypeError(f"expected X,Y,Z (three numbers), got {text!r}")
    try:
        return tuple(float(p) for p in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected X,Y,Z (three numbers), got {text!r}") from None


def _kv(text: str):
    """KEY=VALUE: a number, X,Y,Z (numbers separated by commas), rows of them separated by
    semicolons (mixing=-1,-1,1,1;-1,1,1,-1;-1,1,-1,1), or a word (yaw_mode=velocity)."""
    if "=" not in text:
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    k, val = text.split("=", 1)
    k, val = k.strip(), val.strip()
    try:
        return k, float(val)
    except ValueError:
        pass
    if ";" in val:
        try:
            return k, tuple(tuple(float(x) for x in row.split(",")) for row in val.split(";") if row.strip())
        except ValueError:
            raise argparse.ArgumentTypeError(f"{k}: expected rows of numbers (A,B;C,D), got {val!r}") from None
    if "," in val:
        try:
            return k, tuple(float(x) for x in val.split(","))
        except ValueError:
            raise argparse.ArgumentTypeError(f"{k}: expected numbers separated by commas, got {val!r}") from None
    if not val.isidentifier():
        raise argparse.ArgumentTypeError(f"{k}: expected a number, X,Y,Z or a word, got {val!r}")
    return k, val


def _waypoints(text: str):
    pts = [p for p in text.replace(" ", "").split(";") if p]
    try:
        return tuple(_point(p) for p in pts)
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(f'expected "x,y,z;x,y,z;…" (points of three numbers), got {text!r}') from None


def _angles_deg(text: str):
    import math

    return tuple(math.radians(a) for a in _point(text))


def _add_scenario_args(run) -> None:
    from quadsim.model.controllers import REGISTRY
    from quadsim.model.trajectories import TRAJECTORIES

    run.add_argument("--scenario", metavar="FILE",
                     help="fly the scenario of a JSON file (a scenario file, `run --json` output, run.json or the "
                          "app's summary.json); the options below then may not be given")
    run.add_argument("--controller", choices=list(REGISTRY), default=None,
                     help="controller (default: the gains file's, else pd)")
    run.add_argument("--trajectory", choices=list(TRAJECTORIES), default=None,
                     help="default: the gains file's [trajectory], else diamond (minsnap with --waypoints)")
    run.add_argument("--traj-param", type=_kv, action="append", default=[], metavar="KEY=VALUE",
                     help="trajectory parameter, e.g. radius_m=1.5, duration_s=10, yaw_mode=velocity (repeatable)")
    run.add_argument("--waypoints", type=_waypoints, default=None, metavar='"X,Y,Z;X,Y,Z;…"',
                     help="minimum-snap waypoints [m] (implies --trajectory minsnap)")
    run.add_argument("--pptraj", metavar="FILE", default=None,
                     help="fly a crazyswarm2 piecewise-polynomial CSV (implies --trajectory pptraj; see "
                          "`quadsim pptraj`)")
    run.add_argument("--gains", metavar="FILE", help="gains TOML (see `quadsim gains`)")
    presets = sorted({p for spec in REGISTRY.values() for p in spec.presets})
    run.add_argument("--preset", choices=presets, default=None,
                     help="gains preset when no --gains file is given (default: the controller's first: "
                          + "; ".join(f"{n}: {', '.join(spec.presets)}" for n, spec in REGISTRY.items()) + ")")
    run.add_argument("--initial-euler-deg", type=_angles_deg, default=None, metavar="R,P,Y",
                     help="initial attitude, Z-X-Y Euler angles roll, pitch, yaw [deg] (default: level)")
    run.add_argument("--initial-velocity", type=_point, default=None, metavar="X,Y,Z",
                     help="initial velocity in W [m/s] (default: at rest)")
    run.add_argument("--start", type=_point, metavar="X,Y,Z", help="start point [m] (default: trajectory start)")
    run.add_argument("--stop", type=_point, metavar="X,Y,Z", help="goal point [m] (default: trajectory end)")
    from quadsim.model.config import SimConfig
    from quadsim.model.disturbance import PRESETS, W20_KT, Disturbance, Turbulence
    from quadsim.model.fields import declared, describe
    from quadsim.model.vehicle import Vehicle

    cfg = {f.name: f for f in declared(SimConfig)}
    run.add_argument("--physics-rate", type=float, default=None, metavar="HZ",
                     help=f"{cfg['physics_rate_hz'].metadata['doc']} (default: {cfg['physics_rate_hz'].default:g})")
    run.add_argument("--outer-rate", type=float, default=None, metavar="HZ",
                     help="position-loop rate (default: the physics rate)")
    run.add_argument("--inner-rate", type=float, default=None, metavar="HZ",
                     help="attitude-loop rate (default: the physics rate)")
    run.add_argument("--max-time", type=float, default=None, metavar="S",
                     help=f"timeout [s] (default: {cfg['max_time_s'].default:g})")
    run.add_argument("--vehicle", default=None, metavar="NAME",
                     help="a vehicle of the catalogue (`quadsim vehicles`; default: report); --motor-lag and "
                          "--vehicle-param change it")
    run.add_argument("--motor-lag", type=float, default=None, metavar="K",
                     help="first-order motor lag gain k [1/s] (default: ideal motors)")
    run.add_argument("--course-yaw", action="store_true",
                     help="pass the yaw moment through unclamped, as the course simulator did")
    run.add_argument("--vehicle-param", type=_kv, action="append", default=[], metavar="KEY=VALUE",
                     help="a field of the vehicle (repeatable; the options above win): "
                          + "; ".join(describe(f) for f in declared(Vehicle)))
    run.add_argument("--config-param", type=_kv, action="append", default=[], metavar="KEY=VALUE",
                     help="a field of the simulation settings (repeatable; the options above win): "
                          + "; ".join(describe(f) for f in declared(SimConfig)))

    d = run.add_argument_group("disturbances (default: calm; options override the preset and the gains file's "
                               "[disturbance] table)")
    d.add_argument("--disturbance", choices=list(PRESETS), default=None, metavar="PRESET",
                   help=f"a named world: {', '.join(PRESETS)}")
    d.add_argument("--seed", type=_nonneg_int, default=None, help="seed of the random streams (default 0)")
    d.add_argument("--wind", type=_point, metavar="X,Y,Z", help="constant wind in W [m/s]")
    d.add_argument("--gust", type=_gust, metavar="AX,AY,AZ,START,LENGTH",
                   help="a 1−cos gust: amplitude [m/s], start [s], length [s]")
    d.add_argument("--turbulence", choices=list(W20_KT), default=None, help="Dryden turbulence (MIL-F-8785C)")
    meta = {f.name: f.metadata for f in declared(Disturbance)}
    for opt, name in (("--noise-pos", "noise_pos_m"), ("--noise-vel", "noise_vel_mps"),
                      ("--noise-att", "noise_att_rad"), ("--noise-rate", "noise_rate_rps")):
        d.add_argument(opt, type=float, default=None, metavar=meta[name]["unit"].upper(),
                       help=f"{meta[name]['doc']} [{meta[name]['unit']}]")
    d.add_argument("--latency-ms", type=float, default=None, metavar="MS",
                   help="measurement latency [ms]: the attitude and rates (IMU), and the position and velocity "
                        "unless --position-latency-ms is given")
    d.add_argument("--position-latency-ms", type=float, default=None, metavar="MS",
                   help="the position source's latency [ms] (default: --latency-ms)")
    d.add_argument("--position-rate", type=float, default=None, metavar="HZ",
                   help="the position source's update rate [Hz]: position and velocity held in between (the "
                        "inner-loop rate must be a whole multiple; default: every controller update)")
    d.add_argument("--turbulence-param", type=_kv, action="append", default=[], metavar="KEY=VALUE",
                   help="a field of the Dryden turbulence (repeatable; 'none' unsets an optional one; without "
                        "--turbulence or a preset's turbulence it starts from light): "
                        + "; ".join(describe(f) for f in declared(Turbulence)))
    for opt, what in (("--mass-error", "mass"), ("--inertia-error", "inertia (all three axes)"),
                      ("--kf-error", "rotor thrust coefficient kF (kM with it)"), ("--arm-error", "arm length")):
        run.add_argument(opt, type=float, default=None, metavar="PCT",
                         help=f"the plant's {what} is (1 + PCT/100) × the model's (the controller's)")


# options that define a scenario, which a --scenario file defines already (attribute, option)
_SCENARIO_OPTIONS = (
    ("controller", "--controller"), ("trajectory", "--trajectory"), ("traj_param", "--traj-param"),
    ("waypoints", "--waypoints"), ("pptraj", "--pptraj"), ("initial_euler_deg", "--initial-euler-deg"),
    ("initial_velocity", "--initial-velocity"),
    ("gains", "--gains"), ("preset", "--preset"), ("start", "--start"), ("stop", "--stop"),
    ("physics_rate", "--physics-rate"), ("outer_rate", "--outer-rate"), ("inner_rate", "--inner-rate"),
    ("max_time", "--max-time"), ("vehicle", "--vehicle"), ("motor_lag", "--motor-lag"), ("course_yaw", "--course-yaw"),
    ("vehicle_param", "--vehicle-param"), ("config_param", "--config-param"),
    ("mass_error", "--mass-error"), ("inertia_error", "--inertia-error"), ("kf_error", "--kf-error"),
    ("arm_error", "--arm-error"), ("disturbance", "--disturbance"), ("seed", "--seed"), ("wind", "--wind"),
    ("gust", "--gust"), ("turbulence", "--turbulence"), ("noise_pos", "--noise-pos"), ("noise_vel", "--noise-vel"),
    ("noise_att", "--noise-att"), ("noise_rate", "--noise-rate"), ("latency_ms", "--latency-ms"),
    ("position_latency_ms", "--position-latency-ms"), ("position_rate", "--position-rate"),
    ("turbulence_param", "--turbulence-param"),
)


def _add_cluster_args(p) -> None:
    g = p.add_mutually_exclusive_group()
    g.add_argument("--workers", type=_nonneg_int, default=None, metavar="N",
                   help="run on a dask LocalCluster of N worker processes on this machine")
    g.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT",
                   help="run on an existing dask.distributed cluster")
    p.add_argument("--chunk", type=_nonneg_int, default=256, metavar="RUNS", help="runs per dask task (default 256)")


def _backend(ns):
    from quadsim.studies.sweep import backend_of

    if ns.workers == 0 or ns.chunk == 0:
        raise _UsageError("--workers and --chunk: must be ≥ 1")
    return backend_of(scheduler=ns.scheduler, workers=ns.workers, chunk=ns.chunk)


def _names(text: str) -> list[str]:
    from quadsim.model.controllers import REGISTRY

    names = [n.strip() for n in text.split(",") if n.strip()]
    bad = [n for n in names if n not in REGISTRY]
    if bad or not names:
        raise argparse.ArgumentTypeError(f"unknown controller {bad[0] if bad else text!r}; choose from "
                                         f"{', '.join(REGISTRY)}")
    return names


def _nonneg_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer ≥ 0, got {text!r}") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"expected an integer ≥ 0, got {v}")
    return v


def _gust(text: str):
    parts = text.split(",")
    try:
        vals = [float(x) for x in parts]
    except ValueError:
        vals = []
    if len(vals) != 5:
        raise argparse.ArgumentTypeError(f"expected AX,AY,AZ,START,LENGTH (five numbers), got {text!r}")
    return vals


def _field_params(record_cls, pairs, option: str) -> dict:
    """The KEY=VALUE pairs of a --…-param option as field values of record_cls (its `spec`s),
    each checked for its shape; the record checks the ranges when it is built."""
    from quadsim.model.fields import declared, parse_value

    known = {f.name: f for f in declared(record_cls)}
    changes = {}
    for key, value in pairs:
        if key not in known:
            raise _UsageError(f"{option}: unknown field {key!r}; expected {', '.join(known)}")
        try:
            changes[key] = parse_value(known[key], value)
        except ValueError as exc:
            raise _UsageError(f"{option} {exc}") from None
    return changes


def _turbulence_params(turbulence, pairs):
    """turbulence with the --turbulence-param KEY=VALUE pairs applied."""
    import dataclasses

    return dataclasses.replace(turbulence, **_field_params(type(turbulence), pairs, "--turbulence-param"))


def _disturbance(ns, base):
    """The Disturbance of the options over `base` (the gains file's table, or calm)."""
    from quadsim.model.disturbance import Disturbance, Gust, Turbulence

    d = Disturbance.preset(ns.disturbance) if ns.disturbance else base
    changes = {}
    if ns.seed is not None:
        changes["seed"] = ns.seed
    if ns.wind is not None:
        changes["wind_mps"] = ns.wind
    if ns.gust is not None:
        changes["gust"] = Gust(amplitude_mps=tuple(ns.gust[:3]), start_s=ns.gust[3], length_s=ns.gust[4])
    if ns.turbulence is not None:
        changes["turbulence"] = Turbulence(ns.turbulence)
    if ns.turbulence_param:
        changes["turbulence"] = _turbulence_params(changes.get("turbulence") or d.turbulence or Turbulence(),
                                                   ns.turbulence_param)
    for attr, field in (("noise_pos", "noise_pos_m"), ("noise_vel", "noise_vel_mps"), ("noise_att", "noise_att_rad"),
                        ("noise_rate", "noise_rate_rps")):
        if getattr(ns, attr) is not None:
            changes[field] = getattr(ns, attr)
    if ns.latency_ms is not None:
        changes["latency_s"] = ns.latency_ms / 1000.0
    if ns.position_latency_ms is not None:
        changes["position_latency_s"] = ns.position_latency_ms / 1000.0
    if ns.position_rate is not None:
        changes["position_rate_hz"] = ns.position_rate
    return d.with_(**changes) if changes else d


def _build_parser() -> _Parser:
    from quadsim.model.controllers import REGISTRY
    from quadsim.model.trajectories import TRAJECTORIES
    from quadsim.studies.tune import METHODS, OBJECTIVES

    p = _Parser(prog="quadsim", description="Quadrotor trajectory-tracking simulator (PD, LQR, SE(3)).")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    run = sub.add_parser("run", help="simulate one flight and print its metrics")
    _add_scenario_args(run)
    run.add_argument("--json", action="store_true", help="print one JSON object")
    run.add_argument("--csv", metavar="FILE", help="write the 0.01 s samples to FILE")
    run.add_argument("--run-index", type=_nonneg_int, default=0, metavar="I",
                     help="the random stream (with --seed): run I of a Monte-Carlo or a sweep's seed column")

    ex = sub.add_parser("export", help="simulate one flight and write the report's figures, JSON and CSV")
    _add_scenario_args(ex)
    ex.add_argument("--out", metavar="DIR", default="exports", help="output folder (default: exports)")
    ex.add_argument("--dpi", type=float, default=120.0)

    g = sub.add_parser("gains", help="write a controller's gains as TOML")
    g.add_argument("--controller", choices=list(REGISTRY), default="pd")
    g.add_argument("--preset", default=None, help="the controller's preset (default: its first)")
    g.add_argument("-o", "--output", metavar="FILE", help="file to write (default: stdout)")

    mc = sub.add_parser("montecarlo", help="fly one scenario N times under random turbulence and noise")
    _add_scenario_args(mc)
    mc.add_argument("--runs", type=_nonneg_int, default=100, help="number of runs (default 100)")
    mc.add_argument("--threads", type=_nonneg_int, default=None, help="worker threads (default: all cores)")
    mc.add_argument("--json", action="store_true", help="print one JSON object")
    _add_cluster_args(mc)

    cmp_ = sub.add_parser("compare", help="fly one scenario with several controllers and compare them")
    _add_scenario_args(cmp_)
    cmp_.add_argument("--controllers", type=_names, default=None, metavar="A,B,…",
                      help=f"controllers to fly (default: all: {','.join(REGISTRY)}); each flies the gains "
                           "file's gains if it is for that controller, else its default preset")
    cmp_.add_argument("--json", action="store_true", help="print one JSON object")
    cmp_.add_argument("--out", metavar="DIR", default=None, help="write comparison.png and comparison.json here")
    cmp_.add_argument("--dpi", type=float, default=120.0)

    an = sub.add_parser("analyze", help="linear analysis at hover: loop margins, LQR gain and poles")
    _add_scenario_args(an)
    an.add_argument("--json", action="store_true", help="print one JSON object")
    an.add_argument("--mc", type=_nonneg_int, default=0, metavar="N",
                    help="also the margins under N random plant-parameter draws (mass, inertia, kF)")

    tu = sub.add_parser("tune", help="tune a controller's gains with CMA-ES for a nominal or robust objective")
    _add_scenario_args(tu)
    tu.add_argument("--objective", choices=list(OBJECTIVES), default="nominal",
                    help="nominal (one run, the scenario's world; no plant draws); robust-*: the mean / 95th "
                         "percentile over --runs Monte-Carlo runs in the scenario's world (calm too), run r on a "
                         "plant drawn around the vehicle (mass ±10 %%, inertia ±10 %%, kF ±5 %%, motor dynamics "
                         "±30 %%; the same streams and plants for every candidate, fixed by --tune-seed)")
    tu.add_argument("--constraints", default="default", metavar="default|none",
                    help="default: every loop's disk margin ≥ 0.35 and delay margin ≥ 2 × (its delay + 5 ms), "
                         "the sampled closed loop stable, ≤ 5 %% of samples with a rotor at a limit (graded "
                         "penalty); none: the flight cost alone")
    tu.add_argument("--no-link", action="store_true",
                    help="search roll and pitch (and x and y) gains apart even on a vehicle with Ixx = Iyy")
    tu.add_argument("--budget", type=_nonneg_int, default=2000, metavar="EVALS",
                    help="candidates to fly at most (default 2000)")
    tu.add_argument("--runs", type=_nonneg_int, default=16,
                    help="Monte-Carlo runs per candidate (robust objectives; default 16)")
    tu.add_argument("--warm-start", type=_nonneg_int, default=None, metavar="EVALS",
                    help="robust objectives: first a nominal tune of EVALS candidates (one flight each), the "
                         "robust search then starts from its best (default 1000; 0: none)")
    tu.add_argument("--tune-seed", type=_nonneg_int, default=0, metavar="S",
                    help="seed of the optimiser (default 0; --seed is the disturbance's)")
    tu.add_argument("--method", choices=list(METHODS), default="cma-es",
                    help="cma-es, or random search with the same budget (the baseline)")
    tu.add_argument("-o", "--output", metavar="FILE", default=None, help="write the best gains as a gains TOML file "
                    "(with the scenario's trajectory and disturbance tables) and FILE.scenario.json, the whole "
                    "scenario with them (start/stop, plant errors, rates too)")
    tu.add_argument("--json", action="store_true", help="print one JSON object")
    _add_cluster_args(tu)

    sw = sub.add_parser("sweep", help="fly a grid (or random samples) of gain values, locally or on dask")
    _add_scenario_args(sw)
    sw.add_argument("--vary", action="append", default=[], metavar="FIELD=LO:HI:N",
                    help="a gain entry as in the gains file, e.g. pd.kp_pos[0]=2:12:11 (N values; add :log for "
                         "a geometric range); repeatable: the sweep is the product grid")
    sw.add_argument("--random", type=_nonneg_int, default=None, metavar="N",
                    help="N random samples inside the --vary ranges instead of the grid")
    sw.add_argument("--sample-seed", type=_nonneg_int, default=0, help="seed of --random (default 0)")
    sw.add_argument("--seeds", type=_nonneg_int, default=1, metavar="N",
                    help="random streams per point (run indices 0 … N−1, default 1)")
    sw.add_argument("--out", metavar="FILE", required=True, help="results.parquet or results.csv: one row per run")
    sw.add_argument("--json", action="store_true", help="print one JSON object")
    _add_cluster_args(sw)

    t = sub.add_parser("table", help="reproduce the report's table (PD, LQR; both helices; both starts)")
    t.add_argument("--json", action="store_true")

    ve = sub.add_parser("vehicles", help="list the vehicle catalogue: every preset's parameters and source")
    ve.add_argument("--json", action="store_true", help="print one JSON object")

    w = sub.add_parser("warmup", help="compile and cache the simulation kernel's common variants",
                       description="Compile (or load from the disk cache) the kernel variants of PD, LQR and "
                                   "SE(3) with ideal motors, for one run and for a batch (a variant flies calm "
                                   "and disturbed worlds alike); --all: every variant (also motor dynamics and "
                                   "identified rotors, and the Mellinger: 10, ~15 s each to compile with its "
                                   "batch loop, once per machine).")
    w.add_argument("--all", action="store_true", help="every variant, not only the common ones")
    w.add_argument("--jobs", type=_nonneg_int, default=1, metavar="N",
                   help="build them in N processes side by side (default 1; one per core is the fastest)")
    w.add_argument("--part", default=None, help=argparse.SUPPRESS)  # i/n: one of --jobs' processes

    pp = sub.add_parser("pptraj", help="write a trajectory as crazyswarm2's piecewise-polynomial CSV "
                                       "(uploadTrajectory's file)")
    pp.add_argument("--trajectory", choices=[n for n in TRAJECTORIES if n != "pptraj"], default="figure8")
    pp.add_argument("--traj-param", type=_kv, action="append", default=[], metavar="KEY=VALUE",
                    help="trajectory parameter (repeatable), e.g. period_s=10")
    pp.add_argument("--waypoints", type=_waypoints, default=None, metavar='"X,Y,Z;X,Y,Z;…"',
                    help="minimum-snap waypoints [m] (implies --trajectory minsnap)")
    pp.add_argument("--piece-s", type=float, default=0.1, metavar="S",
                    help="piece length for trajectories that are not polynomial (default 0.1 s; minimum snap is "
                         "written exactly, one piece per segment)")
    pp.add_argument("--out", metavar="FILE", default=None, help="file to write (default: stdout)")

    cc = sub.add_parser("crosscheck", help="fly a scenario with the firmware's own compiled controller and with "
                                           "the kernel's port of it; print the largest position difference")
    _add_scenario_args(cc)
    cc.add_argument("--firmware", metavar="PATH", required=True,
                    help="a crazyflie-firmware checkout (work tree or git directory): its controllers are compiled "
                         "with gcc and cached")
    cc.add_argument("--json", action="store_true", help="print one JSON object")
    cc.set_defaults(controller="pid", vehicle="cf2x_L250", trajectory="circle", traj_param=[("duration_s", 10.0)])

    fw = sub.add_parser("firmware-params", help="write Mellinger or PID gains as Crazyflie firmware parameters "
                                                "(ctrlMel; pid_rate, pid_attitude, velCtlPid, posCtlPid)")
    fw.add_argument("--gains", metavar="FILE", required=True, help="a mellinger or pid gains file (TOML)")
    fw.add_argument("--format", choices=["crazyswarm2", "cflib"], default="crazyswarm2",
                    help="crazyswarm2: the firmware_params block of crazyflies.yaml (default); cflib: a Python "
                         "script setting each parameter")
    fw.add_argument("--vehicle", metavar="TYPE", default=None,
                    help="crazyswarm2 robot type to file the parameters under (default: all)")
    fw.add_argument("--out", metavar="FILE", default=None, help="file to write (default: stdout)")
    return p


def _scenario(ns):
    from quadsim import files
    from quadsim.model.config import SimConfig
    from quadsim.model.controllers import REGISTRY, default_gains
    from quadsim.model.scenario import Scenario
    from quadsim.model.vehicle import Vehicle

    if ns.scenario:
        given = [opt for attr, opt in _SCENARIO_OPTIONS if getattr(ns, attr) not in (None, False, [])]
        if given:
            raise _UsageError(f"--scenario: cannot be combined with {', '.join(given)} "
                              "(the file defines the whole scenario)")
        return files.load_scenario(ns.scenario)
    base_disturbance = base_traj = None
    if ns.gains:
        gains, base_disturbance, base_traj = files.load_gains_file(ns.gains, controller=ns.controller)
    else:
        spec = REGISTRY.entry(ns.controller or "pd")
        preset = ns.preset
        if preset is None:
            preset = spec.own_preset(ns.vehicle)  # the firmware's gains for that vehicle, if any
        gains = default_gains(spec.name, preset)
    cfg_fields: dict[str, float] = {}
    rates = REGISTRY.entry(gains.name).rates_hz
    if rates is not None and ns.physics_rate is None:  # the controller's own rates unless rates are given
        cfg_fields.update(outer_rate_hz=rates[0], inner_rate_hz=rates[1])
    cfg_fields.update(_field_params(SimConfig, ns.config_param, "--config-param"))
    if ns.physics_rate is not None:  # the loop rates follow the physics rate unless given
        cfg_fields.update(physics_rate_hz=ns.physics_rate, outer_rate_hz=ns.physics_rate,
                          inner_rate_hz=ns.physics_rate)
    for key, val in (("outer_rate_hz", ns.outer_rate), ("inner_rate_hz", ns.inner_rate), ("max_time_s", ns.max_time)):
        if val is not None:
            cfg_fields[key] = val
    cfg = SimConfig(**cfg_fields)
    veh_fields = _field_params(Vehicle, ns.vehicle_param, "--vehicle-param")
    if ns.motor_lag is not None:
        veh_fields["motor_lag_per_s"] = ns.motor_lag
    if ns.course_yaw:
        veh_fields["yaw_through_rotors"] = False
    if ns.vehicle is not None:
        import dataclasses

        vehicle = dataclasses.replace(Vehicle.preset(ns.vehicle), **veh_fields)
    else:
        vehicle = Vehicle(**veh_fields)
    errors = {"mass_pct": ns.mass_error, "inertia_pct": ns.inertia_error, "k_f_pct": ns.kf_error,
              "arm_pct": ns.arm_error}
    model = None
    if any(e is not None for e in errors.values()):  # the model is the nominal vehicle, the plant differs
        model, vehicle = vehicle, vehicle.with_errors(**{k: e or 0.0 for k, e in errors.items()})
    traj = _trajectory(ns, base_traj)
    from quadsim.model.disturbance import Disturbance

    dist = _disturbance(ns, base_disturbance or Disturbance())
    return Scenario(trajectory=traj, gains=gains, vehicle=vehicle, config=cfg,
                    start_m=ns.start, stop_m=ns.stop, controller_vehicle=model, disturbance=dist,
                    initial_euler_rad=ns.initial_euler_deg, initial_velocity_mps=ns.initial_velocity)


def _trajectory(ns, base):
    """The trajectory of --trajectory, --waypoints and --traj-param, over the gains file's
    [trajectory] (`base`, used when --trajectory is not given)."""
    from quadsim.model.fields import fields_dict
    from quadsim.model.trajectories import make_trajectory

    name = ns.trajectory
    if getattr(ns, "pptraj", None) is not None:
        from quadsim.files.pptraj import load_pptraj

        if name not in (None, "pptraj") or ns.waypoints is not None or ns.traj_param:
            raise _UsageError("--pptraj: the file is the whole trajectory (no --trajectory, --waypoints, --traj-param)")
        return load_pptraj(ns.pptraj)
    if ns.waypoints is not None:
        if name not in (None, "minsnap"):
            raise _UsageError(f"--waypoints: only for --trajectory minsnap, not {name}")
        name = "minsnap"
    params = {}
    if base is not None and name in (None, base.name):
        name = base.name
        params = fields_dict(base)
    params.update(dict(ns.traj_param))
    if ns.waypoints is not None:
        params["waypoints"] = ns.waypoints
    return make_trajectory(name or "diamond", **params)


def _cmd_run(ns) -> int:
    from quadsim import files
    from quadsim.simulation.simulate import simulate

    result = simulate(_scenario(ns), run_index=ns.run_index)
    if ns.csv:
        files.write_csv(result, ns.csv)
    s = result.summary()
    if ns.json:
        print(files.dumps_json(s))
    else:
        m = result.metrics
        print(f"{s['controller']} on {s['trajectory']}: {result.reason}")
        print(f"  MSE {m.mse_m2:.5f} m² (x {m.mse_axis_m2[0]:.5f}, y {m.mse_axis_m2[1]:.5f}, "
              f"z {m.mse_axis_m2[2]:.5f}), RMSE {m.rmse_m:.4f} m, max error {m.max_error_m:.4f} m")
        print(f"  iterations {m.iterations}, flight time {m.flight_time_s:.2f} s, "
              f"rotor at a limit {100 * m.rotor_limit_fraction:.1f} % of samples")
        st = s.get("step")
        if st is not None:
            print(f"  step {st['axis']} {st['size']:g}: rise {st['rise_time_s']:.3f} s, overshoot "
                  f"{st['overshoot_pct']:.1f} %, settling (2 %) {st['settling_time_s']:.3f} s, "
                  f"steady-state error {st['steady_state_error']:.2e}")
    return 0


def _cmd_montecarlo(ns) -> int:
    from quadsim import files
    from quadsim.studies.montecarlo import montecarlo

    if ns.threads is not None and ns.threads < 1:
        raise ValueError(f"threads: must be ≥ 1, got {ns.threads}")
    from quadsim.studies.sweep import LocalBackend

    sc = _scenario(ns)
    backend = _backend(ns)
    try:
        mc = montecarlo(sc, runs=ns.runs, threads=ns.threads,
                        backend=None if isinstance(backend, LocalBackend) else backend)
    finally:
        backend.close()
    s = mc.summary()
    if ns.json:
        print(files.dumps_json(s))
    else:
        print(f"{s['runs']} runs, seed {s['seed']}: MSE mean {s['mse_m2_mean']:.5f}, median {s['mse_m2_median']:.5f}, "
              f"p95 {s['mse_m2_p95']:.5f}, max {s['mse_m2_max']:.5f} m²")
        print(f"  reached goal {100 * s['success_rate']:.1f} %, diverged {s['n_diverged']}, timeout {s['n_timeout']}, "
              f"largest error {s['max_error_m']:.3f} m, {s['wall_s']:.2f} s")
    return 0


def _cmd_export(ns) -> int:
    from pathlib import Path

    from quadsim import files
    from quadsim.files.figures import save_report_figures
    from quadsim.simulation.simulate import simulate

    result = simulate(_scenario(ns))
    out = Path(ns.out)
    paths = save_report_figures(result, out, dpi=ns.dpi)
    (out / "run.json").write_text(files.dumps_json(result.summary(), indent=1) + "\n", encoding="utf-8")
    paths += [out / "run.json", files.write_csv(result, out / "run.csv")]
    print(f"{result.reason}; MSE {result.metrics.mse_m2:.5f} m²")
    for p in paths:
        print(f"  wrote {p}")
    return 0


def _cmd_compare(ns) -> int:
    from pathlib import Path

    from quadsim import files
    from quadsim.studies.compare import compare

    if ns.controller is not None:
        raise _UsageError("--controller: compare flies --controllers (a list); give the gains with --gains")
    c = compare(_scenario(ns), controllers=ns.controllers)
    doc = c.to_dict()
    if ns.out:
        from quadsim.files.figures import figure_comparison

        out = Path(ns.out)
        try:
            out.mkdir(parents=True, exist_ok=True)
            figure_comparison(c).savefig(out / "comparison.png", dpi=ns.dpi, format="png")
            (out / "comparison.json").write_text(files.dumps_json(doc, indent=1) + "\n", encoding="utf-8")
        except OSError as exc:
            raise ValueError(f"out: cannot write into {ns.out}: {exc.strerror or exc}") from None
        doc["files"] = [str(out / "comparison.png"), str(out / "comparison.json")]
    if ns.json:
        print(files.dumps_json(doc))
    else:
        print(c.markdown())
        for f in doc.get("files", []):
            print(f"  wrote {f}")
    return 0


def _cmd_analyze(ns) -> int:
    from quadsim import files
    from quadsim.analysis import analyze, margins_under_errors

    sc = _scenario(ns)
    a = analyze(sc)
    doc = a.to_dict()
    em = margins_under_errors(sc, n=ns.mc) if ns.mc else None
    if em is not None:
        doc["under_errors"] = em.to_dict()
    if ns.json:
        print(files.dumps_json(doc))
    else:
        print(a.format_table())
        if em is not None:
            print(em.format_table())
    return 0


def _cmd_tune(ns) -> int:
    from quadsim import files
    from quadsim.studies.tune import Constraints, tune

    if ns.constraints not in ("default", "none"):
        raise _UsageError(f"--constraints: expected default or none, got {ns.constraints!r}")
    if ns.warm_start == 1:
        raise _UsageError("--warm-start: expected 0 or at least 2 candidates, got 1")
    sc = _scenario(ns)
    bar = None
    if sys.stderr.isatty() and not ns.json and available("tqdm"):  # a progress bar when tqdm is there
        from tqdm import tqdm

        bar = tqdm(total=ns.budget, unit="eval", file=sys.stderr)

    def progress(r) -> None:
        if bar is not None:
            bar.update(r.evaluations - bar.n)
            bar.set_postfix_str(f"best {r.best_cost:.3e} m²")

    interrupted: list[bool] = []

    def stop() -> bool:
        return bool(interrupted)

    import signal

    backend = _backend(ns)
    old = signal.signal(signal.SIGINT, lambda *_: interrupted.append(True))  # Ctrl-C: stop, keep the best so far
    try:
        res = tune(sc, objective=ns.objective, budget=ns.budget, runs=ns.runs, seed=ns.tune_seed, method=ns.method,
                   on_generation=progress, should_stop=stop, backend=backend,
                   constraints=Constraints() if ns.constraints == "default" else None, link=not ns.no_link,
                   warm_start=ns.warm_start)
    finally:
        signal.signal(signal.SIGINT, old)
        backend.close()
        if bar is not None:
            bar.close()
    doc = res.summary()
    if ns.output:
        from pathlib import Path

        files.save_gains(res.best_gains, ns.output, trajectory=sc.trajectory, disturbance=sc.disturbance)
        whole = Path(ns.output).with_suffix(".scenario.json")
        files.save_scenario(whole, sc.with_(gains=res.best_gains))
        doc["output"], doc["scenario_file"] = ns.output, str(whole)
    if ns.json:
        print(files.dumps_json(doc))
    else:
        how = " (stopped early)" if res.stopped else ""
        print(f"{res.method} {res.objective}: best {res.best_cost:.4e} m² (start {res.start_cost:.4e}), "
              f"{res.evaluations} evaluations, {res.runs_flown} runs in {res.wall_s:.1f} s{how}")
        print(f"  {res.message}")
        if ns.output:
            how = ("`quadsim run --scenario FILE` reproduces it" if res.objective == "nominal" else
                   f"`quadsim montecarlo --runs {res.runs} --scenario FILE` flies it on the nominal plant; the "
                   "tuning's drawn plants: quadsim.studies.tune.robust_scenarios")
            print(f"  wrote {ns.output} (gains, trajectory, world) and {doc['scenario_file']} (the whole scenario: "
                  f"{how}, whatever other options were given)")
    return 130 if res.stopped else 0


def _cmd_sweep(ns) -> int:
    import signal

    from quadsim import files
    from quadsim.studies.sweep import parse_vary, sweep

    if not ns.vary:
        raise _UsageError("--vary: give at least one FIELD=LO:HI:N")
    if ns.seeds == 0:
        raise _UsageError("--seeds: must be ≥ 1")
    if not ns.out.endswith((".parquet", ".csv")):
        raise _UsageError(f"--out: expected a .parquet or .csv file name, got {ns.out!r}")
    if ns.out.endswith(".parquet"):
        require("pyarrow", "sweep", "--out FILE.parquet")
    vary = [parse_vary(t) for t in ns.vary]
    sc = _scenario(ns)
    bar = None
    if sys.stderr.isatty() and not ns.json and available("tqdm"):  # a progress bar when tqdm is there
        from tqdm import tqdm

        bar = tqdm(unit="run", file=sys.stderr)

    def progress(done, total) -> None:
        if bar is not None:
            bar.total = total
            bar.update(done - bar.n)

    interrupted: list[bool] = []
    backend = _backend(ns)
    old = signal.signal(signal.SIGINT, lambda *_: interrupted.append(True))  # Ctrl-C: cancel, keep the runs done
    try:
        res = sweep(sc, vary, seeds=ns.seeds, random=ns.random, sample_seed=ns.sample_seed, backend=backend,
                    on_progress=progress, should_stop=lambda: bool(interrupted))
    finally:
        signal.signal(signal.SIGINT, old)
        backend.close()
        if bar is not None:
            bar.close()
    res.write(ns.out)
    doc = res.summary()
    doc["out"] = ns.out
    if ns.json:
        print(files.dumps_json(doc))
    else:
        how = " (stopped early)" if res.stopped else ""
        print(f"{res.runs} runs in {res.wall_s:.2f} s ({doc['runs_per_s'] or 0:.0f} runs/s){how}; wrote {ns.out}")
        if doc["best"] is not None:
            b = doc["best"]
            swept = ", ".join(f"{k} = {b[k]:g}" for k in b if "[" in k)
            print(f"  best: {swept}, seed {b['seed']}: MSE {b['mse_m2']:.4e} m² ({b['status']})")
    return 130 if res.stopped else 0


def _cmd_gains(ns) -> int:
    from quadsim import files
    from quadsim.model.controllers import default_gains

    gains = default_gains(ns.controller, ns.preset)
    if ns.output:
        files.save_gains(gains, ns.output)
    else:
        sys.stdout.write(files.gains_to_toml(gains))
    return 0


def _cmd_firmware_params(ns) -> int:
    from pathlib import Path

    from quadsim.files import load_gains
    from quadsim.files.firmware import cflib_script, crazyswarm2_yaml, firmware_params

    gains = load_gains(ns.gains)
    if gains.name not in ("mellinger", "pid"):
        raise ValueError(f"gains: the firmware parameters are for a mellinger or pid gains file, got {gains.name}")
    params = firmware_params(gains, ns.vehicle)
    text = crazyswarm2_yaml(params) if ns.format == "crazyswarm2" else cflib_script(params)
    if ns.out:
        try:
            Path(ns.out).write_text(text, encoding="utf-8")
        except OSError as exc:
            raise ValueError(f"out: cannot write {ns.out}: {exc.strerror or exc}") from None
    else:
        sys.stdout.write(text)
    return 0


def _cmd_pptraj(ns) -> int:
    from pathlib import Path

    from quadsim.files.pptraj import pptraj_csv
    from quadsim.model.pptraj import CRAZYFLIE_PIECES

    text = pptraj_csv(_trajectory(ns, None), piece_s=ns.piece_s)
    n = len(text.splitlines()) - 1
    if ns.out:
        try:
            Path(ns.out).write_text(text, encoding="utf-8")
        except OSError as exc:
            raise ValueError(f"out: cannot write {ns.out}: {exc.strerror or exc}") from None
        print(f"wrote {ns.out}: {n} pieces" + (f" (more than the {CRAZYFLIE_PIECES} a Crazyflie's 4 KB trajectory "
                                               "memory holds: raise --piece-s to upload it)" if n > CRAZYFLIE_PIECES
                                               else ""))
    else:
        sys.stdout.write(text)
    return 0


def _cmd_crosscheck(ns) -> int:
    import json

    from quadsim.firmware import crosscheck

    sc = _scenario(ns)
    c = crosscheck(sc, ns.firmware)
    out = {"controller": sc.gains.name, "vehicle": ns.vehicle, "trajectory": sc.trajectory.name,
           "firmware_commit": c.commit, "platform": c.platform, "flight_time_s": float(c.t_s[-1]),
           "max_position_difference_m": c.max_diff_m, "at_s": c.at_s}
    if ns.json:
        print(json.dumps(out))
    else:
        print(f"{sc.gains.name} on {ns.vehicle}, {sc.trajectory.name} ({out['flight_time_s']:.2f} s): the firmware "
              f"{c.commit[:12]} ({c.platform}) and the kernel's port differ by at most {c.max_diff_m:.3g} m "
              f"(at t = {c.at_s:.2f} s)")
    return 0


def _cmd_table(ns) -> int:
    from quadsim.studies.report import reproduce_table, table_markdown

    rows = reproduce_table()
    print(json.dumps(rows, indent=1) if ns.json else table_markdown(rows))
    return 0


def _cmd_vehicles(ns) -> int:
    from quadsim.model.vehicles import vehicle_table

    rows = vehicle_table()
    if ns.json:
        print(json.dumps({"vehicles": rows}, indent=1))
        return 0
    print("| name | layout | mass [g] | hover rotor speed [rpm] | rotor thrust [N] | motor time constant at hover "
          "| source |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        p = r["parameters"]
        quarter = p["mass_kg"] * p["gravity_mps2"] / 4.0
        if p["rotor_model"] == "identified":
            up, down = r["rotor_rate_at_hover_per_s"]
            motors = f"{1000 / up:.0f} ms up, {1000 / down:.0f} ms down"
        else:
            motors = "ideal" if p["motor_lag_per_s"] is None else f"lag {p['motor_lag_per_s']:g} 1/s"
        print(f"| {r['name']} | {r['layout']} | {1000 * p['mass_kg']:.1f} | {r['hover_rotor_speed_rpm']:.0f} | "
              f"{p['thrust_min_frac'] * quarter:.3g}-{p['thrust_max_frac'] * quarter:.3g} | {motors} | {r['source']} |")
    return 0


def _cmd_warmup(ns) -> int:
    import time

    from quadsim.simulation.warmup import _todo, warm_up

    t0 = time.perf_counter()
    if ns.jobs < 1:
        raise _UsageError(f"--jobs: expected at least 1, got {ns.jobs}")
    if ns.jobs > 1:  # n processes, each its share; numba's cache keeps each variant in its own entry
        import subprocess

        args = [sys.executable, "-m", "quadsim", "warmup", *(["--all"] if ns.all else [])]
        procs = [subprocess.Popen([*args, "--part", f"{i}/{ns.jobs}"], stdout=subprocess.PIPE, text=True)
                 for i in range(ns.jobs)]
        for p in procs:
            p.communicate()  # drain its line (its own count); the total is the whole list below
        failed = [i for i, p in enumerate(procs) if p.returncode != 0]
        if failed:
            print(f"quadsim warmup: part {failed[0]}/{ns.jobs} failed (exit {procs[failed[0]].returncode})",
                  file=sys.stderr)
            return 1
        n = len(_todo(ns.all, (0, 1)))  # the parts share these out, each once
        print(f"kernel ready in {time.perf_counter() - t0:.2f} s ({n} variants compiled or loaded in {ns.jobs} "
              "processes)")
        return 0
    part = (0, 1)
    if ns.part is not None:
        try:
            i, n = (int(x) for x in ns.part.split("/"))
        except ValueError:
            raise _UsageError(f"--part: expected i/n, got {ns.part!r}") from None
        part = (i, n)
    try:
        built = warm_up(every_variant=ns.all, part=part)
    except ValueError as exc:
        raise _UsageError(f"--{exc}") from None
    names = ", ".join(built)
    print(f"kernel ready in {time.perf_counter() - t0:.2f} s ({len(built)} variants compiled or loaded: {names})")
    return 0


def main(argv: list[str] | None = None) -> int:
    """The `quadsim` command (`quadsim --help`): parse, run one subcommand, print.

    Parameters
    ----------
    argv : list of str, optional
        The arguments (default: the process's).

    Returns
    -------
    int
        The exit status: 0 on success, 2 for bad input (one line on stderr naming the field),
        130 after Ctrl-C.

    Examples
    --------
    >>> main(["gains", "--controller", "pd"])  # doctest: +ELLIPSIS
    # quadsim gains file: ...
    controller = "pd"
    <BLANKLINE>
    [pd]
    kp_pos = [6.19, 9.0, 18.5]  # x, y, z [1/s²]
    ...
    0
    """
    limit_blas_threads()
    parser = _build_parser()
    try:
        ns = parser.parse_args(argv)
        if ns.command == "firmware-params":
            return _cmd_firmware_params(ns)
        commands = {"run": _cmd_run, "export": _cmd_export, "montecarlo": _cmd_montecarlo, "gains": _cmd_gains,
                    "table": _cmd_table, "warmup": _cmd_warmup, "compare": _cmd_compare, "analyze": _cmd_analyze,
                    "tune": _cmd_tune, "sweep": _cmd_sweep, "vehicles": _cmd_vehicles, "crosscheck": _cmd_crosscheck,
                    "pptraj": _cmd_pptraj}
        return commands[ns.command](ns)
    except (_UsageError, MissingExtra) as exc:
        print(f"quadsim: error: {exc}", file=sys.stderr)
        return 2
    except ValueError as exc:
        print(f"quadsim: error: {str(exc).splitlines()[0]}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
