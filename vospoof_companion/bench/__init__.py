"""Benches an operator runs before a real flight: `bench-sitl` against ArduPilot SITL."""
