"""quadsim: a quadrotor control lab — nonlinear rigid-body simulator with PD, LQR and geometric
SE(3) trajectory-tracking controllers (headless; see `app` for the browser UI).

    >>> import quadsim
    >>> r = quadsim.simulate(quadsim.Scenario(trajectory=quadsim.DiamondHelix()))
    >>> r.metrics.iterations, r.status
"""

from quadsim._version import __version__  # noqa: F401  (the one version source)
from quadsim.controllers import REGISTRY, LQRGains, PDGains, SE3Gains, default_gains
from quadsim.disturbance import Disturbance, Gust, Turbulence
from quadsim.io import FileErrors
from quadsim.metrics import Metrics
from quadsim.montecarlo import MonteCarloResult, montecarlo
from quadsim.params import SimConfig, Vehicle, crazyflie
from quadsim.simulate import Result, Scenario, simulate
from quadsim.trajectories import (
    CircleHelix,
    DiamondHelix,
    FigureEight,
    FlatOutputs,
    Hover,
    MinimumSnap,
    Step,
    make_trajectory,
)

__all__ = [
    "REGISTRY", "CircleHelix", "DiamondHelix", "Disturbance", "FigureEight", "FileErrors", "FlatOutputs", "Gust",
    "Hover", "LQRGains", "Metrics", "MinimumSnap", "MonteCarloResult", "PDGains", "Result", "SE3Gains", "Scenario",
    "SimConfig", "Step", "Turbulence", "Vehicle", "crazyflie", "default_gains", "make_trajectory", "montecarlo",
    "simulate",
]
