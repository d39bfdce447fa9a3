"""Simulation: the Scenario, its packing for the compiled kernel, `simulate` and `simulate_batch`,
the metrics (step metrics too), the tight-tolerance reference integrator and the warm-up."""
