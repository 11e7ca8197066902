# Thresholds calibrated for the point simulator's noise (GPS: Gauss-Markov sigma 0.75 m, tau 60 s,
# plus 0.2 m white; VO: 0.3 deg and 1 % per keyframe step; 25 m between keyframes), k = 9:
# 1.25 x the peak over 40 clean straight flights. Made by:
#   vospoof-companion scenarios --calibrate --windows 9
# Try it: vospoof-companion scenarios --config configs/point-sim-calibrated.yaml --windows 9
detector:
  window: 9
  thresholds:
    sedcp: 0.4069
    hod_ad: 0.00747
    hod_td: 0.5061
