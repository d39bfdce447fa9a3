"""`quadsim` CLI and the gains TOML files, through a real subprocess where the contract is output."""

import csv
import json
import subprocess
import sys

import numpy as np
import pytest

import quadsim as q
from quadsim import files
from quadsim.cli import main
from quadsim.model.trajectories import TRAJECTORIES


def cli(*args, timeout=300):
    return subprocess.run([sys.executable, "-m", "quadsim", *args], capture_output=True, text=True, timeout=timeout)


def test_run_json_reproduces_the_report_diamond(tmp_path):
    out = tmp_path / "run.csv"
    p = cli("run", "--controller", "pd", "--trajectory", "diamond", "--start", "0,0,0", "--stop", "1,0,0",
            "--json", "--csv", str(out))
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout)
    assert d["iterations"] == 180 and d["status"] == "reached_goal"
    assert d["mse_m2"] == pytest.approx(0.0126, rel=0.03)
    assert d["flight_time_s"] == pytest.approx(9.0)
    assert (d["controller"], d["trajectory"]) == ("pd", "diamond")
    rows = list(csv.reader(out.open()))
    assert rows[0][:7] == ["t", "x", "y", "z", "x_des", "y_des", "z_des"]
    data = np.array(rows[1:], dtype=float)
    assert data.shape[0] == 900
    mse = np.mean(np.sum((data[:, 1:4] - data[:, 4:7]) ** 2, axis=1))
    assert mse == pytest.approx(d["mse_m2"], rel=1e-12)


def test_gains_file_round_trip_and_use(tmp_path, capsys):
    for ctrl, preset in (("pd", "report"), ("lqr", "report"), ("lqr", "tuned")):
        g = q.default_gains(ctrl, preset)
        assert files.gains_from_toml(files.gains_to_toml(g)) == g
    path = tmp_path / "g.toml"
    assert main(["gains", "--controller", "lqr", "--preset", "tuned", "-o", str(path)]) == 0
    text = path.read_text().replace("feedforward = true", "feedforward = false")
    path.write_text(text)
    assert files.load_gains(path).feedforward is False
    capsys.readouterr()
    assert main(["run", "--gains", str(path), "--trajectory", "circle", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["controller"] == "lqr" and d["status"] == "reached_goal"
    ff = q.simulate(q.Scenario(trajectory=q.CircleHelix(), gains=q.LQRGains.preset("tuned")))
    assert d["mse_m2"] > ff.metrics.mse_m2  # the edit took effect: no feedforward tracks worse


BAD = [
    (["run", "--start", "0,nan,0"], "start[1]: must be finite"),
    (["run", "--start", "0,0"], "--start: expected X,Y,Z"),
    (["run", "--trajectory", "spiral"], "--trajectory: invalid choice"),
    (["run", "--controller", "mpc"], "--controller: invalid choice"),
    (["run", "--physics-rate", "0"], "config.physics_rate_hz: must be > 0"),
    (["run", "--inner-rate", "-10"], "config.inner_rate_hz: must be > 0"),
    (["run", "--traj-param", "radius_m=-2", "--trajectory", "circle"], "trajectory.radius_m: must be > 0"),
    (["run", "--gains", "/nonexistent/g.toml"], "gains: cannot read"),
]


@pytest.mark.parametrize("args,message", BAD, ids=[" ".join(a) for a, _ in BAD])
def test_bad_input_exits_2_with_one_line(args, message, capsys):
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err and "Traceback" not in err


@pytest.mark.parametrize("text,message", [
    ("controller = 'pd'\n[pd]\nkp_pos = [1, 2", "gains: malformed TOML"),
    ("controller = 'pd'\n[pd]\nkp_pos = [1, -2, 3]\n", "gains.pd.kp_pos[1]: must be >= 0"),
    ("controller = 'pd'\n[pd]\nkd_att = [1, nan, 3]\n", "gains.pd.kd_att[1]: must be finite"),
    ("controller = 'pd'\n[pd]\nkp = [1, 2, 3]\n", "gains.pd.kp: unknown field"),
    ("controller = 'lqr'\n[lqr]\nr_diag = [1, 0, 1, 1]\n", "gains.lqr.r_diag[1]: must be > 0"),
    ("controller = 'mpc'\n", "gains.controller: unknown 'mpc'"),
])
def test_bad_gains_files(tmp_path, capsys, text, message):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    assert main(["run", "--gains", str(path)]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1


def test_json_is_strict_when_a_run_diverges(capsys):
    """The report's LQR with the course's unclamped yaw blows up at once: its non-finite metrics are null."""
    assert main(["run", "--controller", "lqr", "--course-yaw", "--json"]) == 0
    d = json.loads(capsys.readouterr().out, parse_constant=lambda c: pytest.fail(f"non-JSON constant {c}"))
    assert d["status"] == "diverged" and d["failure"] == "non-finite" and d["iterations"] == 0
    assert d["goal_distance_m"] is None and d["final_error_m"] is None
    assert d["reason"] == "diverged at t = 0.01 s: non-finite state (numerical blow-up)"


def test_a_start_beyond_the_divergence_bound_exits_2(capsys):
    assert main(["run", "--start", "20,0,0", "--json"]) == 2
    err = capsys.readouterr().err
    assert err == ("quadsim: error: start_m: (20, 0, 0) is 20 m from the reference at t = 0, beyond "
                   "config.diverge_error_m = 10 m (the run would end at once)\n")


def test_gains_file_sections_are_all_checked():
    text = files.gains_to_toml(q.PDGains()) + "\n[lqr]\nq_diag = [1.0]\n"
    with pytest.raises(ValueError, match=r"gains\.lqr\.q_diag: expected 12 numbers"):
        files.gains_from_toml(text)


MANY_ERRORS = """controller = "pd"
extra = 1
[pd]
kp_pos = [1.0, -2.0, -3.0]
kd_pos = [1.0, "fast", 2.0]
kd_att = [80.0, 80.0]
kp = 3
[lqr]
r_diag = [1.0, 0.0, 1.0, true]
input_units = "si"
feedforward = "yes"
"""


def test_a_gains_file_reports_every_error_at_once(tmp_path, capsys):
    with pytest.raises(files.FileErrors) as exc:
        files.gains_from_toml(MANY_ERRORS)
    expected = [
        "gains.extra: unknown key",
        "gains.pd.kp: unknown field; expected kp_pos, kd_pos, kp_att, kd_att",
        'gains.pd.kd_pos[1]: expected a number, got "fast"',
        "gains.pd.kp_pos[1]: must be >= 0, got -2.0",
        "gains.pd.kp_pos[2]: must be >= 0, got -3.0",
        "gains.pd.kd_att: expected 3 numbers, got 2",
        "gains.lqr.r_diag[3]: expected a number, got true",
        'gains.lqr.feedforward: expected true or false, got "yes"',
        "gains.lqr.r_diag[1]: must be > 0, got 0.0",
        "gains.lqr.input_units: 'si' is not one of physical, acceleration",
    ]
    assert sorted(exc.value.errors) == sorted(expected)
    assert str(exc.value) == f"{len(expected)} errors: " + "; ".join(exc.value.errors)
    assert isinstance(exc.value, ValueError) and q.FileErrors is files.FileErrors
    # one error: the message alone, as before
    with pytest.raises(files.FileErrors) as one:
        files.gains_from_toml("[pd]\nkp_pos = [1, -2, 3]\n")
    assert one.value.errors == ["gains.pd.kp_pos[1]: must be >= 0, got -2.0"] and str(one.value) == one.value.errors[0]
    path = tmp_path / "bad.toml"
    path.write_text(MANY_ERRORS)
    assert main(["run", "--gains", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"quadsim: error: {len(expected)} errors: gains.")
    assert all(e in err for e in expected)


def _run_json(args, capsys) -> str:
    capsys.readouterr()
    assert main(["run", *args, "--json"]) == 0
    return capsys.readouterr().out


@pytest.mark.parametrize("args", [
    ["--controller", "pd", "--trajectory", "diamond", "--traj-param", "corner_m=1.2", "--traj-param",
     "duration_s=7.5", "--max-time", "20", "--outer-rate", "500"],
    ["--controller", "lqr", "--preset", "tuned", "--trajectory", "circle", "--start", "0.1,-0.2,0.05",
     "--stop", "1,0,0.5", "--motor-lag", "900"],
], ids=["pd-diamond-corner", "lqr-tuned-circle-start-stop"])
def test_run_scenario_reproduces_its_own_json_output(tmp_path, capsys, args):
    first = _run_json(args, capsys)
    d = json.loads(first)
    path = tmp_path / "out.json"
    path.write_text(first)
    again = _run_json(["--scenario", str(path)], capsys)
    assert again == first  # the whole output, every metric bit for bit
    d2 = json.loads(again)
    assert (d2["mse_m2"], d2["iterations"], d2["mse_axis_m2"]) == (d["mse_m2"], d["iterations"], d["mse_axis_m2"])
    # and the file's scenario is the one the options describe
    sc = files.load_scenario(path)
    if "pd" in args:
        assert sc.trajectory == q.DiamondHelix(corner_m=1.2, duration_s=7.5)
        assert sc.config == q.SimConfig(outer_rate_hz=500.0, max_time_s=20.0) and sc.start_m is None
    else:
        assert sc.gains == q.LQRGains.preset("tuned") and sc.vehicle == q.Vehicle(motor_lag_per_s=900.0)
        assert (sc.start_m, sc.stop_m) == ((0.1, -0.2, 0.05), (1.0, 0.0, 0.5))
    assert d["scenario"] == files.scenario_to_dict(sc)


@pytest.mark.parametrize("extra,names", [
    (["--controller", "lqr"], "--controller"), (["--trajectory", "circle"], "--trajectory"),
    (["--traj-param", "radius_m=2"], "--traj-param"), (["--preset", "tuned"], "--preset"),
    (["--start", "0,0,0", "--stop", "1,0,0"], "--start, --stop"), (["--physics-rate", "500"], "--physics-rate"),
    (["--max-time", "5", "--course-yaw"], "--max-time, --course-yaw"), (["--motor-lag", "50"], "--motor-lag"),
    (["--gains", "g.toml"], "--gains"), (["--inner-rate", "500", "--outer-rate", "500"], "--outer-rate, --inner-rate"),
])
def test_scenario_conflicts_with_options_that_define_a_scenario(tmp_path, capsys, extra, names):
    path = files.save_scenario(tmp_path / "s.json", q.Scenario())
    assert main(["run", "--scenario", str(path), *extra]) == 2
    assert capsys.readouterr().err == (f"quadsim: error: --scenario: cannot be combined with {names} "
                                       "(the file defines the whole scenario)\n")


def test_bad_scenario_files_exit_2_with_one_line(tmp_path, capsys):
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"trajectory": {"name": "circle", "radius_m": -1.0}, "vehicle": {"foo": 1}}))
    assert main(["run", "--scenario", str(bad)]) == 2
    err = capsys.readouterr().err
    assert err == ("quadsim: error: 2 errors: scenario.trajectory.radius_m: must be > 0, got -1.0; "
                   "scenario.vehicle.foo: unknown field; expected mass_kg, gravity_mps2, inertia_kgm2, arm_length_m, "
                   "k_f, k_m, thrust_min_frac, thrust_max_frac, drag_Nspm, motor_lag_per_s, yaw_through_rotors, "
                   "rotor_model, mixing, thrust_poly, torque_poly, rotor_dynamics, prop_inertia_kgm2, "
                   "thrust_to_torque_m, pwm_range\n")
    bad.write_text("{not json")
    assert main(["run", "--scenario", str(bad)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"quadsim: error: scenario: {bad} is not valid JSON") and err.count("\n") == 1
    assert main(["run", "--scenario", str(tmp_path / "missing.json")]) == 2
    assert "scenario: cannot read" in capsys.readouterr().err


def test_subprocess_bad_input_has_no_traceback():
    p = cli("run", "--stop", "1,inf,0", timeout=120)
    assert p.returncode == 2 and p.stderr.strip() == "quadsim: error: stop[1]: must be finite, got inf"


def test_table_command(capsys):
    assert main(["table", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    pd = [r for r in rows if r["controller"] == "pd"]
    assert [r["iterations"] for r in pd] == [180, 600, 157]


def test_export_writes_figures_json_and_csv(tmp_path, capsys):
    out = tmp_path / "exp"
    assert main(["export", "--trajectory", "circle", "--out", str(out), "--dpi", "60"]) == 0
    names = sorted(p.name for p in out.iterdir())
    assert names == sorted(["path3d.png", "xyz.png", "errors.png", "attitude.png", "rotors.png", "run.json", "run.csv"])
    for p in out.glob("*.png"):
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 5000
    assert json.loads((out / "run.json").read_text())["iterations"] == 157


def test_export_scenario_flies_the_file(tmp_path, capsys):
    sc = q.Scenario(trajectory=q.CircleHelix(radius_m=0.8), gains=q.LQRGains.preset("tuned"),
                    start_m=(0.5, 0.0, 0.0))
    path = files.save_scenario(tmp_path / "s.json", sc)
    out = tmp_path / "exp"
    assert main(["export", "--scenario", str(path), "--out", str(out), "--dpi", "40"]) == 0
    d = json.loads((out / "run.json").read_text())
    assert d["scenario"] == files.scenario_to_dict(sc) and files.load_scenario(out / "run.json") == sc
    assert d["mse_m2"] == q.simulate(sc).metrics.mse_m2


def test_parameter_errors_fly_a_plant_unlike_the_model():
    out = subprocess.run([sys.executable, "-m", "quadsim", "run", "--trajectory", "hover", "--traj-param",
                          "duration_s=20", "--max-time", "20", "--mass-error", "10", "--json"],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    d = json.loads(out.stdout)
    assert d["final_error_m"] == pytest.approx(0.1 * 9.81 / 18.5, rel=0.02)  # closed form, see test_realism
    assert d["scenario"]["vehicle"]["mass_kg"] == pytest.approx(0.033) and d["scenario"]["model"]["mass_kg"] == 0.03
    bad = subprocess.run([sys.executable, "-m", "quadsim", "run", "--inertia-error", "-150"],
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and bad.stderr.strip().splitlines() == [
        "quadsim: error: errors.inertia_pct: must be > -100 %, got -150"]


def test_montecarlo_json_and_disturbance_options(tmp_path):
    out = subprocess.run([sys.executable, "-m", "quadsim", "montecarlo", "--runs", "20", "--seed", "3",
                          "--disturbance", "indoor", "--turbulence", "light", "--json"],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    d = json.loads(out.stdout)
    for key in ("runs", "seed", "mse_m2_mean", "mse_m2_median", "mse_m2_p95", "success_rate", "n_diverged", "wall_s"):
        assert key in d, key
    assert d["runs"] == 20 and d["seed"] == 3
    sc = q.Scenario(disturbance=q.Disturbance.preset("indoor").with_(turbulence=q.Turbulence("light"), seed=3))
    assert d["mse_m2_mean"] == pytest.approx(float(q.montecarlo(sc, runs=20).mse_m2.mean()), rel=1e-12)
    for bad, words in ((["--gust", "1,2"], "--gust"), (["--noise-vel", "-1"], "disturbance.noise_vel_mps"),
                       (["--turbulence", "storm"], "--turbulence"), (["--runs", "-3"], "--runs")):
        p = subprocess.run([sys.executable, "-m", "quadsim", "montecarlo", *bad], capture_output=True, text=True,
                           timeout=60)
        assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1 and words in p.stderr, (bad, p.stderr)


def test_run_csv_has_the_wind_and_a_gains_file_carries_a_disturbance_table(tmp_path):
    gains = tmp_path / "g.toml"
    gains.write_text('controller = "pd"\n[pd]\nkp_pos = [6.19, 9.0, 18.5]\n[disturbance]\nwind_mps = [0.5, 0, 0]\n'
                     'seed = 4\n[disturbance.gust]\namplitude_mps = [0, 1, 0]\nstart_s = 2.0\nlength_s = 1.0\n')
    csv_path = tmp_path / "run.csv"
    p = subprocess.run([sys.executable, "-m", "quadsim", "run", "--gains", str(gains), "--csv", str(csv_path),
                        "--json"], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout)["scenario"]["disturbance"]
    assert d["wind_mps"] == [0.5, 0.0, 0.0] and d["seed"] == 4 and d["gust"]["start_s"] == 2.0
    rows = list(csv.reader(csv_path.open()))
    head = rows[0]
    assert head[-4:] == ["wind_x", "wind_y", "wind_z", "rotor_saturated"]
    wy = np.array([float(r[head.index("wind_y")]) for r in rows[1:]])
    t = np.array([float(r[0]) for r in rows[1:]])
    assert np.all(np.array([float(r[head.index("wind_x")]) for r in rows[1:]]) == 0.5)
    assert wy[np.argmin(abs(t - 2.5))] == pytest.approx(1.0) and np.all(wy[t < 2.0] == 0.0)
    # an option overrides the file's table
    p = subprocess.run([sys.executable, "-m", "quadsim", "run", "--gains", str(gains), "--wind", "0,0,0", "--json"],
                       capture_output=True, text=True, timeout=120)
    assert json.loads(p.stdout)["scenario"]["disturbance"]["wind_mps"] == [0.0, 0.0, 0.0]
    gains.write_text('controller = "pd"\n[pd]\n[disturbance]\nnoise_pos_m = -1\nfoo = 2\n')
    p = subprocess.run([sys.executable, "-m", "quadsim", "run", "--gains", str(gains)], capture_output=True, text=True,
                       timeout=60)
    assert p.returncode == 2 and "disturbance.noise_pos_m" in p.stderr and "disturbance.foo" in p.stderr


# every field of the world from the command line: the option of each Disturbance field, and
# --turbulence-param for each Turbulence field (generated from the field metadata)
DISTURBANCE_OPTIONS = {
    "wind_mps": (["--wind", "0.5,-0.25,0.1"], (0.5, -0.25, 0.1)),
    "gust": (["--gust", "0,1,0,2,1.5"], q.Gust(amplitude_mps=(0.0, 1.0, 0.0), start_s=2.0, length_s=1.5)),
    "turbulence": (["--turbulence", "moderate"], q.Turbulence("moderate")),
    "noise_pos_m": (["--noise-pos", "0.002"], 0.002),
    "noise_vel_mps": (["--noise-vel", "0.01"], 0.01),
    "noise_att_rad": (["--noise-att", "0.003"], 0.003),
    "noise_rate_rps": (["--noise-rate", "0.004"], 0.004),
    "latency_s": (["--latency-ms", "5"], 0.005),
    "position_latency_s": (["--position-latency-ms", "20"], 0.02),
    "position_rate_hz": (["--position-rate", "100"], 100.0),
    "seed": (["--seed", "7"], 7),
}
SAMPLE = {"float": ("0.02", 0.02), "vec3": ("0.4,0.5,0.25", (0.4, 0.5, 0.25)), "choice": ("severe", "severe")}
NUMBERS = {"w20_mps": 3.5, "altitude_m": 2.5, "airspeed_mps": 2.0, "airspeed_floor_mps": 1.5, "update_s": 0.02}


def _scenario_of(*args) -> q.Scenario:
    p = subprocess.run([sys.executable, "-m", "quadsim", "run", "--max-time", "0.1", *args, "--json"],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, (args, p.stderr)
    return files.scenario_from_dict(json.loads(p.stdout)["scenario"])


def test_every_disturbance_and_turbulence_field_is_set_from_the_command_line():
    import dataclasses

    from quadsim.model.fields import declared

    args, want = [], {}
    assert set(DISTURBANCE_OPTIONS) == {f.name for f in dataclasses.fields(q.Disturbance)}
    for name, (opts, value) in DISTURBANCE_OPTIONS.items():
        if name != "turbulence":
            args += opts
            want[name] = value
    turb = {}
    for f in declared(q.Turbulence):
        text, value = SAMPLE[f.metadata["kind"]]
        if f.name in NUMBERS:
            text, value = str(NUMBERS[f.name]), NUMBERS[f.name]
        args += ["--turbulence-param", f"{f.name}={text}"]
        turb[f.name] = value
    assert set(turb) == {f.name for f in dataclasses.fields(q.Turbulence)}
    d = _scenario_of(*args).disturbance
    for name, value in want.items():
        assert getattr(d, name) == value, name
    for name, value in turb.items():
        assert getattr(d.turbulence, name) == value, name
    # --turbulence severity, then a field over it; 'none' unsets an optional one
    d = _scenario_of(*DISTURBANCE_OPTIONS["turbulence"][0], "--turbulence-param", "sigma_mps=1,1,0.5",
                     "--disturbance", "outdoor-light").disturbance
    assert d.turbulence == q.Turbulence("moderate", sigma_mps=(1.0, 1.0, 0.5))
    d = _scenario_of("--turbulence", "light", "--turbulence-param", "w20_mps=3", "--turbulence-param",
                     "w20_mps=none").disturbance
    assert d.turbulence == q.Turbulence("light")


def test_bad_turbulence_params_name_the_field():
    for bad, words in ((["--turbulence-param", "gusty=1"], "unknown field 'gusty'; expected severity, w20_mps"),
                       (["--turbulence-param", "sigma_mps=1"], "sigma_mps: expected X,Y,Z"),
                       (["--turbulence-param", "severity=storm"], "severity: expected one of light, moderate"),
                       (["--turbulence-param", "update_s=-1"], "disturbance.turbulence.update_s"),
                       (["--turbulence-param", "altitude_m=high"], "altitude_m: expected a number"),
                       (["--turbulence-param", "length_m=0.4,0.5,0.25", "--turbulence-param", "airspeed_mps=2.5",
                         "--turbulence-param", "update_s=2.5"], "disturbance.turbulence.update_s: 2.5 s is too long")):
        p = subprocess.run([sys.executable, "-m", "quadsim", "run", *bad], capture_output=True, text=True, timeout=60)
        assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1 and words in p.stderr, (bad, p.stderr)


VEHICLE_PARAMS = {"mass_kg": ("0.031", 0.031), "gravity_mps2": ("9.8", 9.8),
                  "inertia_kgm2": ("1.5e-5,1.5e-5,3e-5", (1.5e-5, 1.5e-5, 3e-5)), "arm_length_m": ("0.047", 0.047),
                  "k_f": ("6.2e-8", 6.2e-8), "k_m": ("1.6e-9", 1.6e-9), "thrust_min_frac": ("0.04", 0.04),
                  "thrust_max_frac": ("2.4", 2.4), "drag_Nspm": ("0.04,0.04,0.01", (0.04, 0.04, 0.01)),
                  "motor_lag_per_s": ("50", 50.0), "yaw_through_rotors": ("false", False),
                  "rotor_model": ("report", "report"),
                  "mixing": ("0,1,0,-1;-1,0,1,0;1,-1,1,-1", ((0.0, 1.0, 0.0, -1.0), (-1.0, 0.0, 1.0, 0.0),
                                                              (1.0, -1.0, 1.0, -1.0))),
                  "thrust_poly": ("0,1e-9,6e-8", (0.0, 1e-9, 6e-8)), "torque_poly": ("0,0,1.5e-9", (0.0, 0.0, 1.5e-9)),
                  "rotor_dynamics": ("20,0,10,0.001", (20.0, 0.0, 10.0, 0.001)),
                  "prop_inertia_kgm2": ("3e-8", 3e-8), "thrust_to_torque_m": ("0.006", 0.006),
                  "pwm_range": ("7000,65535", (7000.0, 65535.0))}
CONFIG_PARAMS = {"physics_rate_hz": ("2000", 2000.0), "outer_rate_hz": ("500", 500.0),
                 "inner_rate_hz": ("1000", 1000.0),
                 "iteration_s": ("0.1", 0.1), "sample_s": ("0.02", 0.02), "max_time_s": ("0.2", 0.2),
                 "goal_pos_tol_m": ("0.04", 0.04), "goal_vel_tol_mps": ("0.06", 0.06), "diverge_error_m": ("8", 8.0)}


def test_every_vehicle_and_config_field_is_set_from_the_command_line():
    import dataclasses

    assert set(VEHICLE_PARAMS) == {f.name for f in dataclasses.fields(q.Vehicle)}
    assert set(CONFIG_PARAMS) == {f.name for f in dataclasses.fields(q.SimConfig) if f.init}
    args = [a for k, (text, _) in VEHICLE_PARAMS.items() for a in ("--vehicle-param", f"{k}={text}")]
    args += [a for k, (text, _) in CONFIG_PARAMS.items() for a in ("--config-param", f"{k}={text}")]
    p = subprocess.run([sys.executable, "-m", "quadsim", "run", *args, "--json"], capture_output=True, text=True,
                       timeout=300)
    assert p.returncode == 0, p.stderr
    doc = json.loads(p.stdout)
    sc = files.scenario_from_dict(doc["scenario"])
    for name, (_, value) in VEHICLE_PARAMS.items():
        assert getattr(sc.vehicle, name) == value, name
    for name, (_, value) in CONFIG_PARAMS.items():
        assert getattr(sc.config, name) == value, name
    assert doc["flight_time_s"] == pytest.approx(0.2)  # two 0.1 s iterations
    # the named options win over a --…-param; the loop rates follow --physics-rate
    sc = _scenario_of("--vehicle-param", "motor_lag_per_s=50", "--motor-lag", "20", "--physics-rate", "500")
    assert sc.vehicle.motor_lag_per_s == 20.0 and sc.config.outer_rate_hz == sc.config.inner_rate_hz == 500.0
    for bad, words in ((["--vehicle-param", "mass=1"], "--vehicle-param: unknown field 'mass'; expected mass_kg"),
                       (["--vehicle-param", "mass_kg=-1"], "vehicle.mass_kg: must be > 0"),
                       (["--vehicle-param", "yaw_through_rotors=maybe"], "yaw_through_rotors: expected true or false"),
                       (["--config-param", "sample_s=0.0015"], "config.sample_s")):
        p = subprocess.run([sys.executable, "-m", "quadsim", "run", *bad], capture_output=True, text=True, timeout=60)
        assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1 and words in p.stderr, (bad, p.stderr)


def test_every_field_of_the_world_carries_its_metadata():
    import dataclasses

    from quadsim.model.fields import declared, describe

    for cls in (q.Disturbance, q.Gust, q.Turbulence, q.Vehicle, q.SimConfig):
        assert [f.name for f in declared(cls)] == [f.name for f in dataclasses.fields(cls) if f.init], cls.__name__
        for f in declared(cls):
            assert f.metadata["doc"] and describe(f).startswith(f.name), (cls.__name__, f.name)
    init = lambda cls: [f.name for f in dataclasses.fields(cls) if f.init]  # noqa: E731
    for cls in [s.gains for s in q.REGISTRY.values()] + list(TRAJECTORIES.values()):  # gains and trajectories too
        assert [f.name for f in declared(cls)] == init(cls), cls.__name__
