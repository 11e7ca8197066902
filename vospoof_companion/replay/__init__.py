"""Offline: a recorded (or simulated) tlog plus a video, through the daemon's own pipeline."""
