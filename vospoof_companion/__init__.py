"""vospoof-companion: GPS spoofing detection for drones by visual odometry.

The package is split by concern: `geometry` and `detection` are the pure, deterministic core;
everything that touches a device, a socket, a file or a clock lives in its own folder at the edge.
"""

__version__ = "0.1.0"
