name: velocity_1_1
description: "Paper scenario 4 (Table 6): the GPS shows 1.1 times the true speed along the same line."
spoof:
  onset_s: 66.0
  speed_ratio: 1.1
