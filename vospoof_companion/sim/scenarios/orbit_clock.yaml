name: orbit_clock
description: "The clean orbit at 120 m, recorded by a camera whose clock runs 0.7 s behind the autopilot's: replay estimates the offset from the camera's rotation against ATTITUDE yaw, and the GPS latency is configured, so that the turn check judges it."
flight:
  agl_m: 120.0
  start: [0.0, 50.0]
  pass_through: true
  legs: [[25.9, 53.4], [50.0, 63.4], [70.7, 79.3], [86.6, 100.0], [96.6, 124.1], [100.0, 150.0], [96.6, 175.9], [86.6, 200.0], [70.7, 220.7], [50.0, 236.6], [25.9, 246.6], [0.0, 250.0], [-25.9, 246.6], [-50.0, 236.6], [-70.7, 220.7], [-86.6, 200.0], [-96.6, 175.9], [-100.0, 150.0], [-96.6, 124.1], [-86.6, 100.0], [-70.7, 79.3], [-50.0, 63.4], [-25.9, 53.4], [-0.0, 50.0], [25.9, 53.4], [50.0, 63.4], [70.7, 79.3], [86.6, 100.0], [96.6, 124.1], [100.0, 150.0], [96.6, 175.9], [86.6, 200.0], [70.7, 220.7], [50.0, 236.6], [25.9, 246.6], [0.0, 250.0], [-25.9, 246.6], [-50.0, 236.6], [-70.7, 220.7], [-86.6, 200.0], [-96.6, 175.9], [-100.0, 150.0], [-96.6, 124.1], [-86.6, 100.0], [-70.7, 79.3], [-50.0, 63.4], [-25.9, 53.4], [-0.0, 50.0]]
camera:
  clock_offset_s: -0.7
gps:
  latency_configured: true  # the turn check needs the time offset known to 30 ms
