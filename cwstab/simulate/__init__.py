"""Closed-loop simulation: plants, wind scenarios, the simulation loop."""
