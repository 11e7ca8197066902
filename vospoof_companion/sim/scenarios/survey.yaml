name: survey
description: "A clean lawn-mower survey at 80 m: 90 degree turns on the spot at each waypoint, a 5 s hover at each, no attack."
flight:
  agl_m: 80.0
  legs: [[0.0, 400.0], [120.0, 400.0], [120.0, 0.0], [240.0, 0.0], [240.0, 400.0]]
  hover_s: 5.0
