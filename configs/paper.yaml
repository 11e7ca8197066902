# The paper's method exactly as published: endpoint fit, first-step units, the thresholds tuned on
# its data (24-32 m between images, GPS +-1.5 m), k = 9, declared on SEDCP at ceil(k/2) of k windows.
detector:
  window: 9
  bins: 8
  fit: endpoints
  units: first_step
  thresholds:
    sedcp: 0.31
    hod_ad: 0.002
    hod_td: 0.13
    course: null  # beyond the paper: off
    course_cusum: null
    speed: null
    speed_cusum: null
    turn: null
    turn_cusum: null
    gnss_spoofing: null  # the receiver's own flag: not in the paper
  distance_floor_m: 0.0  # no metric floor: thresholds in first-step units only, as published
  declare:
    measures: [sedcp]
    immediate: []
    combine: any
gps:
  estimate_latency:
    enabled: false
