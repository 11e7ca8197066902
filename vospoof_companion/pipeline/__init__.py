"""The one pipeline the daemon, replay and the tests drive: telemetry and frames in (each with its
time), VO -> keyframes -> detector, and window results and events out. Pure: no clock, no I/O."""
