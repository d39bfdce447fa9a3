"""The Mellinger controller against its truth, drone-controllers (utiasDSL; a port of the Crazyflie
firmware's controller_mellinger.c): the position stage, the attitude stage and the rotor mixer on
random states, setpoints and memories for each identified vehicle; the gains record and its
presets; the firmware parameter export (crazyswarm2 YAML, cflib script, CLI)."""

from __future__ import annotations

import ast
import math
import os

import numpy as np
import pytest
import scipy.spatial.transform  # noqa: F401 - before drone_controllers (below)
import yaml

import quadsim as q
from quadsim.cli import main
from quadsim.files.firmware import (
    CTRL_MEL_PARAMS,
    MELLINGER_CONTROLLER,
    cflib_script,
    crazyswarm2_yaml,
    firmware_params,
)
from quadsim.files.formats import gains_from_toml, gains_to_toml
from quadsim.kernel.dynamics import mix_identified as mellinger_rotor_command
from quadsim.kernel.layout import (
    M_MEL_ATT_I,
    M_MEL_POS_I,
    M_MEL_PREV_OMEGA,
    N_MEM,
    P_A0,
    P_A1,
    P_A2,
    P_FMAX,
    P_FMIN,
    P_G,
    P_KAPPA,
    P_L,
    P_MIX,
    P_PWM_MAX,
    P_PWM_MIN,
    REF_ACC,
    REF_COLS,
    REF_COS_YAW,
    REF_POS,
    REF_SIN_YAW,
    REF_VEL,
    REF_YAW,
)
from quadsim.kernel.mellinger_law import (
    mellinger_inner,
    mellinger_outer,
    rot_from_rpy_xyz,
    rpy_xyz_from_rot,
)
from quadsim.model._validate import FieldError
from quadsim.model.controllers import REGISTRY, MellingerGains

# drone_controllers refuses to import unless SCIPY_ARRAY_API=1 (and sets it): scipy is imported first,
# in its ordinary mode, so every test of the session sees the same scipy; the flag is then set for the
# import only. drone_controllers' Mellinger runs on NumPy arrays either way.
_prev = os.environ.get("SCIPY_ARRAY_API")
os.environ["SCIPY_ARRAY_API"] = "1"
import drone_controllers.mellinger.control as dc  # noqa: E402
from drone_controllers.mellinger.params import AttitudeParams, ForceTorqueParams, StateParams  # noqa: E402

if _prev is None:  # leave the environment of later tests (and their subprocesses) as it was
    os.environ.pop("SCIPY_ARRAY_API", None)
else:
    os.environ["SCIPY_ARRAY_API"] = _prev

VEHICLES = ("cf2x_L250", "cf2x_P250", "cf2x_T350", "cf21B_500")
N_SAMPLES = 1000
RTOL, ATOL = 1e-9, 1e-12


def _packed_vehicle(name: str) -> np.ndarray:
    """The packed vehicle of an identified Crazyflie of the catalogue."""
    return q.Vehicle.preset(name).packed()


def _truth_gains(name: str) -> MellingerGains:
    """drone-controllers' own gains for a vehicle, as our record."""
    s, a = StateParams.load(name), AttitudeParams.load(name)
    return MellingerGains(kp=s.kp, kd=s.kd, ki=s.ki, i_range=s.int_err_max, kr=a.kR, kw=a.kw, ki_m=a.ki_m,
                          kd_omega=a.kd_omega, i_range_m=a.int_err_max, mass=float(s.mass),
                          mass_thrust=float(s.mass_thrust), torque_pwm_max=a.torque_pwm_max)


def _random_gains(rng, base: MellingerGains) -> MellingerGains:
    def scale(vec):
        return tuple(float(x) * rng.uniform(0.3, 3.0) for x in vec)
    return MellingerGains(kp=scale(base.kp), kd=scale(base.kd), ki=scale((0.05, 0.05, 0.05)),
                          i_range=scale(base.i_range), kr=scale(base.kr), kw=scale(base.kw),
                          ki_m=scale((300.0, 300.0, 500.0)), kd_omega=(*scale(base.kd_omega[:2]), rng.uniform(0, 100)),
                          i_range_m=scale(base.i_range_m), mass=base.mass * rng.uniform(0.8, 1.3),
                          mass_thrust=base.mass_thrust * rng.uniform(0.8, 1.2),
                          torque_pwm_max=scale(base.torque_pwm_max))


def _random_quat(rng, aggressive: bool):
    if aggressive:
        q = rng.normal(size=4)
    else:
        q = np.array([1.0, *rng.normal(scale=0.08, size=3)])
    return q / np.linalg.norm(q)  # (w, x, y, z)


def _case(rng, gains: MellingerGains):
    """A random measurement, reference row and memory; near hover or aggressive."""
    aggressive = rng.random() < 0.5
    sc = 3.0 if aggressive else 0.1
    pos_d = rng.uniform(-2, 2, 3)
    vel_d = rng.uniform(-1, 1, 3) * (3.0 if aggressive else 1.0)
    acc_d = rng.uniform(-2, 2, 3) * (6.0 if aggressive else 1.0)
    yaw_d = rng.uniform(-math.pi, math.pi)
    p = pos_d + rng.normal(scale=sc, size=3)
    v = vel_d + rng.normal(scale=sc, size=3)
    q = _random_quat(rng, aggressive)
    w = rng.normal(scale=8.0 if aggressive else 0.3, size=3)
    ref = np.zeros((2, REF_COLS))
    ref[1, REF_POS:REF_POS + 3], ref[1, REF_VEL:REF_VEL + 3], ref[1, REF_ACC:REF_ACC + 3] = pos_d, vel_d, acc_d
    ref[1, REF_YAW], ref[1, REF_SIN_YAW], ref[1, REF_COS_YAW] = yaw_d, math.sin(yaw_d), math.cos(yaw_d)
    mem = np.zeros(N_MEM)
    if rng.random() < 0.8:  # prior integrals within and beyond their ranges, a prior rate
        mem[M_MEL_POS_I:M_MEL_POS_I + 3] = rng.uniform(-1.3, 1.3, 3) * np.asarray(gains.i_range)
        mem[M_MEL_ATT_I:M_MEL_ATT_I + 3] = rng.uniform(-1.3, 1.3, 3) * np.asarray(gains.i_range_m)
        mem[M_MEL_PREV_OMEGA:M_MEL_PREV_OMEGA + 3] = w + rng.normal(scale=0.5, size=3)
    s = (*p, *v, *q, *w)
    return ref, s, mem


def _state_kwargs(gains: MellingerGains, veh: np.ndarray) -> dict:
    return dict(mass=gains.mass, kp=np.array(gains.kp), kd=np.array(gains.kd), ki=np.array(gains.ki),
                gravity_vec=np.array([0.0, 0.0, -veh[P_G]]), mass_thrust=gains.mass_thrust,
                int_err_max=np.array(gains.i_range), thrust_max=veh[P_FMAX], pwm_max=veh[P_PWM_MAX])


def _att_kwargs(gains: MellingerGains, veh: np.ndarray) -> dict:
    return dict(kR=np.array(gains.kr), kw=np.array(gains.kw), ki_m=np.array(gains.ki_m),
                kd_omega=np.array(gains.kd_omega), int_err_max=np.array(gains.i_range_m),
                torque_pwm_max=np.array(gains.torque_pwm_max), thrust_max=veh[P_FMAX], pwm_min=veh[P_PWM_MIN],
                pwm_max=veh[P_PWM_MAX], L=veh[P_L], thrust2torque=veh[P_KAPPA],
                mixing_matrix=veh[P_MIX:P_MIX + 12].reshape(3, 4))


def _ft_kwargs(veh: np.ndarray) -> dict:
    return dict(thrust_min=veh[P_FMIN], thrust_max=veh[P_FMAX], L=veh[P_L],
                rpm2thrust=np.array([veh[P_A0], veh[P_A1], veh[P_A2]]), thrust2torque=veh[P_KAPPA],
                mixing_matrix=veh[P_MIX:P_MIX + 12].reshape(3, 4))


def _xyzw(s):
    return np.array([s[7], s[8], s[9], s[6]])


def _close(ours, truth, what):
    np.testing.assert_allclose(np.asarray(ours, dtype=float), np.asarray(truth, dtype=float), rtol=RTOL, atol=ATOL,
                               err_msg=what)


def _angles_close(ours, truth, what):
    d = (np.asarray(ours) - np.asarray(truth) + math.pi) % (2 * math.pi) - math.pi  # ±π are one angle
    np.testing.assert_allclose(d, 0.0, atol=RTOL * math.pi, err_msg=what)


def test_vehicle_parameters_of_the_truth_are_drone_models():
    """drone-controllers' vehicle constants (its params.toml) are drone-models' (what
    _packed_vehicle reads): the truth runs on the vehicle we pack."""
    for name in VEHICLES:
        veh, ft, a = _packed_vehicle(name), ForceTorqueParams.load(name), AttitudeParams.load(name)
        assert (ft.thrust_min, ft.thrust_max, ft.L, ft.thrust2torque) == (veh[P_FMIN], veh[P_FMAX], veh[P_L],
                                                                          veh[P_KAPPA])
        assert list(ft.rpm2thrust) == list(veh[P_A0:P_A2 + 1])
        assert (a.pwm_min, a.pwm_max) == (veh[P_PWM_MIN], veh[P_PWM_MAX])
        assert np.array_equal(ft.mixing_matrix, veh[P_MIX:P_MIX + 12].reshape(3, 4))


@pytest.mark.parametrize("name", VEHICLES)
def test_the_three_stages_equal_drone_controllers(name):
    """For N_SAMPLES seeded random cases (half near hover, half aggressive; half the vehicle's
    default gains, half random ones; prior integrals within and beyond their ranges):
    mellinger_outer = state2attitude (command and position integral), mellinger_inner =
    attitude2force_torque (wrench and attitude integral; on the outer's command and on a random
    one, zero and negative thrust included), mellinger_rotor_command = force_torque2rotor_vel."""
    rng = np.random.default_rng(sum(map(ord, name)))
    veh, base = _packed_vehicle(name), _truth_gains(name)
    n_sat = n_clip_pos = n_clip_att = 0
    for i in range(N_SAMPLES):
        gains = base if i % 2 == 0 else _random_gains(rng, base)
        g = gains.packed()
        ref, s, mem = _case(rng, gains)
        f_out, f_in = float(rng.choice([100.0, 250.0, 500.0])), float(rng.choice([500.0, 1000.0]))
        pos, vel, quat, w = np.array(s[0:3]), np.array(s[3:6]), _xyzw(s), np.array(s[10:13])
        dc_cmd = np.concatenate([ref[1, REF_POS:REF_POS + 9], [ref[1, REF_YAW]], np.zeros(3)])
        i_pos0 = mem[M_MEL_POS_I:M_MEL_POS_I + 3].copy()
        # ---- outer
        cmd = mellinger_outer(ref, 1, s, g, veh, None, mem, 1.0 / f_out)
        rpyt, i_pos = dc.state2attitude(pos, quat, vel, w, dc_cmd, ctrl_errors=(i_pos0,), ctrl_freq=f_out,
                                        **_state_kwargs(gains, veh))
        assert len(cmd) == 5 and cmd[4] == 0.0
        _close(cmd[0], rpyt[3], f"{name} #{i}: outer thrust")
        _angles_close(cmd[1:4], rpyt[:3], f"{name} #{i}: outer rpy")
        _close(mem[M_MEL_POS_I:M_MEL_POS_I + 3], i_pos, f"{name} #{i}: position integral")
        n_clip_pos += bool(np.any(np.abs(i_pos) == np.asarray(gains.i_range)))
        # ---- inner, on the outer's command and on a random one
        for use_outer in (True, False):
            if use_outer:
                c = cmd
            else:
                f = float(rng.choice([0.0, -0.05, rng.uniform(0.0, 0.8)], p=[0.1, 0.1, 0.8]))
                c = (f, *rng.uniform(-1.2, 1.2, 2), rng.uniform(-math.pi, math.pi), 0.0)
            i_att0 = mem[M_MEL_ATT_I:M_MEL_ATT_I + 3].copy()
            prev = mem[M_MEL_PREV_OMEGA:M_MEL_PREV_OMEGA + 3].copy()
            first = not prev.any()
            wrench = mellinger_inner(None, 0, c, s, g, veh, mem, 1.0 / f_in)
            f_des, tau, i_att = dc.attitude2force_torque(
                pos, quat, vel, w, np.array([c[1], c[2], c[3], c[0]]), prev_ang_vel=None if first else prev,
                ctrl_errors=(i_att0,), ctrl_freq=f_in, **_att_kwargs(gains, veh))
            _close(wrench[0], f_des[0], f"{name} #{i}: inner thrust")
            _close(wrench[1:], tau, f"{name} #{i}: inner torque")
            _close(mem[M_MEL_ATT_I:M_MEL_ATT_I + 3], i_att, f"{name} #{i}: attitude integral")
            assert tuple(mem[M_MEL_PREV_OMEGA:M_MEL_PREV_OMEGA + 3]) == s[10:13]
            n_clip_att += bool(np.any(np.abs(i_att) == np.asarray(gains.i_range_m)))
        # ---- rotors, on the inner's wrench and on a random one (zero thrust included)
        for wr in (wrench, (float(rng.choice([0.0, rng.uniform(0.0, 0.9)], p=[0.1, 0.9])),
                            *rng.normal(scale=3e-3, size=2), rng.normal(scale=1e-3))):
            thrusts, rpm, sat = mellinger_rotor_command(wr, veh)
            truth = dc.force_torque2rotor_vel(np.array([wr[0]]), np.array(wr[1:]), **_ft_kwargs(veh))
            _close(rpm, truth, f"{name} #{i}: rotor speeds")
            t = np.array(thrusts)
            _close(veh[P_A0] + veh[P_A1] * truth + veh[P_A2] * truth**2, t, f"{name} #{i}: rotor thrusts")
            assert np.all((t == 0) | ((t >= veh[P_FMIN]) & (t <= veh[P_FMAX])))
            n_sat += bool(sat)
    # the cases reach the clipping paths
    assert n_sat > 50 and n_clip_pos > 50 and n_clip_att > 50, (n_sat, n_clip_pos, n_clip_att)


def test_first_inner_update_takes_a_zero_previous_rate():
    """A zero memory is drone-controllers' first call (prev_ang_vel None: ω_prev = 0), so the D
    term is −kd_omega·ω/dt; the yaw rate has no D term."""
    veh, gains = _packed_vehicle("cf2x_L250"), MellingerGains(kr=(0, 0, 0), kw=(0, 0, 0), ki_m=(0, 0, 0))
    s = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.01, -0.02, 5.0)
    mem = np.zeros(N_MEM)
    cmd = (0.3, 0.0, 0.0, 0.0, 0.0)
    wrench = mellinger_inner(None, 0, cmd, s, gains.packed(), veh, mem, 0.002)
    truth = dc.attitude2force_torque(np.zeros(3), _xyzw(s), np.zeros(3), np.array(s[10:13]),
                                     np.array([0.0, 0.0, 0.0, 0.3]), ctrl_freq=500, **_att_kwargs(gains, veh))
    _close(wrench[1:], truth[1], "first update")
    assert wrench[3] == 0.0  # no yaw torque: kw = ki_m = 0 and no D on yaw
    again = mellinger_inner(None, 0, cmd, s, gains.packed(), veh, mem, 0.002)  # ω unchanged: D term 0
    np.testing.assert_allclose(again[1:], 0.0, atol=1e-15)


def test_integrals_accumulate_and_clip():
    """The position integral grows by e_p·dt up to ±i_range; the attitude integral by −e_R·dt up
    to ±i_range_m (here e_R from a yaw error)."""
    veh, gains = _packed_vehicle("cf2x_L250"), MellingerGains()
    ref = np.zeros((1, REF_COLS))
    ref[0, REF_POS:REF_POS + 3] = (1.0, -2.0, 0.5)
    ref[0, REF_COS_YAW] = 1.0
    s = (0.0,) * 6 + (1.0, 0.0, 0.0, 0.0) + (0.0,) * 3
    mem = np.zeros(N_MEM)
    mellinger_outer(ref, 0, s, gains.packed(), veh, None, mem, 0.01)
    np.testing.assert_allclose(mem[0:3], (0.01, -0.02, 0.005), rtol=1e-15)
    for _ in range(1000):
        mellinger_outer(ref, 0, s, gains.packed(), veh, None, mem, 0.01)
    assert tuple(mem[0:3]) == (2.0, -2.0, 0.4)
    cmd = (0.3, 0.0, 0.0, 0.3, 0.0)  # yaw 0.3 rad wanted, at yaw 0: e_R,z = −2 sin 0.3
    mellinger_inner(None, 0, cmd, s, gains.packed(), veh, mem, 0.002)
    np.testing.assert_allclose(mem[3:6], (0.0, 0.0, 2 * math.sin(0.3) * 0.002), atol=1e-15)
    small = MellingerGains(i_range_m=(1.0, 1.0, 0.001))
    mellinger_inner(None, 0, cmd, s, small.packed(), veh, mem, 0.002)
    assert mem[5] == 0.001


def test_rpy_closed_forms_match_scipy():
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(3)
    for _ in range(200):
        rpy = rng.uniform(-math.pi, math.pi, 3) * (1.0, 0.5, 1.0)
        r = rot_from_rpy_xyz(*rpy)
        np.testing.assert_allclose(np.array(r).reshape(3, 3), Rotation.from_euler("xyz", rpy).as_matrix(),
                                   atol=1e-15)
        np.testing.assert_allclose(rpy_xyz_from_rot(r), rpy, atol=1e-13)


# ---- the gains record -------------------------------------------------------------------------------


def test_presets_are_the_firmware_defaults_and_differ_from_drone_controllers_in_kd_z_only():
    spec = REGISTRY["mellinger"]
    assert spec.presets == ("firmware-cf2x_L250", "firmware-cf2x_P250", "firmware-cf2x_T350", "firmware-cf21B_500")
    for name in VEHICLES:
        ours, truth = MellingerGains.preset(f"firmware-{name}"), _truth_gains(name)
        assert ours.kd == (0.2, 0.2, 0.4) and truth.kd == (0.2, 0.2, 0.5)
        assert ours == MellingerGains(**{**truth.__dict__, "kd": (0.2, 0.2, 0.4)})
    assert MellingerGains.preset() == MellingerGains()


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"kp": (1.0, 2.0)}, "gains.mellinger.kp: expected 3 numbers, got 2"),
    ({"kr": (1.0, -2.0, 3.0)}, r"gains.mellinger.kr\[1\]: must be >= 0, got -2.0"),
    ({"i_range_m": (1.0, math.nan, 3.0)}, r"gains.mellinger.i_range_m\[1\]: must be finite"),
    ({"mass": -0.03}, "gains.mellinger.mass: must be > 0, got -0.03"),
    ({"mass_thrust": "lots"}, "gains.mellinger.mass_thrust: expected a number"),
    ({"mass": True}, "gains.mellinger.mass: expected a number"),
])
def test_validation_names_the_field(kwargs, message):
    with pytest.raises(FieldError, match=message):
        MellingerGains(**kwargs)


def test_gains_file_round_trip_and_no_linear_analysis():
    g = MellingerGains.preset("firmware-cf21B_500")
    assert gains_from_toml(gains_to_toml(g)) == g
    import quadsim as q
    from quadsim.analysis import analyze

    with pytest.raises(ValueError, match="no linear analysis for controller 'mellinger'"):
        analyze(q.Scenario(gains=g, vehicle=q.Vehicle.preset("cf21B_500")))
    with pytest.raises(ValueError, match="vehicle: the Mellinger controller needs an identified Crazyflie"):
        q.Scenario(gains=g)


# ---- the firmware export ------------------------------------------------------------------------------

# controller_mellinger.c PARAM_GROUP ctrlMel (l. 359-436): every entry PARAM_FLOAT
FIRMWARE_NAMES = ("kp_xy", "kd_xy", "ki_xy", "i_range_xy", "kp_z", "kd_z", "ki_z", "i_range_z", "mass", "massThrust",
                  "kR_xy", "kR_z", "kw_xy", "kw_z", "ki_m_xy", "ki_m_z", "kd_omega_rp", "i_range_m_xy",
                  "i_range_m_z")


def test_firmware_params_are_the_ctrlMel_group():
    g = MellingerGains(kp=(0.5, 0.5, 1.5), kr=(71000.0, 71000.0, 61000.0), mass=0.031)
    p = firmware_params(g, "cf2x_L250")
    assert tuple(CTRL_MEL_PARAMS) == FIRMWARE_NAMES
    assert tuple(p["firmware_params"]["ctrlMel"]) == FIRMWARE_NAMES
    assert p["firmware_params"]["stabilizer"] == {"controller": MELLINGER_CONTROLLER} and MELLINGER_CONTROLLER == 2
    mel = p["firmware_params"]["ctrlMel"]
    assert (mel["kp_xy"], mel["kp_z"], mel["kR_xy"], mel["kR_z"], mel["mass"]) == (0.5, 1.5, 71000.0, 61000.0, 0.031)
    assert (mel["kd_z"], mel["massThrust"], mel["kd_omega_rp"], mel["i_range_m_z"]) == (0.4, 132000.0, 200.0, 1500.0)
    for name, (field, idx) in CTRL_MEL_PARAMS.items():
        assert mel[name] == (getattr(g, field) if idx is None else getattr(g, field)[idx])


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"kp": (0.4, 0.5, 1.25)}, r"gains.mellinger.kp: the firmware's kp_xy is one gain for x and y"),
    ({"kr": (7e4, 6e4, 6e4)}, r"gains.mellinger.kr: the firmware's kR_xy is one gain for roll and pitch"),
    ({"kd_omega": (200.0, 200.0, 5.0)}, r"gains.mellinger.kd_omega\[2\]: the firmware has no yaw D term"),
    ({"torque_pwm_max": (3e4, 3e4, 3e4)}, r"gains.mellinger.torque_pwm_max: the firmware's is fixed"),
])
def test_firmware_export_refuses_what_the_firmware_cannot_hold(kwargs, message):
    with pytest.raises(FieldError, match=message):
        firmware_params(MellingerGains(**kwargs))


def test_crazyswarm2_yaml_parses_to_the_params():
    g = MellingerGains.preset("firmware-cf2x_T350")
    for vehicle, scope in ((None, ("all",)), ("cf2x_T350", ("robot_types", "cf2x_T350"))):
        p = firmware_params(g, vehicle)
        doc = yaml.safe_load(crazyswarm2_yaml(p))
        block = doc
        for key in scope:
            block = block[key]
        fw = block["firmware_params"]
        assert set(fw) == {"ctrlMel", "stabilizer"} and fw["stabilizer"] == {"controller": 2}
        assert tuple(fw["ctrlMel"]) == FIRMWARE_NAMES
        assert all(type(x) is float for x in fw["ctrlMel"].values())
        assert fw["ctrlMel"] == p["firmware_params"]["ctrlMel"]
    assert yaml.safe_load(crazyswarm2_yaml(firmware_params(g)))["fileversion"] == 3


def test_cflib_script_compiles_and_sets_every_parameter():
    p = firmware_params(MellingerGains.preset("firmware-cf21B_500"))
    text = cflib_script(p)
    compile(text, "set_mellinger.py", "exec")
    tree = ast.parse(text)
    params = next(ast.literal_eval(n.value) for n in tree.body
                  if isinstance(n, ast.Assign) and getattr(n.targets[0], "id", "") == "PARAMS")
    want = [(f"ctrlMel.{k}", v) for k, v in p["firmware_params"]["ctrlMel"].items()] + [("stabilizer.controller", 2)]
    assert params == want  # every gain, then the controller switch
    assert "cf.param.set_value(name, value)" in text


@pytest.mark.parametrize("fmt", ["crazyswarm2", "cflib"])
def test_cli_writes_the_export(tmp_path, capsys, fmt):
    gains = tmp_path / "mel.toml"
    gains.write_text(gains_to_toml(MellingerGains.preset("firmware-cf2x_P250")), encoding="utf-8")
    out = tmp_path / ("out.yaml" if fmt == "crazyswarm2" else "out.py")
    assert main(["firmware-params", "--gains", str(gains), "--format", fmt, "--out", str(out)]) == 0
    text = out.read_text(encoding="utf-8")
    if fmt == "crazyswarm2":
        assert tuple(yaml.safe_load(text)["all"]["firmware_params"]["ctrlMel"]) == FIRMWARE_NAMES
    else:
        compile(text, str(out), "exec")
    assert main(["firmware-params", "--gains", str(gains)]) == 0  # default: crazyswarm2 on stdout
    assert "ctrlMel:" in capsys.readouterr().out


@pytest.mark.parametrize(("text", "message"), [
    ('controller = "mellinger"\n[mellinger]\nkp = [0.4, -1, 1.25]\n', "gains.mellinger.kp[1]: must be >= 0"),
    ('controller = "mellinger"\n[mellinger]\nkp = [0.4, 0.5, 1.25]\n', "gains.mellinger.kp: the firmware's kp_xy"),
    ('controller = "pd"\n', "gains: the firmware parameters are for a mellinger or pid gains file, got pd"),
])
def test_cli_bad_gains_file_exits_2_with_one_line(tmp_path, capsys, text, message):
    path = tmp_path / "bad.toml"
    path.write_text(text, encoding="utf-8")
    assert main(["firmware-params", "--gains", str(path), "--out", str(tmp_path / "x.yaml")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err, err
    assert not (tmp_path / "x.yaml").exists()


@pytest.mark.parametrize("name", VEHICLES)
def test_the_firmware_gains_fly_each_identified_crazyflie(name):
    """Closed loop, the firmware's default gains on their own Crazyflie at the firmware's 500 Hz,
    the circle helix: bounded (tracking error under 12 cm), no rotor at a limit in any sample. The
    three 2.x reach the goal. The 2.1 Brushless stays 8 cm from the goal until the 30 s timeout
    (with the controller mass set to the vehicle's, 11 cm): the test states that rather than hides
    it; its cause is not identified here."""
    vehicle = q.Vehicle.preset(name)
    spec = REGISTRY["mellinger"]
    sc = q.Scenario(trajectory=q.CircleHelix(), gains=spec.preset_for(vehicle), vehicle=vehicle,
                    config=q.SimConfig(outer_rate_hz=spec.rates_hz[0], inner_rate_hz=spec.rates_hz[1]))
    m = q.simulate(sc).metrics
    assert m.rotor_limit_fraction == 0.0 and m.max_error_m < 0.12, (m.status, m.max_error_m)
    assert m.status == ("timeout" if name == "cf21B_500" else "reached_goal")
    if name == "cf21B_500":
        assert m.final_error_m < 0.1
