"""The vehicle catalogue: named vehicles with the source of every number (`quadsim vehicles`).

- `report`: the course simulator's Crazyflie 2.0 of the report (the default vehicle; the
  report's table stays exact with it).
- `cf2x_L250`, `cf2x_P250`, `cf2x_T350`: a Crazyflie 2.x with the L250, P250 or T350
  propeller/motor set; `cf21B_500`: the Crazyflie 2.1 Brushless with 500 propellers. Parameters
  identified from flight data by the Learning Systems and Robotics Lab (utiasDSL), as published in
  the drone-models package 0.1.0 (MIT licence), `drone_models/data/params.toml`: mass, inertia J,
  moment arm L, rpm→thrust and rpm→torque polynomials, thrust→torque ratio, rotor dynamics
  coefficients (spin-up k1, k2; spin-down k1, k2), the "x" mixing matrix, the drag matrix (from
  its so_rpy_rotor_drag fit; drone-models writes it negative, here the coefficients are positive
  in f = -R·D·Rᵀ·v), per-motor thrust limits, the PWM range and the propeller inertia. Taken as
  they are published, including the entries its file marks TODO (the 2.x inertia is the L250's,
  the T350's propeller inertia is the B500's).
- `rotorpy_crazyflie`: RotorPy 3.0.0's Crazyflie (`rotorpy/vehicles/crazyflie_params.py`, after
  Förster 2015 and Eschmann et al. 2024): mass, inertia, arm 43 mm in "x" layout (rotor 1 front
  left, numbered clockwise seen from above, directions +1, -1, +1, -1), k_eta and k_m (per
  (rad/s)², here per rpm²), the motor time constant τ_m = 72 ms (spin-up and spin-down 1/τ_m),
  rotor speeds 0-2500 rad/s (thrust 0-0.144 N). RotorPy's rotor drag, induced inflow and
  flapping terms (k_d, k_z, k_flap) are not modelled here; its parasitic drag is 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from quadsim.model.fields import fields_dict
from quadsim.model.registry import Registry
from quadsim.model.vehicle import CATALOGUE, Vehicle

RPM_PER_RAD_S = 60.0 / (2.0 * math.pi)


@dataclass(frozen=True)
class VehicleEntry:
    """A named vehicle: the record, a one-line title and where its numbers come from."""

    vehicle: Vehicle
    title: str
    source: str


VEHICLES: Registry[VehicleEntry] = CATALOGUE  # Vehicle.preset reads it

DRONE_MODELS = "drone-models 0.1.0 (utiasDSL, MIT), drone_models/data/params.toml [{}]"
X_MIXING = ((-1.0, -1.0, 1.0, 1.0), (-1.0, 1.0, 1.0, -1.0), (-1.0, 1.0, -1.0, 1.0))  # drone-models' mixing_matrix


def _identified(*, mass, J, L, rpm2thrust, rpm2torque, thrust2torque, rotor_dyn_coef, drag, thrust_min,
                thrust_max, prop_inertia, mixing=X_MIXING, pwm=(7000.0, 65535.0), g=9.81) -> Vehicle:
    quarter = mass * g / 4.0
    return Vehicle(mass_kg=mass, gravity_mps2=g, inertia_kgm2=J, arm_length_m=L, k_f=rpm2thrust[2],
                   k_m=rpm2torque[2], thrust_min_frac=thrust_min / quarter, thrust_max_frac=thrust_max / quarter,
                   drag_Nspm=drag, rotor_model="identified", mixing=mixing, thrust_poly=tuple(rpm2thrust),
                   torque_poly=tuple(rpm2torque), rotor_dynamics=tuple(rotor_dyn_coef),
                   prop_inertia_kgm2=prop_inertia, thrust_to_torque_m=thrust2torque, pwm_range=pwm)


VEHICLES.register("report", VehicleEntry(
    Vehicle(), "the course simulator's Crazyflie 2.0 (the report's vehicle; instant motors)",
    "the course simulator's parameters, as the report flies them (docs/internals.md §1.1)"))

VEHICLES.register("cf2x_L250", VehicleEntry(_identified(
    mass=0.0319, J=(16.8e-6, 16.8e-6, 29.8e-6), L=0.03253,
    rpm2thrust=(0.0, -5.382196214637237e-7, 2.4582929831265485e-10),
    rpm2torque=(0.0, 1.410454111996297e-9, 1.4592584373980652e-12), thrust2torque=0.007350862856566459,
    rotor_dyn_coef=(7.355623702172756, 0.0, 0.0, 0.00024443862952110715),
    drag=(0.01471782, 0.01471782, 0.01277641), thrust_min=0.012817578393224994, thrust_max=0.12,
    prop_inertia=34.52e-9), "Crazyflie 2.x, L250 propellers (31.9 g)", DRONE_MODELS.format("cf2x_L250")))

VEHICLES.register("cf2x_P250", VehicleEntry(_identified(
    mass=0.0318, J=(16.8e-6, 16.8e-6, 29.8e-6), L=0.03253,
    rpm2thrust=(0.0, -3.6200226530383495e-7, 1.6060924304100328e-10),
    rpm2torque=(0.0, -2.2665265829562245e-9, 1.1149485566919186e-12), thrust2torque=0.0069928948992470565,
    rotor_dyn_coef=(5.172596691828673, 8.14774234381285e-5, 0.0, 0.0002095253491455741),
    drag=(0.01351483, 0.01351483, 0.01677452), thrust_min=0.012817578393224994, thrust_max=0.12,
    prop_inertia=26.97e-9), "Crazyflie 2.x, P250 propellers (31.8 g)", DRONE_MODELS.format("cf2x_P250")))

VEHICLES.register("cf2x_T350", VehicleEntry(_identified(
    mass=0.0379, J=(16.8e-6, 16.8e-6, 29.8e-6), L=0.03253,
    rpm2thrust=(0.0, -7.167227176573658e-7, 2.9401303690194613e-10),
    rpm2torque=(0.0, 5.815894847811497e-10, 1.331813874166509e-12), thrust2torque=0.005355990836477486,
    rotor_dyn_coef=(11.374753209400291, 0.0, 0.0, 0.00037867688499079635),
    drag=(0.01556697, 0.01556697, 0.02191672), thrust_min=0.01922636758983749, thrust_max=0.18,
    prop_inertia=38.93e-9), "Crazyflie 2.x, T350 propellers (37.9 g)", DRONE_MODELS.format("cf2x_T350")))

VEHICLES.register("cf21B_500", VehicleEntry(_identified(
    mass=0.04338, J=(25e-6, 28e-6, 49e-6), L=0.035355,
    rpm2thrust=(0.0, -3.133427287299859e-7, 4.407354891648379e-10),
    rpm2torque=(0.0, 1.65886356219615e-9, 2.4693477924534137e-12), thrust2torque=0.00593893393599368,
    rotor_dyn_coef=(13.996001897562685, 0.00011093207920685363, 5.933168530682111, 0.00031951312393561264),
    drag=(0.02149163, 0.02149163, 0.02359736), thrust_min=0.02136263065537499, thrust_max=0.2,
    prop_inertia=38.93e-9), "Crazyflie 2.1 Brushless, 500 propellers (43.4 g)", DRONE_MODELS.format("cf21B_500")))

_K_ETA, _K_M, _TAU_M, _W_MAX = 2.3e-08, 7.8e-10, 0.072, 2500.0  # RotorPy: N/(rad/s)², N·m/(rad/s)², s, rad/s
_RAD_S_PER_RPM2 = (2.0 * math.pi / 60.0) ** 2
VEHICLES.register("rotorpy_crazyflie", VehicleEntry(_identified(
    mass=0.03, J=(1.43e-5, 1.43e-5, 2.89e-5), L=0.043 * 0.70710678118,
    rpm2thrust=(0.0, 0.0, _K_ETA * _RAD_S_PER_RPM2), rpm2torque=(0.0, 0.0, _K_M * _RAD_S_PER_RPM2),
    thrust2torque=_K_M / _K_ETA, rotor_dyn_coef=(1.0 / _TAU_M, 0.0, 1.0 / _TAU_M, 0.0), drag=(0.0, 0.0, 0.0),
    thrust_min=0.0, thrust_max=_K_ETA * _W_MAX ** 2, prop_inertia=0.0, pwm=(0.0, 0.0),
    # rotors at d(±1, ±1)/√2: 1 (+,+), 2 (+,-), 3 (-,-), 4 (-,+); yaw torque k_m·ω² times the direction
    mixing=((1.0, -1.0, -1.0, 1.0), (-1.0, -1.0, 1.0, 1.0), (1.0, -1.0, 1.0, -1.0))),
    "RotorPy's Crazyflie (τ_m = 72 ms motors)",
    "RotorPy 3.0.0, rotorpy/vehicles/crazyflie_params.py (after Förster 2015; Eschmann et al. 2024)"))


def name_of(vehicle: Vehicle) -> str | None:
    """The catalogue name of a vehicle equal to an entry, else None."""
    return next((name for name, e in VEHICLES.items() if e.vehicle == vehicle), None)


def vehicle_table() -> list[dict]:
    """Every catalogue entry as a JSON-ready dict: name, title, source, layout, hover rotor speed,
    the rotor rates at hover (`rotor_rates_at_hover`) and every Vehicle field (`quadsim vehicles --json`)."""
    return [{"name": name, "title": e.title, "source": e.source, "layout": e.vehicle.layout,
             "hover_rotor_speed_rpm": float(e.vehicle.rotor_speed_rpm(e.vehicle.hover_thrust_N / 4.0)),
             "rotor_rate_at_hover_per_s": rotor_rates_at_hover(e.vehicle), "parameters": fields_dict(e.vehicle)}
            for name, e in VEHICLES.items()]


def rotor_rates_at_hover(vehicle: Vehicle) -> list[float] | None:
    """[spin-up, spin-down] rate [1/s] of the rotor dynamics linearised at hover speed ω_h:
    ∂ω̇/∂u = k1 + 2·k2·ω_h (its reciprocal is the motor's time constant there); the first-order
    lag's k twice for the report's rotors, None for ideal motors."""
    if not vehicle.identified:
        k = vehicle.motor_lag_per_s
        return None if k is None else [k, k]
    w = float(vehicle.rotor_speed_rpm(vehicle.hover_thrust_N / 4.0))
    k_up1, k_up2, k_dn1, k_dn2 = vehicle.rotor_dynamics
    return [k_up1 + 2.0 * k_up2 * w, k_dn1 + 2.0 * k_dn2 * w]

