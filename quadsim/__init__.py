"""quadsim: a quadrotor control lab — nonlinear 12-state simulator with PD and LQR
trajectory-tracking controllers (headless; see `app` for the browser UI).

    >>> import quadsim
    >>> r = quadsim.simulate(quadsim.Scenario(trajectory=quadsim.DiamondHelix()))
    >>> r.metrics.iterations, r.status
"""

from quadsim.controllers import LQRGains, PDGains, default_gains
from quadsim.metrics import Metrics
from quadsim.params import SimConfig, Vehicle, crazyflie
from quadsim.simulate import Result, Scenario, simulate
from quadsim.trajectories import CircleHelix, DiamondHelix, FlatOutputs, Hover, Step, make_trajectory

__all__ = [
    "CircleHelix", "DiamondHelix", "FlatOutputs", "Hover", "LQRGains", "Metrics", "PDGains", "Result",
    "Scenario", "SimConfig", "Step", "Vehicle", "crazyflie", "default_gains", "make_trajectory", "simulate",
]
__version__ = "0.1.0"
