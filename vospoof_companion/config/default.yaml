# vospoof-companion defaults. This file is also the schema: a key that is not here is an error, and a
# value must have the type of the default here (a number where a number is, a list where a list is).
# Copy the sections you change into /etc/vospoof-companion/config.yaml; flags override both.

detector:
  # k, the number of keyframes in a window (odd). The window centred on keyframe i is judged when
  # keyframe i + (k-1)/2 arrives: (k-1)/2 keyframes of delay are inherent to the method.
  window: 9
  # HOD bins (the paper uses 8: 45 degrees each).
  bins: 8
  # Conformal fit of GT onto CT: "endpoints" (first and last points, the paper) or "least_squares".
  fit: endpoints
  # Distance units of CT: "first_step" (the paper's Eq. 4, the first VO step has length 1, which the
  # paper's thresholds assume) or "mean_step" (the window's mean step: steadier when speed varies).
  units: first_step
  # A window whose measure exceeds its threshold flags its centre GPS position as fake. The paper's
  # values were tuned on its own data (24-32 m between images, GPS +-1.5 m) and are a starting
  # point only; `vospoof-companion calibrate` fits them to an airframe. null drops a measure.
  thresholds:
    sedcp: 0.31
    hod_ad: 0.002
    hod_td: 0.13
    # Beyond the paper (docs/beyond.md): the GPS course less the camera's, north-referenced by the
    # compass, departing from its reference (degrees, per window), and a CUSUM of how far the GPS track
    # departs across the camera's (metres, each step counted once): GPS error wanders by a metre or
    # two and comes back, a redirection's departure grows with the distance flown;
    course: 1.2
    course_cusum: 2.0
    # log(GPS distance / VO distance in metres, scaled by the height above ground) departing from its
    # reference (0.05 is 5 %, per window), and a CUSUM of how much longer the GPS track is than the
    # camera's (metres, each step counted once): GPS error telescopes along the track, a velocity
    # spoof of x adds (x - 1) x distance. Its largest value on the campaign's 108 clean point flights
    # (50.4 h): 1.88 m (benchmarks/clean_speed.py).
    speed: 0.04
    speed_cusum: 2.5
    # Through turns, where course is not judged: how much more the GPS track turns than the camera's
    # per step, in each turn's direction (degrees, weighted by length, per window), and a CUSUM of how
    # far that moves the GPS track sideways (metres, each pair of steps counted once). Judged only
    # where the camera-to-GPS time offset is known (turn.max_timing_s).
    turn: 2.0
    turn_cusum: 2.0
    # The GNSS receiver's own flag (GNSS_INTEGRITY.spoofing_state, the worst over the window: 1
    # NOT_SPOOFED, 2 MITIGATED, 3 DETECTED) flags above this: 2 counts DETECTED, 1 MITIGATED too. It
    # votes only where declare.measures names it (add gnss_spoofing there), in judged windows.
    gnss_spoofing: 2
  declare:
    # Measures whose flags vote for a declaration, and whether a window votes when any or all flag
    # (any: either the camera's measures or the receiver; all: every one named, receiver included).
    measures: [sedcp, course, speed, turn]
    # Sequential tests: any of these over its threshold declares at once (it has already accumulated
    # its evidence over many windows).
    immediate: [course_cusum, speed_cusum, turn_cusum]
    combine: any
    # Declared when `votes` of the last `history` judged windows vote (0: ceil(k/2) of k, the paper).
    votes: 0
    history: 0
    # Cleared after this many consecutive clean judged windows (0: k), once every declaring CUSUM has
    # drained back to 0 (held while any evidence remains: docs/beyond.md, After a declaration).
    clear_after: 0
  # Windows are not judged (never flagged) when GPS moved less than this between the window's ends
  # (hover, a closed loop): the conformal fit would be undetermined.
  min_gps_span_m: 5.0
  # ... or when the camera trajectory spans less than this many first-step units,
  min_vo_span: 0.5
  # ... or when the window's first VO step is shorter than this fraction of the height above ground.
  min_first_step: 0.01
  # SEDCP and HOD_TD flag a window only when, besides their threshold (in first-step units), the mean
  # deviation per point in metres exceeds this floor. The paper's 0.31 was about 1 m per point at its
  # 24-32 m steps and +-1.5 m GPS; in units alone it means centimetres at low altitude or slow speed,
  # where GPS noise alone exceeds it. 0 is the paper exactly (configs/paper.yaml).
  distance_floor_m: 1.5
  # The endpoint fit turns and scales the whole window by its ends' GPS error e over the chord (their
  # distance), moving a point r from the first by about r x e / chord: e times the window's lever (mean
  # r / chord) on average, 1/2 on a straight window, where the floor above was set, and more where the
  # track comes back (a U-turn, a loop: 1 and more). true: the floor is multiplied by 1/2 + lever where
  # that exceeds 1 (GPS error at each point, as on a straight window, plus the fit's: docs/beyond.md,
  # The endpoint fit's conditioning); false: the floor alone. Only with fit: endpoints.
  floor_by_lever: true
  course:
    # The GPS-to-camera course offset while GPS is genuine (camera mounting, compass declination
    # error), degrees clockwise; null: learned over the trusted period.
    offset_deg: null
    # The course CUSUM's allowance (docs/beyond.md, Course and speed), in metres across a step: this
    # angle times the step's length (the learned reference's own error, p90 0.21 deg over 600 m, and
    # VO's heading noise, a random walk across the track)
    allowance_deg: 0.2
    # ... plus this speed times the step's duration: the Gauss-Markov part of GPS error wanders with
    # time, not distance (0.75 m an axis over 60 s: about a metre in a minute)
    allowance_mps: 0.04
    # ... plus this on the first step of each straight run: along contiguous steps GPS error
    # telescopes (a run adds its last fix's error less its first's), but each run starts from a fresh
    # fix, so short runs between bends added up like a random walk (0.2 m white a fix: 0.28 m a run)
    allowance_run_m: 0.3
    # Course is judged on the window's straight steps: those into and out of which the camera's track
    # turns by less than this. In a turn, a GPS-to-camera time offset of dt turns the GPS course by the
    # turn rate times dt; a window holding a turn still judges its straight legs.
    max_step_turn_deg: 4.0
  speed:
    # log(GPS distance / VO distance) while GPS is genuine (altitude bias, lens focal error); null:
    # learned over the trusted period.
    log_scale: null
    # The speed CUSUM's allowance (docs/beyond.md, Speed), in metres along a stretch of steps: this
    # fraction of the camera's length (the learned reference's own error, p50 0.27 %, p90 0.78 % on
    # the campaign's clean point flights; VO's scale noise, 1 % a step in the simulator, a random walk)
    allowance: 0.012
    # ... plus this speed times the stretch's duration: the Gauss-Markov part of GPS error wanders
    # with time (0.75 m an axis over 60 s)
    allowance_mps: 0.04
    # ... plus this once per run of contiguous steps: each run starts from a fresh fix's error
    # (0.2 m white a fix)
    allowance_run_m: 0.3
    # ... plus this time times the camera's speed change over the stretch: a GPS latency error of dt
    # puts each fix speed x dt along the track (0.05-0.3 s in the campaign against 0.1 s told; a
    # recorded VTOL at 22 m/s reached 62 % of the threshold at 0.2 s, 56 % at this)
    allowance_latency_s: 0.25
    # Speed is judged only where VO's height change across the window matches the altitude's within
    # this (log): over a slope, a ridge or a valley the altitude is not the camera's height above ground.
    max_level_mismatch: 0.03
  turn:
    # Where the camera's track turns (more than course.max_step_turn_deg between two steps, at steady
    # speed), each step's heading change on the GPS track is compared with the camera's: the fit's
    # rotation, the mounting and the compass cancel in it, so nothing is learned. A camera-to-GPS time
    # offset of dt turns the GPS course by the turn rate times dt, and changes the heading change per
    # step where the turn rate or the speed changes: turns are judged only where that offset (the camera
    # clock's plus the GPS latency's) is known to within max_timing_s; a configured one counts as known.
    max_timing_s: 0.03
    # Where it is not, a pair of steps is still judged by the turn CUSUM where the bound times the change
    # of the camera's turn rate across the pair (the chords either side: what the offset's error moves
    # its excess by; a steady turn's is 0) is at most this share of allowance_deg: the timing error then
    # eats at most that share of the pair's allowance. 0: off. (docs/beyond.md, When the timing is known)
    max_timing_share: 0.5
    min_step_m: 10.0  # both GPS steps at least this long: a shorter step's heading is mostly GPS noise
    # The turn CUSUM (docs/beyond.md, Turns) is fed each pair of steps once, in metres: the shorter
    # GPS step times how much more the GPS turns there, measured between the two-step chords either
    # side. Its allowance is this angle times that step (inside a run of pairs the sum restarts from
    # the run's lowest GPS error; VO's rotation error) ...
    allowance_deg: 0.3
    # ... but at least this a pair (metres): a pair's GPS noise is metres across (its chords' end
    # fixes), whatever its steps' length, so the angle alone charged 10 m steps half of what it charges
    # the 17-21 m steps it was set on, and a clean rendered corridor of 10.6 m steps reached 99.7 % of
    # the threshold (0.3 deg x 17 m; docs/beyond.md, Turns)
    allowance_pair_m: 0.09
    # ... plus this once per run of consecutive pairs turning the same way: along a run the GPS
    # errors telescope (a run adds its last chord's cross-track error less its first's), each run's
    # fresh (an isolated pair's: sqrt(6) / 2 x 0.2 m white a fix in the simulator, 0.24 m). A run goes
    # on through one straight pair (turning at most half course.max_step_turn_deg) between two bends
    # turning the same way, fed too and charged a pair's allowance, not this (docs/beyond.md, Runs
    # through straight pairs); a run turning back from the last run's end chord is charged this
    # twice: that chord's error is in both (Back from the same chord)
    allowance_run_m: 0.2
  # Course and speed are judged on steady steps only: a step whose speed (VO distance over time) is
  # within this (log) of both neighbours'. Accelerations and stops are not: there a GPS-to-camera time
  # offset moves the GPS positions by a changing amount.
  max_speed_change: 0.2
  # Windows whose judged steps span less GPS distance than this weigh proportionally less in course
  # and speed: their angle and scale are noisier.
  reference_span_m: 100.0
  learn:
    # The trusted period: references not configured are learned as the median over the windows of
    # this many seconds after the first judged one (at least min_windows); GPS must be genuine then.
    trusted_s: 30.0
    min_windows: 8
    # The course reference also needs this much straight, steady GPS track in the trusted period: GPS
    # error wanders by metres over minutes, so a reference learned over 150 m (30 s at 5 m/s) was up
    # to a degree off, over 600 m under half a degree, which the course allowance covers
    # (docs/beyond.md).
    course_m: 600.0

camera:
  # Where frames come from (the daemon): v4l2:/dev/video0 | gst:PIPELINE | picamera2 | file:PATH | synthetic
  source: v4l2:/dev/video0
  width: 640
  height: 480
  fps: 10.0
  # Pinhole intrinsics in pixels at width x height; 0 means a nominal 65 degree lens, centred.
  fx: 0.0
  fy: 0.0
  cx: 0.0
  cy: 0.0
  distortion: []  # OpenCV order k1, k2, p1, p2[, k3]; empty: none
  # true: gimballed nadir camera; false: fixed to the airframe (roll/pitch compensated from ATTITUDE)
  stabilized: true
  # seconds to add to the frames' times to put them on the telemetry's time base (a companion or another
  # recorder stamps frames with its own clock); null: estimated in replay from the camera's rotation
  # against ATTITUDE's yaw, which a spoofer does not control (reported; 0 when the flight turned too little)
  clock_offset_s: null

vo:
  work_width: 320  # frames are reduced to this width for tracking
  max_corners: 160
  min_corners: 40
  keyframe_overlap: 0.8  # a new keyframe when the overlap with the last falls below this
  # at most this many of the camera's frames a second are decoded and tracked (by their capture times,
  # the rest passed over before they are decoded, still recorded); keyframes go by overlap: at 10 of a
  # 30 fps camera the daemon took 0.47-0.52 of the CPU of every frame (docs/daemon.md), the keyframe
  # steps as accurate (docs/vo.md); the simulator's and the campaign's videos are 10 and 5 fps, so
  # every detection figure is of VO at 10 frames a second or fewer. A yaw of 70 deg/s degrades
  # a keyframe step at 10 (7 deg a frame), not at 15 (docs/vo.md). 0: every frame
  max_fps: 10.0

gps:
  # GPS_RAW_INT.time_usec is this long after the moment the fix describes (receiver latency)
  latency_s: 0.1
  max_gap_s: 1.5  # fixes further apart than this are not interpolated between
  lost_after_s: 2.0  # no 3D fix for this long: GPS lost
  estimate_latency:
    # Re-judge the first trusted_s seconds of keyframes with the GPS taken at each latency from min_s to
    # max_s, and keep the one that makes GPS and camera agree best (smallest SEDCP per point), if it
    # clearly beats latency_s; on a straight constant-speed line it cannot tell, and latency_s stays.
    # The range is where the receiver's latency is taken to lie: while it is being estimated, where the
    # flight cannot tell it, or where SEDCP chose it, the turn check's timing bound is the latency
    # applied's distance to its farther end (detector.turn.max_timing_share judges steady turns with it).
    enabled: true
    min_s: 0.0
    max_s: 0.4
    step_s: 0.02
    trusted_s: 45.0

pipeline:
  attitude_wait_s: 0.5  # a strapdown camera's frame waits at most this long for its attitude
  gps_wait_s: 2.0  # a keyframe waits at most this long for the GPS fix (and the ATTITUDE) after it
  # > 0: a keyframe up to this much newer than the last fix takes the GPS track carried forward by a
  # line fitted to the last second of fixes, instead of waiting 100-300 ms for the next fix: a faster
  # verdict for a little more noise. 0: always interpolate between fixes (exact, the default).
  gps_extrapolate_s: 0.0
  # a compass yaw change between keyframes more than this unlike the camera's own rotation is a heading
  # fault (an EKF yaw reset, a compass switch): reported, that keyframe's heading abstains, and later
  # headings are corrected by the step, so the course keeps its reference
  heading_step_deg: 10.0

mavlink:
  # pymavlink connection string: udp:0.0.0.0:14550 / udpin: listen (replies go to the last sender),
  # udpout:HOST:PORT sends, tcp:HOST:PORT connects, tcpin: listens, serial /dev/ttyAMA0,921600
  connect: udp:0.0.0.0:14550
  baud: 921600  # for a serial device given without ",BAUD"
  system_id: 0  # 0: the vehicle's, from its first HEARTBEAT (a companion shares its vehicle's id)
  component_id: 191  # MAV_COMP_ID_ONBOARD_COMPUTER; never 255 (a GCS)
  stream_rates_hz:  # requested with MAV_CMD_SET_MESSAGE_INTERVAL and re-asserted every 10 s
    GPS_RAW_INT: 5.0
    GLOBAL_POSITION_INT: 10.0
    ATTITUDE: 10.0
    SYSTEM_TIME: 1.0
    GNSS_INTEGRITY: 1.0  # the receiver's own spoofing flag, where the autopilot has it (else refused)
    DISTANCE_SENSOR: 10.0  # a downward rangefinder, if the vehicle has one: the height above ground
  link_timeout_s: 3.0  # no autopilot HEARTBEAT for this long: link lost (said once, and its recovery)
  # no autopilot HEARTBEAT for this long: systemd's watchdog is no longer fed, so systemd restarts the
  # service (WatchdogSec) instead of it running blind. 0: never; else more than link_timeout_s.
  watchdog_silent_s: 9.0
  # MAVLink 2 signing of everything the daemon sends: the 32-byte key in a file (raw bytes, or 64 hex
  # digits), or a passphrase hashed into the key as MAVProxy and Mission Planner do (SHA-256 of its
  # UTF-8 text). Both empty: no signing. The key file (or a config holding the passphrase) must not be
  # open to every user: refused, as ssh refuses a private key; readable by another group: warned about.
  # `check` signs as the daemon does; replay, calibrate and audit never read the key.
  signing_key_file: ""
  signing_passphrase: ""
  require_signed: false  # with a key: refuse every unsigned message (telemetry, HEARTBEATs, ACKs)

failsafe:
  # none | mode | ekf_source_set | camera_nav. Nothing is ever commanded with none (the default): the daemon
  # only reports (STATUSTEXT, NAMED_VALUE_FLOAT). LAND, RTL, BRAKE and LOITER (PX4: POSCTL, MISSION,
  # RTL, LAND) still steer by the spoofed position: prefer ALT_HOLD or GUIDED_NOGPS (copter), ALTCTL
  # or STABILIZED (PX4) unless you have a non-GPS source. Which mode the connected autopilot has is
  # checked at its first HEARTBEAT and said then (STATUSTEXT and log).
  # camera_nav: the daemon is the vehicle's camera navigation source. From the first frame it sends
  # VISION_POSITION_ESTIMATE (NED from the EKF origin: GPS-consistent until the declared onset, then the
  # last trusted fix carried forward by the camera) and VISION_SPEED_ESTIMATE, harmless while the active
  # source set uses GPS; at a declaration it switches to `source_set` (MAV_CMD_SET_EKF_SOURCE_SET), then
  # commands `camera_nav_mode`, which now steers by the camera (LOITER holds, RTL / SMART_RTL come home).
  # At connection EK3_SRC<source_set>_POSXY/VELXY (6, ExternalNav), _YAW (not GPS) and VISO_TYPE (1) are
  # read: where they cannot work, camera_nav is refused (said once) and a declaration commands `mode`;
  # so does VO degrading (textureless ground, night) while spoofing lasts. ArduPilot only (sitl/README.md).
  action: none
  mode: ALT_HOLD  # on ArduPilot (a name from its tables for the vehicle type)
  px4_mode: ALTCTL  # on PX4 (MANUAL, STABILIZED, ACRO, ALTCTL, POSCTL, LOITER, RTL, LAND, ...)
  # MAV_CMD_SET_EKF_SOURCE_SET 1..3: a set configured without GPS (EK3_SRC2_*); ArduPilot only. For
  # camera_nav, the set that takes ExternalNav (EK3_SRC2_POSXY 6, EK3_SRC2_VELXY 6)
  source_set: 2
  camera_nav_mode: LOITER  # camera_nav: the mode commanded once the EKF uses the camera (ArduPilot)
  require_armed: true  # never command a disarmed vehicle

record:
  # Each run records, in a directory of its own under `dir` (run-NNNNNN-DATE-TIME): the tlog of
  # everything received and sent, the camera's video (MJPG as the camera delivered it, else encoded
  # here) in segments with their frame times, the resolved config, and the live windows.csv and
  # events.jsonl. `vospoof-companion replay RUN_DIR` replays it; `calibrate RUN_DIR ...` fits to it.
  enabled: true
  dir: /var/lib/vospoof-companion
  video: true  # false: the tlog, config and outputs only
  every_n: 1  # record every n-th frame (the pipeline still gets every frame; 1 keeps replays exact)
  segment_s: 180.0  # a new video segment this often: a crash loses at most the open one's last second
  # the oldest runs are deleted first to stay under this many MB (0: no quota; null: half the size
  # of the card `dir` is on)
  max_mb: null
  # kept free on the card while recording (checked every 10 s: the oldest runs go first, then the
  # recording stops); `vospoof-companion check` fails with less free space than this for `dir`
  min_free_mb: 500.0

log:
  statustext_rate_hz: 1.0  # at most this many STATUSTEXTs a second after a burst of 5
