"""Studies made of many flights: Monte-Carlo, controller comparison, auto-tuning, parameter sweeps
and the report's table."""
