# Bench against ArduPilot SITL (see sitl/README.md): the daemon on SITL's SERIAL1 (TCP 5762), its own
# autopilot port, from which ArduPilot forwards its messages to the ground station on SERIAL0; the
# synthetic camera renders the view from SIMSTATE (where the simulated vehicle really is) while
# SIM_GPS1_GLTCH_X/Y shifts its GPS.
mavlink:
  connect: tcp:127.0.0.1:5762
camera:
  source: synthetic
  width: 640
  height: 480
  fps: 10.0
  stabilized: true
failsafe:
  action: mode
  mode: ALT_HOLD
record:
  dir: ./sitl-runs  # one directory per run: tlog, video, frame times, config, verdicts
