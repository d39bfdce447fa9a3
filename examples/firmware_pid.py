"""What the Crazyflie firmware's default controller, the PID cascade, does with its defaults.

    python examples/firmware_pid.py

Flies the firmware PID's defaults (`firmware-cf2x_L250`: platform_defaults_cf2.h) on the identified
cf2x_L250 at the firmware's rates (position and velocity loops 100 Hz, attitude and rate loops 500 Hz):
a hover from rest, a 0.5 m step and the 10 s circle; then the firmware Mellinger's defaults on the
same circle. Prints what each flight shows in the firmware's own terms.
"""

import numpy as np

import quadsim as q
from quadsim.runtime import limit_blas_threads

limit_blas_threads()
vehicle = q.Vehicle.preset("cf2x_L250")
pid = q.default_gains("pid", "firmware-cf2x_L250")
rates = q.SimConfig(outer_rate_hz=100.0, inner_rate_hz=500.0, max_time_s=25.0)
f_max = 0.12  # THRUST_MAX of the 2.1+ propellers [N per motor]: the mixer's 65535
need = vehicle.mass_kg * 9.81 / (4 * f_max) * 65535
print(f"hover needs {need:.0f} PWM per motor; the PID's thrust_base is {pid.thrust_base:.0f}: "
      f"the z velocity integral must supply {need - pid.thrust_base:.0f}")

r = q.simulate(q.Scenario(trajectory=q.Hover(duration_s=20.0), gains=pid, vehicle=vehicle, config=rates,
                          start_m=(0.0, 0.0, 1.0)))
z = r.pos_m[:, 2]
print(f"hover from rest at 1 m: sinks {100 * (1 - z.min()):.1f} cm by t = {r.t_s[z.argmin()]:.2f} s, "
      f"overshoots {100 * (z.max() - 1):.1f} cm at t = {r.t_s[z.argmax()]:.2f} s, "
      f"{1000 * abs(z[-1] - 1):.1f} mm off after {r.t_s[-1]:.0f} s")

step = q.Step(from_m=(0.0, 0.0, 1.0), to_m=(0.5, 0.0, 1.0), step_time_s=1.0, duration_s=8.0)
r = q.simulate(q.Scenario(trajectory=step, gains=pid, vehicle=vehicle, config=rates))
x = r.pos_m[:, 0]
rise = r.t_s[np.argmax(x >= 0.45)] - 1.0
speed = np.abs(r.vel_mps[:, 0]).max()
print(f"0.5 m step: 90 % after {rise:.2f} s, peak speed {speed:.2f} m/s (the position loop's output limit "
      f"is 1.1 x xVelMax = {1.1 * pid.vel_max[0]:.1f} m/s), overshoot {100 * (x.max() - 0.5):.1f} cm")

circle = q.CircleHelix(duration_s=10.0)
for name, gains, cfg in (("PID", pid, q.SimConfig(outer_rate_hz=100.0, inner_rate_hz=500.0)),
                         ("Mellinger", q.default_gains("mellinger", "firmware-cf2x_L250"),
                          q.SimConfig(outer_rate_hz=500.0, inner_rate_hz=500.0))):
    r = q.simulate(q.Scenario(trajectory=circle, gains=gains, vehicle=vehicle, config=cfg))
    e = np.linalg.norm(r.error_m, axis=1)
    print(f"10 s circle, {name} defaults: RMS error {100 * np.sqrt(np.mean(e ** 2)):.1f} cm, "
          f"largest {100 * e.max():.1f} cm")
print("the PID reads the setpoint's position only (absolute-position mode: the position PID's output "
      "replaces the velocity setpoint), so it lags a moving setpoint; the Mellinger feeds velocity and "
      "acceleration forward")
