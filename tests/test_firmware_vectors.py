"""The kernel's ports of the Crazyflie firmware's PID cascade, Mellinger and power distribution against
the firmware's own C code, step by step: tests/data/firmware_vectors.json was written by
`python scripts/firmware_vectors.py --firmware PATH` from the firmware commit it names (no firmware
source is kept here, and this test needs no checkout).

Tolerances, from float32 (the firmware) against float64 (the port) on the same float32 inputs:
- thrust [PWM]: a handful of float32 roundings of numbers of the order of the thrust, so 5 ulps
  relative (5·2⁻²⁴ ≈ 3e-7) and 1e-3 PWM absolute (measured: 6.4e-8 relative at most);
- the int16 roll, pitch, yaw commands: ±1, where the two values of a command fall on either side of
  an integer and truncate to neighbours (measured: ±1 on at most 4.6 % of the ticks, the yaw case);
- the motors [PWM]: ±4, trunc(T − r + p + y) of r = trunc(roll/2), p, y each ±1 and T within 1 PWM
  (measured: ±1 for the PID, ±2.9 for the Mellinger, whose port does not truncate its commands).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from quadsim import Vehicle
from quadsim.kernel import pid_law
from quadsim.kernel.laws import controller_inner, controller_outer
from quadsim.kernel.layout import (
    CTRL_MEL,
    N_MEM,
    P_FMAX,
    P_KAPPA,
    P_L,
    P_MIX,
    REF_ACC,
    REF_COLS,
    REF_COS_YAW,
    REF_POS,
    REF_SIN_YAW,
    REF_VEL,
    REF_YAW,
)
from quadsim.model.controllers import FirmwarePIDGains, MellingerGains

VECTORS = json.loads((Path(__file__).parent / "data" / "firmware_vectors.json").read_text())
REF_SLOTS = [REF_POS, REF_POS + 1, REF_POS + 2, REF_VEL, REF_VEL + 1, REF_VEL + 2, REF_ACC, REF_ACC + 1, REF_ACC + 2,
             REF_YAW]
THRUST_REL, THRUST_ABS, INT_TOL, MOTOR_TOL = 5 * 2.0 ** -24, 1e-3, 1.0, 4.0


def _case(name):
    c = VECTORS["cases"][name]
    n = len(c["s"])
    ref = np.zeros((n, REF_COLS))
    ref[:, REF_SLOTS] = np.array(c["ref"], dtype=np.float32).astype(float)
    ref[:, REF_SIN_YAW], ref[:, REF_COS_YAW] = np.sin(ref[:, REF_YAW]), np.cos(ref[:, REF_YAW])
    s = np.array(c["s"], dtype=np.float32).astype(float)
    vehicle = "cf21B_500" if c["platform"] == "cf21bl" else "cf2x_L250"
    return c, ref, s, np.array(c["out"]), vehicle


def test_the_vectors_name_their_firmware_commit_and_cover_the_cases():
    assert len(VECTORS["firmware_commit"]) == 40 and VECTORS["firmware_commit"].startswith("2a18fc29")
    out = {k: np.array(c["out"]) for k, c in VECTORS["cases"].items()}
    assert np.any(out["pid_cf2_saturation"][:, 8] == 1.0), "the cap never acted"
    assert np.any(np.abs(out["pid_cf2_saturation"][:, 1:4]) == 32767), "the rate commands never saturated"
    yaw = np.degrees(np.array([c[9] for c in VECTORS["cases"]["pid_cf2_yaw_wrap"]["ref"]]))
    assert yaw.min() < -170, "the yaw case's setpoint is not across ±180° from its state"


@pytest.mark.parametrize("name", [k for k, c in VECTORS["cases"].items() if c["controller"] == "pid"])
def test_the_pid_port_follows_the_firmware_tick_by_tick(name):
    c, ref, s, out, vehicle = _case(name)
    gains = FirmwarePIDGains.preset(f"firmware-{vehicle}").packed()
    veh = Vehicle.preset(vehicle).packed()
    mem, cmd = np.zeros(N_MEM), (0.0,) * 5
    got = np.zeros((len(s), 8))
    for k in range(len(s)):  # the firmware's gating: position at tick % 10 == 0, attitude at tick % 2 == 0
        m = tuple(s[k])
        if k % 10 == 0:
            cmd = pid_law.pid_outer(ref, k, m, gains, veh, cmd, mem, 0.01)
        if k % 2 == 0:
            control = pid_law.pid_control(ref, k, cmd, m, gains, mem, 0.002)
            motors = pid_law.legacy_motors(*control)
        got[k, :4], got[k, 4:] = control, motors
    np.testing.assert_allclose(got[:, 0], out[:, 0], rtol=THRUST_REL, atol=THRUST_ABS)
    d = np.abs(got[:, 1:4] - out[:, 1:4])
    assert d.max() <= INT_TOL and (d > 0).mean() < 0.1, (d.max(), (d > 0).mean())
    assert np.abs(got[:, 4:] - out[:, 4:8]).max() <= MOTOR_TOL


def test_the_mellinger_port_follows_the_firmware_tick_by_tick():
    c, ref, s, out, vehicle = _case("mellinger_cf2_steps")
    gains = MellingerGains.preset(f"firmware-{vehicle}").packed()
    veh = Vehicle.preset(vehicle).packed()
    mix = veh[P_MIX:P_MIX + 12].reshape(3, 4)
    mem, cmd = np.zeros(N_MEM), (0.0,) * 5
    thrust, motors = np.zeros(len(s)), np.zeros((len(s), 4))
    for k in range(0, len(s), 2):  # the firmware computes at 500 Hz and holds its output between
        m = tuple(s[k])
        cmd = controller_outer(CTRL_MEL, ref, k, m, gains, veh, cmd, mem, 0.002)
        w = controller_inner(CTRL_MEL, ref, k, cmd, m, gains, veh, mem, 0.002)
        f = (w[0] + (w[1] / veh[P_L]) * mix[0] + (w[2] / veh[P_L]) * mix[1] + (w[3] / veh[P_KAPPA]) * mix[2]) / 4.0
        thrust[k:k + 2] = cmd[0] / (4.0 * veh[P_FMAX]) * 65535.0  # the port's F in N, read back in PWM
        motors[k:k + 2] = f / veh[P_FMAX] * 65535.0
    np.testing.assert_allclose(thrust, out[:, 0], rtol=THRUST_REL, atol=THRUST_ABS)
    # the port clips each motor to drone-controllers' PWM range [7000, 65535] (the firmware: to [0, 65535],
    # after lowering all four by the excess): compare where the firmware's motors are inside it, uncapped
    inside = np.all((out[:, 4:8] > 7000) & (out[:, 4:8] < 65535), axis=1) & (out[:, 8] == 0)
    assert inside.mean() > 0.3
    assert np.abs(motors[inside] - out[inside, 4:8]).max() <= MOTOR_TOL


def test_the_power_distribution_and_its_cap_equal_the_firmware():
    rows = np.array(VECTORS["power"]["in"], dtype=np.float32).astype(float)
    want = np.array(VECTORS["power"]["out"])
    for r, w in zip(rows, want, strict=True):
        got = pid_law.legacy_motors(r[0], r[1], r[2], r[3])  # yaw as control_t holds it
        assert np.array_equal(got, w[:4]), (r, got, w)
    assert want[:, 4].sum() >= 3 and (want[:, :4] == 0).any()  # the cap and the idle floor both acted
