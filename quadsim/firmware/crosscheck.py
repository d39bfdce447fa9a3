"""Firmware in the loop: a scenario flown with the firmware's compiled controller on quadsim's plant,
beside the same scenario flown by the kernel's port of that controller.

The firmware is stepped from Python at every physics step, as the firmware's 1 kHz stabilizer
tick (the physics must run at 1 kHz: tick k is physics step k; the controller gates its own loops
by the tick, RATE_DO_EXECUTE). It reads what the port reads, in its own units (`firmware_inputs`:
state_t's attitude in degrees with the pitch negated, as kalman_core.c externalises it, the gyro in
deg/s, the setpoint in the high-level commander's full-state mode). Its motor commands [PWM] are
forces f_i = m_i/65535·f_max, turned into the wrench and the identified rotors' speeds by the
kernel's own mixer and stepped by its RK4, exactly the kernel's path after the law.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from quadsim.firmware.build import Build, Firmware, build, platform_of
from quadsim.kernel.dynamics import mix_identified, rk4_identified
from quadsim.kernel.layout import P_FMAX, REF_ACC, REF_POS, REF_VEL, REF_YAW
from quadsim.kernel.mellinger_law import motor_wrench
from quadsim.kernel.pid_law import euler_legacy_deg
from quadsim.model._validate import FieldError
from quadsim.model.controllers import REGISTRY
from quadsim.model.scenario import Scenario
from quadsim.model.vehicles import name_of
from quadsim.simulation.packing import reference_table
from quadsim.simulation.simulate import simulate

DEG = 180.0 / math.pi


def firmware_inputs(ref_row: np.ndarray, s) -> np.ndarray:
    """The 26 inputs of the firmware shim (shim.c) for a reference row and a measurement s (13:
    p, v, q_wb (w, x, y, z), ω_b [rad/s])."""
    roll, pitch, yaw = euler_legacy_deg(s[6], s[7], s[8], s[9])
    return np.array([*ref_row[REF_POS:REF_POS + 3], *ref_row[REF_VEL:REF_VEL + 3], *ref_row[REF_ACC:REF_ACC + 3],
                     ref_row[REF_YAW] * DEG, *s[:10], roll, pitch, yaw, s[10] * DEG, s[11] * DEG, s[12] * DEG])


def _check(scenario: Scenario) -> str:
    name = scenario.gains.name
    if name not in ("pid", "mellinger"):
        raise FieldError("controller", f"the firmware in the loop flies pid or mellinger, not {name!r}")
    vehicle = name_of(scenario.vehicle)
    preset = REGISTRY[name].own_preset(vehicle)
    if vehicle is None or preset is None or scenario.gains != REGISTRY[name].preset(preset):
        raise FieldError("gains", f"the firmware flies the defaults compiled into it: use the {name} preset "
                         f"firmware-<vehicle> of a catalogue Crazyflie (got other gains or vehicle)")
    cfg = scenario.config
    if abs(cfg.physics_rate_hz - 1000.0) > 1e-9:
        raise FieldError("config.physics_rate_hz",
                         f"the firmware ticks at 1 kHz: fly at 1000 Hz, got {cfg.physics_rate_hz}")
    if not scenario.disturbance.calm:
        raise FieldError("disturbance", "the crosscheck flies calm air (the firmware reads the true state)")
    return vehicle


def fly_firmware(scenario: Scenario, built: Build, n_steps: int) -> np.ndarray:
    """The positions (n_samples, 3) [m] of the scenario flown for n_steps physics steps with the
    firmware's controller in `built`, at the scenario's sample times (every config.sample_s)."""
    fw = Firmware(built, scenario.gains.name)
    veh = scenario.vehicle.packed()
    ref = reference_table(scenario.trajectory, scenario.config)
    x = tuple(float(v) for v in scenario.initial_state())
    per_sample = scenario.config.steps_per_sample
    dt = scenario.config.dt_s
    out = []
    calm = (0.0, 0.0, 0.0)
    for k in range(n_steps):
        if k % per_sample == 0:
            out.append(x[:3])
        o = fw.step(k, firmware_inputs(ref[k], x[:13]))
        f = o[4:8] * (veh[P_FMAX] / 65535.0)  # the motor commands [PWM] as thrust, as pid_inner reads them
        _, omega_des, _ = mix_identified(motor_wrench(f[0], f[1], f[2], f[3], veh), veh)
        x = rk4_identified(x, omega_des, veh, dt, calm)
    if n_steps % per_sample == 0:
        out.append(x[:3])
    return np.array(out)


@dataclass(frozen=True)
class CrossCheck:
    """The firmware's controller against the kernel's port over one flight.

    Attributes
    ----------
    max_diff_m : float
        The largest distance between the two flights' positions at the sample times [m].
    at_s : float
        When it occurred [s].
    t_s : (N,) ndarray
        The sample times [s].
    port_m, firmware_m : (N, 3) ndarray
        The positions flown by the port and by the firmware [m].
    commit, platform : str
        The firmware commit and platform built.
    """

    max_diff_m: float
    at_s: float
    t_s: np.ndarray
    port_m: np.ndarray
    firmware_m: np.ndarray
    commit: str
    platform: str


def crosscheck(scenario: Scenario, firmware, *, cache=None) -> CrossCheck:
    """Fly `scenario` with the kernel's port and with the firmware's own controller (built from the
    checkout `firmware`, a path, or a `Build`) on the same plant; compare the positions.

    The scenario must fly the firmware's defaults of its vehicle (the `firmware-<vehicle>` preset of
    pid or mellinger), at 1 kHz physics, in calm air; the port's flight sets the length of both.

    Raises
    ------
    ValueError
        A FieldError naming controller, gains, config.physics_rate_hz or disturbance; or naming
        firmware when the checkout cannot be built.
    """
    vehicle = _check(scenario)
    built = firmware if isinstance(firmware, Build) else build(firmware, platform_of(vehicle), cache=cache)
    port = simulate(scenario)
    n_steps = int(round(port.metrics.flight_time_s / scenario.config.dt_s))
    fw = fly_firmware(scenario, built, n_steps)
    n = min(len(fw), len(port.t_s))
    d = np.linalg.norm(fw[:n] - port.pos_m[:n], axis=1)
    i = int(np.argmax(d))
    return CrossCheck(float(d[i]), float(port.t_s[i]), port.t_s[:n], port.pos_m[:n], fw[:n], built.commit,
                      built.platform)
