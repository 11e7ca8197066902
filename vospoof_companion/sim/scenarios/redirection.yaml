name: redirection
description: "Paper scenario 1 (Table 3): half-way along a straight line the drone is led 20 deg off the track its GPS shows."
spoof:
  onset_s: 70.0
  rotation_deg: 20.0
