"""quadsim: a quadrotor control lab.

A nonlinear rigid-body simulator with PD, LQR and geometric SE(3) trajectory-tracking
controllers (headless; see `app` for the browser UI). A `Scenario` in, a `Result` out:
`simulate` flies one scenario, `montecarlo` flies it many times under random streams.

The packages: `quadsim.model` (the records a flight is made of: vehicle, settings,
trajectories, disturbance, gains), `quadsim.simulation` (simulate, batches, metrics, the
reference integrator), `quadsim.studies` (Monte-Carlo, comparison, tuning, sweeps, the report's
table), `quadsim.files` (gains, scenario and sample files; figures), `quadsim.cli` (the
`quadsim` command) and `quadsim.kernel` (what numba compiles).

Examples
--------
The report's PD controller on the diamond helix:

>>> import quadsim
>>> r = quadsim.simulate(quadsim.Scenario(trajectory=quadsim.DiamondHelix()))
>>> r.metrics.iterations, r.status
(180, 'reached_goal')
>>> round(r.metrics.mse_m2, 4)
0.0126
"""

from quadsim._version import __version__ as __version__  # the one version source
from quadsim.files import FileErrors
from quadsim.model import vehicles as _vehicles  # noqa: F401 - the catalogue behind Vehicle.preset
from quadsim.model._validate import FieldError
from quadsim.model.config import SimConfig
from quadsim.model.controllers import REGISTRY, LQRGains, PDGains, SE3Gains, default_gains
from quadsim.model.disturbance import Disturbance, Gust, Turbulence
from quadsim.model.scenario import Scenario
from quadsim.model.trajectories import (
    CircleHelix,
    DiamondHelix,
    FigureEight,
    FlatOutputs,
    Hover,
    MinimumSnap,
    Step,
    make_trajectory,
)
from quadsim.model.vehicle import Vehicle, crazyflie
from quadsim.simulation.metrics import Metrics
from quadsim.simulation.plant import state_derivative
from quadsim.simulation.simulate import Result, simulate
from quadsim.studies.montecarlo import MonteCarloResult, montecarlo

__all__ = [
    "REGISTRY", "CircleHelix", "DiamondHelix", "Disturbance", "FieldError", "FigureEight", "FileErrors",
    "FlatOutputs", "Gust", "Hover", "LQRGains", "Metrics", "MinimumSnap", "MonteCarloResult", "PDGains", "Result",
    "SE3Gains", "Scenario", "SimConfig", "Step", "Turbulence", "Vehicle", "crazyflie", "default_gains",
    "make_trajectory", "montecarlo", "simulate", "state_derivative"
]
