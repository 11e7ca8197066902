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
  declare:
    # Measures whose flags vote for a declaration, and whether a window votes when any or all flag.
    measures: [sedcp]
    combine: any
    # Declared when `votes` of the last `history` judged windows vote (0: ceil(k/2) of k, the paper).
    votes: 0
    history: 0
    # Cleared after this many consecutive clean judged windows (0: k).
    clear_after: 0
  # Windows are not judged (never flagged) when GPS moved less than this between the window's ends
  # (hover, a closed loop): the conformal fit would be undetermined.
  min_gps_span_m: 5.0
  # ... or when the camera trajectory spans less than this many first-step units,
  min_vo_span: 0.5
  # ... or when the window's first VO step is shorter than this fraction of the height above ground.
  min_first_step: 0.01
