name: strapdown
description: "A clean flight with the camera fixed to the airframe, swaying +-3 deg; ATTITUDE compensates it."
flight:
  legs: [[0.0, 600.0], [300.0, 600.0]]
  sway_deg: 3.0
camera:
  stabilized: false
