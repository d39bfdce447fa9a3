"""Export Mellinger gains as Crazyflie firmware parameters.

    python examples/firmware_params.py        # writes mellinger_cf2x_L250.yaml in the current folder

Takes the firmware's own Mellinger defaults for the Crazyflie 2.x with the thrust upgrade
(`firmware-cf2x_L250`), checks that they fly the circle helix on that identified vehicle, and writes
them as the `firmware_params` block of a crazyswarm2 crazyflies.yaml (`ctrlMel.*`, with
`stabilizer.controller: 2`), the block a crazyswarm2 server sets on the robot at start-up.
"""

import quadsim as q
from quadsim.files.firmware import crazyswarm2_yaml, firmware_params
from quadsim.runtime import limit_blas_threads

limit_blas_threads()
gains = q.default_gains("mellinger", "firmware-cf2x_L250")
vehicle = q.Vehicle.preset("cf2x_L250")
r = q.simulate(q.Scenario(trajectory=q.CircleHelix(), gains=gains, vehicle=vehicle))
print(f"circle helix on cf2x_L250: {r.status}, {r.metrics.flight_time_s:.2f} s, MSE {r.metrics.mse_m2:.5f} m²")
text = crazyswarm2_yaml(firmware_params(gains, "cf2x_L250"))
with open("mellinger_cf2x_L250.yaml", "w", encoding="utf-8") as f:
    f.write(text)
print(text)
