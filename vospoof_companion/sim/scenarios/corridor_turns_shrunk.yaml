name: corridor_turns_shrunk
description: "The clean corridor at 100 m, but from 40 s on the GPS track turns 0.9 times as much as the drone at each bend (1-4 deg less)."
flight:
  pass_through: true
  legs: [[20.5, 56.4], [0.0, 112.8], [10.4, 171.9], [49.0, 217.8], [49.0, 277.8], [19.0, 329.8], [13.8, 389.5], [39.1, 443.9], [85.1, 482.5], [105.6, 538.9], [95.2, 598.0], [110.7, 655.9], [95.2, 713.9], [115.7, 770.3], [150.1, 819.4], [155.3, 879.2], [130.0, 933.6], [130.0, 993.6], [160.0, 1045.5], [170.4, 1104.6]]
gps:
  latency_configured: true  # the turn check needs the time offset known to 30 ms
spoof:
  onset_s: 40.0
  turn_ratio: 0.9
