"""Installing the daemon as a systemd service: the unit template, its Jetson drop-in, and the steps."""
