name: survey_velocity
description: "The mapping survey at 120 m (legs 150-250 m, every k = 9 window holds a turn); from mid-survey the GPS shows 1.1 times the true velocity."
flight:
  agl_m: 120.0
  legs: [[0.0, 200.0], [60.0, 200.0], [60.0, -50.0], [120.0, -50.0], [120.0, 100.0], [180.0, 100.0], [180.0, -120.0], [240.0, -120.0], [240.0, 60.0], [300.0, 60.0], [300.0, -180.0], [360.0, -180.0], [360.0, -20.0], [420.0, -20.0], [420.0, -250.0]]
spoof:
  onset_s: 150.0
  speed_ratio: 1.1
