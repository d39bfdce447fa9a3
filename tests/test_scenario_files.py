"""Whole-scenario files (quadsim.files): exact round trips, every error reported, runs reproduced."""

import json
import math

import numpy as np
import pytest

import quadsim as q
from quadsim import files

# Non-default values everywhere, with floats whose decimal form is long (0.1 + 0.2, 1/3, π/7).
TRAJECTORIES = [
    q.CircleHelix(radius_m=1.0 / 3.0, height_m=0.1 + 0.2, duration_s=7.25, turns=1.5, yaw_rad=math.pi / 7),
    q.DiamondHelix(length_m=-0.7, corner_m=1.2345678901234567, duration_s=9.0, yaw_rad=0.3),
    q.Hover(position_m=(0.1, -0.2, 1.0 / 3.0), duration_s=2.5, yaw_rad=-0.25),
    q.Step(from_m=(0.0, 0.1, 0.2), to_m=(1.0 / 7.0, 0.5, 0.6), step_time_s=0.75, duration_s=3.0, yaw_rad=0.1),
]
CONTROLLERS = [
    q.PDGains(kp_pos=(6.19, 9.0 + 1e-13, 18.5), kd_pos=(6.9, 7.0, 22.0 / 3.0), kp_att=(900.0, 1000.0, 300.0),
              kd_att=(80.0, 70.0, 60.0)),
    q.LQRGains(q_diag=tuple(1.0 / (i + 3) for i in range(12)), r_diag=(1.0, 1e-4, 2e-4, 3e-4),
               input_units="acceleration", feedforward=True),
]
VEHICLE = q.Vehicle(mass_kg=0.031, inertia_kgm2=(1.5e-5, 1.43e-5, 2.9e-5), thrust_max_frac=2.25,
                    drag_Nspm=(0.04, 0.05, 0.01), motor_lag_per_s=650.0, yaw_through_rotors=False)
CONFIG = q.SimConfig(physics_rate_hz=2000.0, outer_rate_hz=500.0, inner_rate_hz=1000.0, max_time_s=12.5,
                     goal_pos_tol_m=0.04, diverge_error_m=7.5)

# The documented fields (docs/internals.md §1.1, §2.1), written out here rather than read from the code.
VEHICLE_KEYS = {"mass_kg", "gravity_mps2", "inertia_kgm2", "arm_length_m", "k_f", "k_m", "thrust_min_frac",
                "thrust_max_frac", "drag_Nspm", "motor_lag_per_s", "yaw_through_rotors", "rotor_model", "mixing",
                "thrust_poly", "torque_poly", "rotor_dynamics", "prop_inertia_kgm2", "thrust_to_torque_m", "pwm_range"}
CONFIG_KEYS = {"physics_rate_hz", "outer_rate_hz", "inner_rate_hz", "iteration_s", "sample_s", "max_time_s",
               "goal_pos_tol_m", "goal_vel_tol_mps", "diverge_error_m"}


def through_json(d: dict) -> dict:
    return json.loads(files.dumps_json(d))


@pytest.mark.parametrize("ctrl", CONTROLLERS, ids=["pd", "lqr"])
@pytest.mark.parametrize("traj", TRAJECTORIES, ids=[t.name for t in TRAJECTORIES])
def test_round_trip_is_exact_for_every_trajectory_and_controller(traj, ctrl):
    for sc in (q.Scenario(trajectory=traj, gains=ctrl),
               q.Scenario(trajectory=traj, gains=ctrl, vehicle=VEHICLE, config=CONFIG,
                          start_m=tuple(np.add(traj.start_m, (0.1, -1.0 / 3.0, 0.2))), stop_m=(1.0 / 9.0, 2.0, 0.5))):
        d = files.scenario_to_dict(sc)
        back = files.scenario_from_dict(through_json(d))
        assert back == sc and hash(back) == hash(sc)
        assert files.scenario_to_dict(back) == d
        assert d["trajectory"]["name"] == traj.name and d["controller"]["name"] == ctrl.name
        assert set(d["vehicle"]) == VEHICLE_KEYS and set(d["config"]) == CONFIG_KEYS
        assert d["quadsim_version"] == q.__version__


def test_a_hand_written_file_names_only_what_differs(tmp_path):
    path = tmp_path / "s.json"
    path.write_text('{"trajectory": {"name": "circle", "radius_m": 1.5}, "controller": {"name": "lqr"}}')
    sc = files.load_scenario(path)
    assert sc == q.Scenario(trajectory=q.CircleHelix(radius_m=1.5), gains=q.LQRGains())
    assert files.scenario_from_dict({}) == q.Scenario()


def test_save_load_and_the_summary_wrapper_reproduce_the_run(tmp_path):
    sc = q.Scenario(trajectory=q.DiamondHelix(corner_m=1.1), gains=q.LQRGains.preset("tuned"),
                    config=q.SimConfig(outer_rate_hz=500.0), start_m=(0.05, 0.0, 0.0), stop_m=(1.0, 0.0, 0.0))
    saved = files.save_scenario(tmp_path / "s.json", sc)
    assert files.load_scenario(saved) == sc
    r = q.simulate(sc)
    summary = r.summary()
    for key in ("controller", "trajectory", "start_m", "stop_m", "reason", "mse_m2", "iterations", "status"):
        assert key in summary  # the keys summaries always had
    assert summary["quadsim_version"] == q.__version__ and summary["scenario"] == files.scenario_to_dict(sc)
    wrapped = tmp_path / "summary.json"
    wrapped.write_text(files.dumps_json(summary, indent=2))
    again = q.simulate(files.load_scenario(wrapped))
    assert again.metrics == r.metrics and again.reason == r.reason
    np.testing.assert_array_equal(again.pos_m, r.pos_m)


BAD = [
    ({"vehicle": {"foo": 1.0}}, "scenario.vehicle.foo: unknown field; expected mass_kg, gravity_mps2, "
     "inertia_kgm2, arm_length_m, k_f, k_m, thrust_min_frac, thrust_max_frac, drag_Nspm, motor_lag_per_s, "
     "yaw_through_rotors, rotor_model, mixing, thrust_poly, torque_poly, rotor_dynamics, prop_inertia_kgm2, "
     "thrust_to_torque_m, pwm_range"),
    ({"speed": 3}, "scenario.speed: unknown field; expected quadsim_version, trajectory, controller, vehicle, "
     "config, start_m, stop_m, model, disturbance, initial_euler_rad, initial_velocity_mps"),
    ({"vehicle": {"mass_kg": "0.03"}}, 'scenario.vehicle.mass_kg: expected a number, got "0.03"'),
    ({"vehicle": {"yaw_through_rotors": "no"}},
     'scenario.vehicle.yaw_through_rotors: expected true or false, got "no"'),
    ({"vehicle": {"motor_lag_per_s": [1]}}, "scenario.vehicle.motor_lag_per_s: expected a number or null, got [1]"),
    ({"vehicle": {"mass_kg": True}}, "scenario.vehicle.mass_kg: expected a number, got true"),
    ({"vehicle": {"inertia_kgm2": 1e-5}}, "scenario.vehicle.inertia_kgm2: expected a list of 3 numbers, got 1e-05"),
    ({"vehicle": {"thrust_min_frac": 3.0}},
     "scenario.vehicle.thrust_max_frac: must exceed scenario.vehicle.thrust_min_frac"),
    ({"config": {"sample_s": 0.0015}}, "scenario.config.sample_s: 0.0015/0.001 = 1.5 is not a whole number >= 1"),
    ({"trajectory": "circle"}, 'scenario.trajectory: expected a table with a name, got "circle"'),
    ({"trajectory": {"radius_m": 1.0}},
     "scenario.trajectory.name: missing; choose from circle, diamond, figure8, minsnap, hover, step, pptraj"),
    ({"trajectory": {"name": "spiral"}},
     'scenario.trajectory.name: unknown "spiral"; choose from circle, diamond, figure8, minsnap, hover, step, pptraj'),
    ({"trajectory": {"name": "step", "step_time_s": 6.0}},
     "scenario.trajectory.step_time_s: must not exceed scenario.trajectory.duration_s"),
    ({"controller": {"name": "pd", "kp_pos": [1, -2, 3]}}, "scenario.controller.kp_pos[1]: must be >= 0, got -2.0"),
    ({"controller": {"name": "lqr", "feedforward": 1}},
     "scenario.controller.feedforward: expected true or false, got 1"),
    ({"controller": {"name": "mpc"}},
     'scenario.controller.name: unknown "mpc"; choose from pd, lqr, se3, mellinger, pid'),
    ({"start_m": [0, None, 0]}, "scenario.start_m[1]: expected a number, got null"),
    ({"stop_m": [0, 1]}, "scenario.stop_m: expected 3 numbers, got 2"),
    ({"start_m": [999, 0, 0]}, "scenario.start_m: (999, 0, 0) is 999 m from the reference at t = 0, beyond "
     "config.diverge_error_m = 10 m (the run would end at once)"),
    ({"quadsim_version": 1}, "scenario.quadsim_version: expected a string, got 1"),
]


@pytest.mark.parametrize("d,message", BAD, ids=[m.split(":")[0] for _, m in BAD])
def test_bad_fields_are_named(d, message):
    with pytest.raises(files.FileErrors) as exc:
        files.scenario_from_dict(d)
    assert exc.value.errors == [message] and str(exc.value) == message


def test_a_consistent_pair_of_fields_is_not_an_error():
    """Rules that relate two fields see the file's values of both, not the defaults."""
    d = {"config": {"physics_rate_hz": 2000.0, "sample_s": 0.0125, "outer_rate_hz": 500.0, "inner_rate_hz": 2000.0},
         "trajectory": {"name": "step", "step_time_s": 6.0, "duration_s": 8.0},
         "vehicle": {"thrust_min_frac": 0.5, "thrust_max_frac": 3.0}}
    sc = files.scenario_from_dict(d)
    assert sc.config.steps_per_sample == 25 and sc.trajectory.step_time_s == 6.0 and sc.vehicle.thrust_min_frac == 0.5


def test_a_file_with_many_errors_lists_them_all(tmp_path, capsys):
    good = files.scenario_to_dict(q.Scenario(gains=q.LQRGains()))
    bad = dict(good, extra=1, start_m=[0.0, float("nan"), 0.0])
    bad["trajectory"] = dict(good["trajectory"], corner_m=-1.0, duration_s="8", foo=2)
    bad["controller"] = dict(good["controller"], q_diag=[1.0] * 11, r_diag=[1.0, -1.0, 1.0, 0.0], input_units="si")
    bad["vehicle"] = dict(good["vehicle"], mass_kg=0.0, drag_Nspm=[0.0, "x", -1.0], bar=None)
    bad["config"] = dict(good["config"], max_time_s=1e9)
    expected = [
        "scenario.extra: unknown field; expected quadsim_version, trajectory, controller, vehicle, config, start_m, "
        "stop_m, model, disturbance, initial_euler_rad, initial_velocity_mps",
        "scenario.trajectory.foo: unknown field; expected length_m, corner_m, duration_s, yaw_rad, yaw_mode",
        'scenario.trajectory.duration_s: expected a number, got "8"',
        "scenario.trajectory.corner_m: must be > 0, got -1.0",
        "scenario.controller.q_diag: expected 12 numbers, got 11",
        "scenario.controller.r_diag[1]: must be > 0, got -1.0",
        "scenario.controller.r_diag[3]: must be > 0, got 0.0",
        "scenario.controller.input_units: 'si' is not one of physical, acceleration",
        "scenario.vehicle.bar: unknown field; expected mass_kg, gravity_mps2, inertia_kgm2, arm_length_m, k_f, k_m, "
        "thrust_min_frac, thrust_max_frac, drag_Nspm, motor_lag_per_s, yaw_through_rotors, rotor_model, mixing, "
        "thrust_poly, torque_poly, rotor_dynamics, prop_inertia_kgm2, thrust_to_torque_m, pwm_range",
        'scenario.vehicle.drag_Nspm[1]: expected a number, got "x"',
        "scenario.vehicle.mass_kg: must be > 0, got 0.0",
        "scenario.vehicle.drag_Nspm[2]: must be >= 0, got -1.0",
        "scenario.config.max_time_s: must be <= 3600 s, got 1e+09",
        "scenario.start_m[1]: must be finite, got nan",
    ]
    with pytest.raises(files.FileErrors) as exc:
        files.scenario_from_dict(bad)
    assert exc.value.errors == expected
    assert str(exc.value) == f"{len(expected)} errors: " + "; ".join(expected)
    path = tmp_path / "bad.json"
    path.write_text(json.dumps({"scenario": bad}))  # a summary-like wrapper is read the same way
    with pytest.raises(ValueError) as via_file:
        files.load_scenario(path)
    assert via_file.value.errors == expected


def test_the_scenario_wide_rules_are_listed_with_the_other_errors():
    d = {"disturbance": {"latency_s": 0.0005, "turbulence": {"update_s": 0.0015}}, "start_m": [30, 0, 0],
         "vehicle": {"foo": 1}}
    with pytest.raises(files.FileErrors) as e:
        files.scenario_from_dict(d)
    errs = e.value.errors
    assert any(x.startswith("scenario.vehicle.foo: unknown field") for x in errs)
    assert any(x.startswith("scenario.start_m: (30, 0, 0) is 30 m from the reference") for x in errs)
    assert any(x.startswith("scenario.disturbance.latency_s: must be a whole number") for x in errs)
    assert any(x.startswith("scenario.disturbance.turbulence.update_s: must be a whole number") for x in errs)
    with pytest.raises(ValueError, match="config: expected a SimConfig, got str"):
        q.Scenario(config="x")


def test_record_errors_are_structured():
    """Every record refuses a value with a FieldError: the field's path, the element's index, the
    message; a file re-roots the paths, the message's related fields too, without parsing text."""
    import pickle

    with pytest.raises(q.FieldError) as e:
        q.Vehicle(inertia_kgm2=(1e-5, -1.0, 1e-5))
    assert (e.value.path, e.value.index, e.value.message) == ("vehicle.inertia_kgm2", 1, "must be > 0, got -1.0")
    assert str(e.value) == "vehicle.inertia_kgm2[1]: must be > 0, got -1.0"
    back = pickle.loads(pickle.dumps(e.value))  # through a process pool or a dask worker
    assert (back.path, back.index, str(back)) == (e.value.path, 1, str(e.value))
    with pytest.raises(q.FieldError) as e:
        q.SimConfig(outer_rate_hz=300.0, inner_rate_hz=400.0, physics_rate_hz=1200.0)
    assert e.value.path == "config.outer_rate_hz" and e.value.related == ("config.inner_rate_hz",)
    moved = e.value.moved("config.", "scenario.config.")
    assert str(moved) == "scenario.config.outer_rate_hz: must be a whole fraction of scenario.config.inner_rate_hz"
    for bad in (lambda: q.PDGains(kd_pos=(1.0, 2.0)), lambda: q.CircleHelix(radius_m=-1.0),
                lambda: q.Disturbance(latency_s=2.0), lambda: q.Turbulence("storm"),
                lambda: q.Scenario(start_m=(50.0, 0.0, 0.0))):
        with pytest.raises(q.FieldError) as e:
            bad()
        assert str(e.value).startswith(e.value.path), str(e.value)
