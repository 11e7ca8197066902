"""Simulation: paper scenarios as trajectories, GPS noise, and (later) synthetic camera flights."""
