# Raspberry Pi 4/5 with a USB UVC camera looking straight down on a gimbal, the flight controller on
# the Pi's UART (TELEM2 at 921600, SERIAL2_PROTOCOL = 2). Copy to /etc/vospoof-companion/config.yaml.
mavlink:
  connect: /dev/ttyAMA0,921600
camera:
  source: v4l2:/dev/video0
  width: 640
  height: 480
  fps: 30.0
  # calibrate your lens (OpenCV's calibrateCamera) and put its intrinsics here; 0 = a nominal 65 deg lens
  fx: 0.0
  fy: 0.0
  stabilized: true
failsafe:
  action: none  # report only; see docs/daemon.md before choosing mode or ekf_source_set
