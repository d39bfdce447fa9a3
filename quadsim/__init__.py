"""quadsim: a quadrotor control lab — nonlinear rigid-body simulator with PD, LQR and geometric
SE(3) trajectory-tracking controllers (headless; see `app` for the browser UI).

    >>> import quadsim
    >>> r = quadsim.simulate(quadsim.Scenario(trajectory=quadsim.DiamondHelix()))
    >>> r.metrics.iterations, r.status
"""

import os as _os

# Small linear algebra (LQR designs, ~1 ms single-threaded; slower when OpenBLAS starts threads).
# Effective only when quadsim is imported before numpy; an explicit setting wins.
_os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from quadsim.controllers import REGISTRY, LQRGains, PDGains, SE3Gains, default_gains  # noqa: E402
from quadsim.disturbance import Disturbance, Gust, Turbulence  # noqa: E402
from quadsim.io import FileErrors  # noqa: E402
from quadsim.metrics import Metrics  # noqa: E402
from quadsim.montecarlo import MonteCarloResult, montecarlo  # noqa: E402
from quadsim.params import SimConfig, Vehicle, crazyflie  # noqa: E402
from quadsim.simulate import Result, Scenario, simulate  # noqa: E402
from quadsim.trajectories import (  # noqa: E402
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
__version__ = "0.1.0"
