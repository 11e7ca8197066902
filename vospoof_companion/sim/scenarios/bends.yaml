name: bends
description: "Paper scenario 2 (Table 4): the GPS shows the planned track with two bends while the drone flies straight off it."
flight:
  legs: [[0.0, 2050.0]]
spoof:
  onset_s: 70.0
  rotation_deg: 20.0
  bends: [[45.0, 35.0], [90.0, -35.0]]
