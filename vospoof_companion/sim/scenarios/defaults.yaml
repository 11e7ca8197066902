# Scenario defaults: the schema of every scenario file (an unknown key is an error). Distances in
# metres in the local east/north plane from home, times in seconds from the start of the flight.
name: clean
description: ""
seed: 1
start_unix_s: 1780308000.0  # 2026-06-01 10:00 UTC: simulated flights have a fixed, reproducible date
home: [-35.363262, 149.165237]  # ArduPilot SITL's default home
home_alt_m: 584.0
# Whose HEARTBEAT the tlog carries: ardupilot (ArduCopter in AUTO) or px4 (a PX4 multicopter in
# MISSION: MAV_AUTOPILOT_PX4, custom_mode main mode << 16 | sub mode << 24).
autopilot: ardupilot
flight:
  agl_m: 100.0
  speed_mps: 10.0
  start: [0.0, 0.0]
  legs: [[0.0, 1400.0]]  # waypoints flown in order; each is a stop (copter waypoints without splines)
  # true: fly through every waypoint but the last at cruise speed, turning at the acceleration limit
  # (a plane, or a copter on splines): orbits, corridors with bends
  pass_through: false
  hover_s: 0.0  # hover at each waypoint
  sway_deg: 0.0  # attitude sway amplitude (a strapdown camera sees it)
  yaw_rate_dps: 45.0
camera:
  width: 640
  height: 480
  hfov_deg: 65.0
  fps: 10.0
  stabilized: true  # gimballed nadir camera; false: fixed to the airframe
  noise_sigma: 2.0
  blur_sigma_px: 0.0
  brightness_drift: 0.05
  clock_offset_s: 0.0  # frames are stamped this much later than the autopilot's clock says
gps:
  rate_hz: 5.0
  sigma_m: 0.75  # Gauss-Markov error, per axis
  tau_s: 60.0
  white_m: 0.2
  latency_s: 0.1  # GPS_RAW_INT.time_usec is this long after the moment the fix describes
  # true: replay.yaml tells replay this latency (gps.latency_s, estimate_latency off), as for a user
  # who measured the receiver's latency; false: replay estimates it over the trusted period
  latency_configured: false
  # The receiver's own spoofing flag: GNSS_INTEGRITY at 1 Hz with spoofing_state set from each
  # [seconds after the start, state] on (state: UNKNOWN, NOT_SPOOFED, MITIGATED or DETECTED, the
  # GPS_SPOOFING_STATE names). Empty: the receiver sends no GNSS_INTEGRITY (most do not).
  integrity: []
compass:
  # the autopilot's yaw (ATTITUDE, GLOBAL_POSITION_INT.hdg) steps by step_deg at step_at_s (an EKF yaw
  # reset, a compass switch) while the vehicle and its camera do not turn; null: never
  step_at_s: null
  step_deg: 0.0
baro:
  bias_m: 0.0  # GLOBAL_POSITION_INT.relative_alt reads the height above ground plus this
rangefinder:
  # a downward rangefinder (DISTANCE_SENSOR, orientation PITCH_270); 0 Hz: none
  rate_hz: 0.0
  max_m: 130.0  # beyond this it reports out of range
  sigma_m: 0.05
spoof:
  # GPS after the onset: each displacement is the true one turned clockwise by `rotation_deg`
  # (plus `bends` and `rate_deg_per_step`) and scaled by `speed_ratio`. onset_s: null is a clean flight.
  onset_s: null
  rotation_deg: 0.0
  speed_ratio: 1.0
  bends: []  # [[seconds after onset, extra degrees], ...]
  rate_deg_per_step: 0.0  # incremental: this many degrees more every `step_m` flown
  # the GPS track turns this many times as much as the true one (1.1: each turn exaggerated by 10 %;
  # 0.9: shrunk), so that a corridor's bends lead the drone off it, or an orbit spirals
  turn_ratio: 1.0
  step_m: 21.0
  # and moved towards offset_bearing_deg (degrees from north, clockwise): by jump_m at the onset (a
  # step), plus drift_mps for every second after it (a slow pull-off)
  jump_m: 0.0
  drift_mps: 0.0
  offset_bearing_deg: 90.0
ground:
  seed: 1
  water: []  # polygons [[e, n], ...] of calm, textureless water
