# Bench against ArduPilot SITL (see sitl/README.md): SITL pushes MAVLink to this UDP port
# (--serial0 udpclient:127.0.0.1:14550 or a MAVProxy --out), the synthetic camera renders the view
# from SIMSTATE (where the simulated vehicle really is) while SIM_GPS1_GLTCH_X/Y shifts its GPS.
mavlink:
  connect: udpin:127.0.0.1:14550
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
