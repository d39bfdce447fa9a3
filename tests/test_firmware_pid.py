"""The firmware PID cascade as a controller of quadsim: its defaults are the firmware's, it flies the
Crazyflies, its firmware parameters go out and come back bit for bit, and, where a firmware checkout
is at hand, the firmware's own compiled controller on quadsim's plant flies what the port flies.

The step-by-step truth (the firmware's C code on recorded inputs) is tests/test_firmware_vectors.py;
here the closed loop. The crosscheck needs a crazyflie-firmware checkout: $QUADSIM_FIRMWARE, else
the mirror this project's machines keep; without one it is skipped (CI has none, and needs none:
the vectors hold the firmware's outputs).
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import quadsim as q
from quadsim.files.firmware import crazyswarm2_yaml, firmware_params, read_crazyswarm2_yaml
from quadsim.model.config import SimConfig
from quadsim.model.controllers import REGISTRY, FirmwarePIDGains, MellingerGains
from quadsim.model.trajectories import make_trajectory

CHECKOUT = os.environ.get("QUADSIM_FIRMWARE", "/work/.mirror/bitcraze+crazyflie-firmware/repo")
needs_checkout = pytest.mark.skipif(not (Path(CHECKOUT).exists() and shutil.which("gcc") and shutil.which("git")),
                                    reason="no crazyflie-firmware checkout ($QUADSIM_FIRMWARE), gcc and git")
PID_RATES = SimConfig(outer_rate_hz=100.0, inner_rate_hz=500.0, max_time_s=12.0)


def test_the_defaults_are_the_firmwares_per_platform():
    """platform_defaults_cf2.h and platform_defaults_cf21bl.h (firmware 2a18fc29), as docs/firmware.md cites them."""
    g = FirmwarePIDGains.preset("firmware-cf2x_L250")
    assert g == FirmwarePIDGains() == FirmwarePIDGains.preset("firmware-cf2x_T350")
    assert (g.rate_kp, g.rate_ki, g.rate_kd, g.rate_i_limit) == ((250, 250, 120), (500, 500, 16.7), (2.5, 2.5, 0),
                                                                 (33.3, 33.3, 166.7))
    assert (g.att_kp, g.att_ki, g.att_kd, g.att_i_limit) == ((6, 6, 6), (3, 3, 1), (0, 0, 0.35), (20, 20, 360))
    assert (g.vel_kp, g.vel_ki, g.pos_kp, g.pos_ki) == ((25, 25, 25), (1, 1, 15), (2, 2, 2), (0, 0, 0.5))
    assert (g.thrust_base, g.thrust_min, g.rp_limit, g.vel_max) == (36000, 20000, (20, 20), (1, 1, 1))
    b = FirmwarePIDGains.preset("firmware-cf21B_500")
    assert (b.rate_kp, b.rate_ki, b.thrust_base) == ((200, 200, 120), (400, 400, 16.7), 30000)
    spec = REGISTRY["pid"]
    assert spec.rates_hz == (100.0, 500.0) and spec.preset_for(q.Vehicle.preset("cf21B_500")) == b
    assert not spec.flies(q.Vehicle()) and spec.flies(q.Vehicle.preset("cf2x_P250"))


@pytest.mark.parametrize("field, value, message", [
    ("thrust_base", 70000.0, "must be within [0, 65535]"),
    ("rate_kp", (250.0, -1.0, 120.0), "must be"),
    ("att_filter_hz", (300.0, 300.0, 300.0), "below 250 Hz"),
    ("pos_filter_hz", (60.0, 20.0, 20.0), "below 50 Hz"),
])
def test_bad_gains_are_refused_naming_the_field(field, value, message):
    with pytest.raises(ValueError, match=rf"gains\.pid\.{field}.*{re.escape(message)}"):
        FirmwarePIDGains(**{field: value})


def test_the_cold_start_sinks_until_the_z_integrator_carries_the_weight():
    """cf2x_L250 needs m·g/4 per motor, i.e. m·g/(4·f_max)·65535 = 42.7k PWM at hover, above thrust_base
    36000: the velocity loop's integral must make up the difference, so a hover from rest first sinks
    (~10 cm within the first second), overshoots as the integrals unwind (the position loop's z
    integral, ki 0.5, is slow) and settles where the rotors carry m·g."""
    v = q.Vehicle.preset("cf2x_L250")
    need = v.mass_kg * 9.81 / (4 * v.packed()[9]) * 65535.0
    assert 42000 < need < 43500 and need > FirmwarePIDGains().thrust_base
    r = q.simulate(q.Scenario(trajectory=make_trajectory("hover", duration_s=20.0), gains=FirmwarePIDGains(),
                              vehicle=v, config=SimConfig(outer_rate_hz=100.0, inner_rate_hz=500.0, max_time_s=25.0),
                              start_m=(0.0, 0.0, 1.0)))
    z = r.pos_m[:, 2]
    assert 0.05 < 1.0 - z.min() < 0.15 and r.t_s[z.argmin()] < 1.5, (z.min(), r.t_s[z.argmin()])
    assert 0.0 < z.max() - 1.0 < 0.03
    assert abs(z[-1] - 1.0) < 2e-3
    np.testing.assert_allclose(r.rotor_thrust_N[-1].sum(), v.mass_kg * 9.81, rtol=2e-3)


def test_firmware_params_go_out_and_come_back_bit_for_bit():
    for vehicle in ("cf2x_L250", "cf21B_500"):
        for g in (FirmwarePIDGains.preset(f"firmware-{vehicle}"),
                  FirmwarePIDGains.preset(f"firmware-{vehicle}").__class__(
                      pos_kp=(2.3, 2.3, 1.7), vel_ki=(0.7, 0.7, 12.5), rate_kd=(2.1, 2.2, 0.1),
                      att_filter_hz=(15.0,) * 3, rate_filter_hz=(30.0, 31.0, 32.0), thrust_base=41000.0)):
            text = crazyswarm2_yaml(firmware_params(g, vehicle))
            back = read_crazyswarm2_yaml(text, vehicle)
            assert back == g and np.array_equal(back.packed(), g.packed())
            assert "controller: 1  # PID" in text
    m = MellingerGains(kp=(0.5, 0.5, 1.3))
    assert read_crazyswarm2_yaml(crazyswarm2_yaml(firmware_params(m))) == m


@pytest.mark.parametrize("change, field", [
    (dict(vel_i_limit=(100.0, 5000.0, 5000.0)), "vel_i_limit"),
    (dict(att_filter_hz=(15.0, 15.0, 0.0)), "att_filter_hz"),
    (dict(rate_filter_hz=(30.0, 0.0, 30.0)), "rate_filter_hz"),
    (dict(thrust_base=36000.5), "thrust_base"),
    (dict(battery_v=3.7), "battery_v"),  # a build option (CONFIG_ENABLE_THRUST_BAT_COMPENSATED)
])
def test_the_export_refuses_what_no_firmware_parameter_holds(change, field):
    with pytest.raises(ValueError, match=rf"gains\.pid\.{field}"):
        firmware_params(FirmwarePIDGains(**change))


# ---- battery compensation --------------------------------------------------------------------------


def _firmware_compensated_command(i_thrust, supply_v, cubic, thrust_max):
    """motors.c's motorsCompensateBatteryVoltage, as the firmware writes it (Cardano's inversion of
    the voltage-to-thrust cubic): the PWM command that makes the thrust i_thrust/65535·THRUST_MAX."""
    c0, c1, c2, c3 = cubic
    thrust = i_thrust / 65535.0 * thrust_max
    p = -c2 / (3 * c3)
    qq = p**3 + (c2 * c1 - 3 * c3 * (c0 - thrust)) / (6 * c3 * c3)
    r = c1 / (3 * c3)
    qrp = np.sqrt(qq * qq + (r - p * p) ** 3)
    v = np.cbrt(qq + qrp) + np.cbrt(qq - qrp) + p
    return 65535.0 * v / supply_v


@pytest.mark.parametrize("vehicle", ["cf2x_L250", "cf2x_P250", "cf2x_T350", "cf21B_500"])
def test_an_uncompensated_motor_makes_what_the_firmwares_compensation_inverts(vehicle):
    """Without compensation a motor makes the cubic of battery·command/65535 volts (the kernel's
    motor_thrust). Fed the command that the firmware's own compensation computes for a thrust,
    it makes that thrust: the kernel's forward cubic against motors.c's closed-form inverse."""
    from quadsim.kernel.pid_law import motor_thrust

    v = q.Vehicle.preset(vehicle)
    g = FirmwarePIDGains(battery_v=3.7)
    packed = g.packed(v)
    f_max = v.rotor_thrust_limits_N[1]
    for i_thrust in (12000.0, 30000.0, 42000.0, 50000.0):
        cmd = _firmware_compensated_command(i_thrust, 3.7, g.motor_cubic(v), f_max)
        assert 0.0 < cmd < 65535.0
        assert motor_thrust(cmd, 3.7, packed) == pytest.approx(i_thrust / 65535.0 * f_max, rel=1e-12)


def test_without_compensation_the_cold_start_sink_follows_the_battery():
    """The 2.x thrust base 36000 is near an uncompensated cf2x_L250's hover command on a full
    battery (38.4k PWM at 4.2 V; compensated 42.7k; 53.7k at 3.0 V): from rest it sinks least on a
    full battery and most on an empty one, as deep as the linear model of the same build says
    (within 10 %: the cubic's curvature over the transient and the rotors' unequal spin-up and
    spin-down rates are what it linearises)."""
    from quadsim.analysis.firmware_pid import step_response

    v = q.Vehicle.preset("cf2x_L250")
    sinks = {}
    for battery in (4.2, 0.0, 3.0):
        sc = q.Scenario(trajectory=make_trajectory("hover", duration_s=5.0), gains=FirmwarePIDGains(battery_v=battery),
                        vehicle=v, config=PID_RATES, start_m=(0.0, 0.0, 1.0))
        sinks[battery] = 1.0 - q.simulate(sc).pos_m[:, 2].min()
        _, lin = step_response(sc, (0.0, 0.0, 0.0), 5.0)
        assert sinks[battery] == pytest.approx(-lin[:, 2].min(), rel=0.10), battery
    assert 0.0 < sinks[4.2] < 0.5 * sinks[0.0] < sinks[0.0] < 0.5 * sinks[3.0]


def test_an_uncompensated_build_needs_a_voltage_and_a_motor_fit():
    with pytest.raises(ValueError, match=r"gains\.pid\.battery_v: must be 0 \(battery-compensated\) or within"):
        FirmwarePIDGains(battery_v=1.5)
    with pytest.raises(ValueError, match=r"gains\.pid\.battery_v: an uncompensated build needs"):
        FirmwarePIDGains(battery_v=3.7).packed(q.Vehicle.preset("cf2x_L250").with_errors(mass_pct=5.0))
    assert FirmwarePIDGains().motor_cubic(None) == (0.0, 0.0, 0.0, 0.0)


def test_a_parameter_the_firmware_has_not_is_refused_by_name():
    with pytest.raises(ValueError, match=r"posCtlPid\.xKq"):
        read_crazyswarm2_yaml("all:\n  firmware_params:\n    stabilizer: {controller: 1}\n    posCtlPid: {xKq: 1.0}\n")


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "quadsim", *args], capture_output=True, text=True, timeout=300)


def test_crosscheck_refuses_what_the_firmware_cannot_fly_with_one_line(tmp_path):
    p = _cli("crosscheck", "--firmware", str(tmp_path), "--controller", "pd")
    assert p.returncode == 2 and p.stderr.count("\n") == 1 and "controller" in p.stderr, p.stderr
    p = _cli("crosscheck", "--firmware", str(tmp_path / "nothing"))
    assert p.returncode == 2 and "firmware:" in p.stderr and "does not exist" in p.stderr, p.stderr
    p = _cli("crosscheck", "--firmware", str(tmp_path), "--preset", "firmware-cf21B_500")
    assert p.returncode == 2 and "gains" in p.stderr, p.stderr


@needs_checkout
@pytest.mark.parametrize("controller, trajectory, start", [
    ("pid", make_trajectory("circle", duration_s=10.0), None),
    ("pid", make_trajectory("hover", duration_s=5.0), (0.1, 0.1, 0.9)),
    ("pid", make_trajectory("step", from_m=(0.0, 0.0, 1.0), to_m=(0.5, 0.0, 1.0), duration_s=6.0), None),
    ("mellinger", make_trajectory("circle", duration_s=10.0), None),
])
def test_the_firmwares_own_controller_flies_what_the_port_flies(controller, trajectory, start):
    from quadsim.firmware import crosscheck

    spec = REGISTRY[controller]
    cfg = SimConfig(outer_rate_hz=spec.rates_hz[0], inner_rate_hz=spec.rates_hz[1], max_time_s=12.0)
    sc = q.Scenario(trajectory=trajectory, gains=spec.preset("firmware-cf2x_L250"),
                    vehicle=q.Vehicle.preset("cf2x_L250"), config=cfg, start_m=start)
    c = crosscheck(sc, CHECKOUT)
    assert c.commit.startswith("2a18fc29") and len(c.t_s) > 400
    assert c.max_diff_m <= 1e-4, (c.max_diff_m, c.at_s)
    assert np.ptp(c.port_m, axis=0).max() > 0.09  # it flew somewhere: the comparison means something
