"""The model: numba-free records a flight is made of — the vehicle, the simulation settings, the
trajectories, the disturbance (wind, turbulence, sensors, latency), the controllers' gains — each
checked on construction, with its field metadata (`quadsim.model.fields`) and its registry."""

from quadsim.model import pptraj as _pptraj  # noqa: E402,F401 - registers 'pptraj' beside the other trajectories
