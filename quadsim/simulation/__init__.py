"""Simulation: a Scenario (`quadsim.model.scenario`) packed for the compiled kernel (`packing`),
`simulate` and `simulate_batch`, the metrics (step metrics too), the tight-tolerance reference
integrator and the warm-up."""
