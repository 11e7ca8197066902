name: survey_mapping
description: "A clean mapping survey at 120 m: a lawn-mower of legs 150-250 m long, 60 m apart, stopping and turning on the spot at each waypoint (copter waypoints without splines); every k = 9 window holds a turn."
flight:
  agl_m: 120.0
  legs: [[0.0, 200.0], [60.0, 200.0], [60.0, -50.0], [120.0, -50.0], [120.0, 100.0], [180.0, 100.0], [180.0, -120.0], [240.0, -120.0], [240.0, 60.0], [300.0, 60.0], [300.0, -180.0], [360.0, -180.0], [360.0, -20.0], [420.0, -20.0], [420.0, -250.0]]
