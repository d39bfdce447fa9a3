"""`quadsim` command line: run a scenario, write gains files, reproduce the report's table.

Bad input exits with code 2 and one line naming the field (no traceback).
"""

from __future__ import annotations

import argparse
import json
import sys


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
    if "=" not in text:
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    k, val = text.split("=", 1)
    try:
        return k.strip(), float(val)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{k.strip()}: expected a number, got {val!r}") from None


def _add_scenario_args(run) -> None:
    from quadsim.controllers import CONTROLLERS
    from quadsim.trajectories import TRAJECTORIES

    run.add_argument("--scenario", metavar="FILE",
                     help="fly the scenario of a JSON file (a scenario file, `run --json` output, run.json or the "
                          "app's summary.json); the options below then may not be given")
    run.add_argument("--controller", choices=list(CONTROLLERS), default=None,
                     help="controller (default: the gains file's, else pd)")
    run.add_argument("--trajectory", choices=list(TRAJECTORIES), default=None, help="default: diamond")
    run.add_argument("--traj-param", type=_kv, action="append", default=[], metavar="KEY=VALUE",
                     help="trajectory parameter, e.g. radius_m=1.5 (repeatable)")
    run.add_argument("--gains", metavar="FILE", help="gains TOML (see `quadsim gains`)")
    run.add_argument("--preset", choices=["report", "tuned"], default=None,
                     help="gains preset when no --gains file is given (default: report)")
    run.add_argument("--start", type=_point, metavar="X,Y,Z", help="start point [m] (default: trajectory start)")
    run.add_argument("--stop", type=_point, metavar="X,Y,Z", help="goal point [m] (default: trajectory end)")
    run.add_argument("--physics-rate", type=float, default=None, metavar="HZ", help="RK4 rate (default: 1000)")
    run.add_argument("--outer-rate", type=float, default=None, metavar="HZ",
                     help="position-loop rate (default: physics rate)")
    run.add_argument("--inner-rate", type=float, default=None, metavar="HZ",
                     help="attitude-loop rate (default: physics rate)")
    run.add_argument("--max-time", type=float, default=None, metavar="S", help="timeout [s] (default: 30)")
    run.add_argument("--motor-lag", type=float, default=None, metavar="K",
                     help="first-order motor lag gain k [1/s] (default: ideal motors)")
    run.add_argument("--course-yaw", action="store_true",
                     help="pass the yaw moment through unclamped, as the course simulator did")
    from quadsim.disturbance import PRESETS, W20_KT

    d = run.add_argument_group("disturbances (default: calm; options override the preset and the gains file's "
                               "[disturbance] table)")
    d.add_argument("--disturbance", choices=list(PRESETS), default=None, metavar="PRESET",
                   help=f"a named world: {', '.join(PRESETS)}")
    d.add_argument("--seed", type=_nonneg_int, default=None, help="seed of the random streams (default 0)")
    d.add_argument("--wind", type=_point, metavar="X,Y,Z", help="constant wind in W [m/s]")
    d.add_argument("--gust", type=_gust, metavar="AX,AY,AZ,START,LENGTH",
                   help="a 1−cos gust: amplitude [m/s], start [s], length [s]")
    d.add_argument("--turbulence", choices=list(W20_KT), default=None, help="Dryden turbulence (MIL-F-8785C)")
    for opt, unit, what in (("--noise-pos", "M", "position"), ("--noise-vel", "M/S", "velocity"),
                            ("--noise-att", "RAD", "attitude (each Z-X-Y angle)"),
                            ("--noise-rate", "RAD/S", "body rates")):
        d.add_argument(opt, type=float, default=None, metavar=unit, help=f"σ of the noise on the measured {what}")
    d.add_argument("--latency-ms", type=float, default=None, metavar="MS", help="measurement latency [ms]")
    for opt, what in (("--mass-error", "mass"), ("--inertia-error", "inertia (all three axes)"),
                      ("--kf-error", "rotor thrust coefficient kF (kM with it)"), ("--arm-error", "arm length")):
        run.add_argument(opt, type=float, default=None, metavar="PCT",
                         help=f"the plant's {what} is (1 + PCT/100) × the model's (the controller's)")


# options that define a scenario, which a --scenario file defines already (attribute, option)
_SCENARIO_OPTIONS = (
    ("controller", "--controller"), ("trajectory", "--trajectory"), ("traj_param", "--traj-param"),
    ("gains", "--gains"), ("preset", "--preset"), ("start", "--start"), ("stop", "--stop"),
    ("physics_rate", "--physics-rate"), ("outer_rate", "--outer-rate"), ("inner_rate", "--inner-rate"),
    ("max_time", "--max-time"), ("motor_lag", "--motor-lag"), ("course_yaw", "--course-yaw"),
    ("mass_error", "--mass-error"), ("inertia_error", "--inertia-error"), ("kf_error", "--kf-error"),
    ("arm_error", "--arm-error"), ("disturbance", "--disturbance"), ("seed", "--seed"), ("wind", "--wind"),
    ("gust", "--gust"), ("turbulence", "--turbulence"), ("noise_pos", "--noise-pos"), ("noise_vel", "--noise-vel"),
    ("noise_att", "--noise-att"), ("noise_rate", "--noise-rate"), ("latency_ms", "--latency-ms"),
)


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


def _disturbance(ns, base):
    """The Disturbance of the options over `base` (the gains file's table, or calm)."""
    from quadsim.disturbance import Disturbance, Gust, Turbulence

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
    for attr, field in (("noise_pos", "noise_pos_m"), ("noise_vel", "noise_vel_mps"), ("noise_att", "noise_att_rad"),
                        ("noise_rate", "noise_rate_rps")):
        if getattr(ns, attr) is not None:
            changes[field] = getattr(ns, attr)
    if ns.latency_ms is not None:
        changes["latency_s"] = ns.latency_ms / 1000.0
    return d.with_(**changes) if changes else d


def _build_parser() -> _Parser:
    from quadsim.controllers import CONTROLLERS

    p = _Parser(prog="quadsim", description="Quadrotor trajectory-tracking simulator (PD, LQR).")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    run = sub.add_parser("run", help="simulate one flight and print its metrics")
    _add_scenario_args(run)
    run.add_argument("--json", action="store_true", help="print one JSON object")
    run.add_argument("--csv", metavar="FILE", help="write the 0.01 s samples to FILE")

    ex = sub.add_parser("export", help="simulate one flight and write the report's figures, JSON and CSV")
    _add_scenario_args(ex)
    ex.add_argument("--out", metavar="DIR", default="exports", help="output folder (default: exports)")
    ex.add_argument("--dpi", type=float, default=120.0)

    g = sub.add_parser("gains", help="write a controller's gains as TOML")
    g.add_argument("--controller", choices=list(CONTROLLERS), default="pd")
    g.add_argument("--preset", choices=["report", "tuned"], default="report")
    g.add_argument("-o", "--output", metavar="FILE", help="file to write (default: stdout)")

    mc = sub.add_parser("montecarlo", help="fly one scenario N times under random turbulence and noise")
    _add_scenario_args(mc)
    mc.add_argument("--runs", type=_nonneg_int, default=100, help="number of runs (default 100)")
    mc.add_argument("--threads", type=_nonneg_int, default=None, help="worker threads (default: all cores)")
    mc.add_argument("--json", action="store_true", help="print one JSON object")

    t = sub.add_parser("table", help="reproduce the report's table (PD, LQR; both helices; both starts)")
    t.add_argument("--json", action="store_true")

    sub.add_parser("warmup", help="compile and cache the simulation kernel")
    return p


def _scenario(ns):
    from quadsim import io
    from quadsim.controllers import default_gains
    from quadsim.params import SimConfig, Vehicle
    from quadsim.simulate import Scenario
    from quadsim.trajectories import make_trajectory

    if ns.scenario:
        given = [opt for attr, opt in _SCENARIO_OPTIONS if getattr(ns, attr) not in (None, False, [])]
        if given:
            raise _UsageError(f"--scenario: cannot be combined with {', '.join(given)} "
                              "(the file defines the whole scenario)")
        return io.load_scenario(ns.scenario)
    base_disturbance = None
    if ns.gains:
        gains, base_disturbance = io.load_gains_file(ns.gains, controller=ns.controller)
    else:
        gains = default_gains(ns.controller or "pd", ns.preset or "report")
    rate = 1000.0 if ns.physics_rate is None else ns.physics_rate
    cfg = SimConfig(physics_rate_hz=rate, outer_rate_hz=ns.outer_rate or rate,
                    inner_rate_hz=ns.inner_rate or rate, max_time_s=30.0 if ns.max_time is None else ns.max_time)
    vehicle = Vehicle(motor_lag_per_s=ns.motor_lag, yaw_through_rotors=not ns.course_yaw)
    errors = {"mass_pct": ns.mass_error, "inertia_pct": ns.inertia_error, "k_f_pct": ns.kf_error,
              "arm_pct": ns.arm_error}
    model = None
    if any(e is not None for e in errors.values()):  # the model is the nominal vehicle, the plant differs
        model, vehicle = vehicle, vehicle.with_errors(**{k: e or 0.0 for k, e in errors.items()})
    traj = make_trajectory(ns.trajectory or "diamond", **dict(ns.traj_param))
    from quadsim.disturbance import Disturbance

    dist = _disturbance(ns, base_disturbance or Disturbance())
    return Scenario(trajectory=traj, controller=gains, vehicle=vehicle, config=cfg,
                    start_m=ns.start, stop_m=ns.stop, model=model, disturbance=dist)


def _cmd_run(ns) -> int:
    from quadsim import io
    from quadsim.simulate import simulate

    result = simulate(_scenario(ns))
    if ns.csv:
        io.write_csv(result, ns.csv)
    s = result.summary()
    if ns.json:
        print(io.dumps_json(s))
    else:
        m = result.metrics
        print(f"{s['controller']} on {s['trajectory']}: {result.reason}")
        print(f"  MSE {m.mse_m2:.5f} m² (x {m.mse_axis_m2[0]:.5f}, y {m.mse_axis_m2[1]:.5f}, "
              f"z {m.mse_axis_m2[2]:.5f}), RMSE {m.rmse_m:.4f} m, max error {m.max_error_m:.4f} m")
        print(f"  iterations {m.iterations}, flight time {m.flight_time_s:.2f} s, "
              f"rotor at a limit {100 * m.rotor_limit_fraction:.1f} % of samples")
    return 0


def _cmd_montecarlo(ns) -> int:
    from quadsim import io
    from quadsim.montecarlo import montecarlo

    if ns.threads is not None and ns.threads < 1:
        raise ValueError(f"threads: must be ≥ 1, got {ns.threads}")
    mc = montecarlo(_scenario(ns), runs=ns.runs, threads=ns.threads)
    s = mc.summary()
    if ns.json:
        print(io.dumps_json(s))
    else:
        print(f"{s['runs']} runs, seed {s['seed']}: MSE mean {s['mse_m2_mean']:.5f}, median {s['mse_m2_median']:.5f}, "
              f"p95 {s['mse_m2_p95']:.5f}, max {s['mse_m2_max']:.5f} m²")
        print(f"  reached goal {100 * s['success_rate']:.1f} %, diverged {s['n_diverged']}, timeout {s['n_timeout']}, "
              f"largest error {s['max_error_m']:.3f} m, {s['wall_s']:.2f} s")
    return 0


def _cmd_export(ns) -> int:
    from pathlib import Path

    from quadsim import io
    from quadsim.figures import save_report_figures
    from quadsim.simulate import simulate

    result = simulate(_scenario(ns))
    out = Path(ns.out)
    paths = save_report_figures(result, out, dpi=ns.dpi)
    (out / "run.json").write_text(io.dumps_json(result.summary(), indent=1) + "\n", encoding="utf-8")
    paths += [out / "run.json", io.write_csv(result, out / "run.csv")]
    print(f"{result.reason}; MSE {result.metrics.mse_m2:.5f} m²")
    for p in paths:
        print(f"  wrote {p}")
    return 0


def _cmd_gains(ns) -> int:
    from quadsim import io
    from quadsim.controllers import default_gains

    text = io.gains_to_toml(default_gains(ns.controller, ns.preset))
    if ns.output:
        try:
            with open(ns.output, "w", encoding="utf-8") as fh:
                fh.write(text)
        except OSError as exc:
            raise ValueError(f"output: cannot write {ns.output}: {exc.strerror or exc}") from None
    else:
        sys.stdout.write(text)
    return 0


def _cmd_table(ns) -> int:
    from quadsim.report import reproduce_table, table_markdown

    rows = reproduce_table()
    print(json.dumps(rows, indent=1) if ns.json else table_markdown(rows))
    return 0


def _cmd_warmup(ns) -> int:
    import time

    from quadsim.warmup import warm_up

    t0 = time.perf_counter()
    warm_up()
    print(f"kernel ready in {time.perf_counter() - t0:.2f} s")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = _build_parser()
    try:
        ns = parser.parse_args(argv)
        commands = {"run": _cmd_run, "export": _cmd_export, "montecarlo": _cmd_montecarlo, "gains": _cmd_gains,
                    "table": _cmd_table, "warmup": _cmd_warmup}
        return commands[ns.command](ns)
    except _UsageError as exc:
        print(f"quadsim: error: {exc}", file=sys.stderr)
        return 2
    except ValueError as exc:
        print(f"quadsim: error: {str(exc).splitlines()[0]}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
