"""The model: numba-free records a flight is made of — the vehicle, the simulation settings, the
trajectories, the disturbance (wind, turbulence, sensors, latency), the controllers' gains — each
checked on construction, with its field metadata (`quadsim.model.fields`) and its registry."""
